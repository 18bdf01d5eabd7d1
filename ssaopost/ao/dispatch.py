"""Ambient occlusion of one frame: the method dispatch and the artistic shaping.

:func:`compute_ao` is the entry point. Methods: ``gtao`` (horizon based, converges to a
ray-traced AO pass; :mod:`ssaopost.ao.gtao`) and ``hemisphere`` (the paper's baseline;
:mod:`ssaopost.ao.hemisphere`).
AO is the value before artistic shaping: 1 unoccluded, 0 fully occluded, 1 on sky.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry.camera import Camera
from ..settings import AOSettings
from .hemisphere import compute_hemisphere_ao

#: Automatic radius: this fraction of the median geometry depth.
AUTO_RADIUS_FRACTION = 0.1


@dataclass
class AOResult:
    ao: np.ndarray                       # (H, W) float32, 1 = unoccluded
    radius_world: float
    bent_normals: np.ndarray | None = None
    confidence: np.ndarray | None = None  # (H, W) float32 0..1 when asked for (GTAO only)


def auto_radius(depth_view: np.ndarray) -> float:
    """Default AO distance: 10 % of the median depth of the geometry pixels (1.0 if none)."""
    # Single-threaded (0.05 s of a 3840x2160 frame). Tried and dropped: an exact parallel
    # radix select (four 8-bit histogram passes over the float bits) took 0.048-0.071 s on two
    # threads against numpy's 0.055-0.069 s in the same runs: no faster, for twice the CPU.
    finite = depth_view[np.isfinite(depth_view)]
    if finite.size == 0:
        return 1.0
    return float(AUTO_RADIUS_FRACTION * np.median(finite))






def compute_ao(depth_view: np.ndarray, normal_view: np.ndarray, camera: Camera,
               settings: AOSettings, *, valid_rect=None, prepared_normals: bool = False,
               confidence: bool = False) -> AOResult:
    """Ambient occlusion of one frame.

    Parameters
    ----------
    depth_view : (H, W) float32 planar depth, +inf for sky.
    normal_view : (H, W, 3) float32 camera-space unit normals (see :mod:`ssaopost.geometry.normals`).
    camera : the resolved camera.
    settings : AO settings; ``settings.radius`` None picks :func:`auto_radius`.
    valid_rect : (x0, y0, x1, y1) of the display window inside the array (overscan outside).
    prepared_normals : ``normal_view`` comes from :func:`ssaopost.geometry.normals.prepare_normals` for
        this depth, and the depth is +inf wherever it is not geometry (as ``linearize_depth``
        makes it); GTAO then skips its own copy and repair of the normals.
    confidence : also return the per-pixel confidence of the AO (``AOResult.confidence``,
        (H, W) 0..1; see :func:`ssaopost.ao.gtao.compute_gtao`); the hemisphere method has no
        such estimate and returns None.

    Returns
    -------
    AOResult with ``ao`` in [0, 1], finite, 1 on sky.
    """
    radius = settings.radius if settings.radius is not None else auto_radius(depth_view)
    h, w = depth_view.shape
    # A radius under one pixel at every geometry depth cannot occlude anything we can resolve.
    # nearest geometry depth without a copy of the finite pixels (inf when there are none)
    nearest = float(np.min(depth_view, where=np.isfinite(depth_view), initial=np.inf))
    if not math.isfinite(nearest) or radius * camera.f_px / nearest < 1.0:
        return AOResult(np.ones((h, w), np.float32), radius,
                        confidence=np.ones((h, w), np.float32) if confidence else None)
    conf = None
    if settings.method == "hemisphere":
        ao = compute_hemisphere_ao(depth_view, normal_view, camera, settings, radius)
        bent = None
    else:
        from .gtao import compute_gtao

        res = compute_gtao(depth_view, normal_view, camera, settings, radius,
                           valid_rect=valid_rect, prepared_normals=prepared_normals,
                           confidence=confidence)
        ao, bent, conf = res.ao, res.bent_normals, res.confidence
    from .._kernels.image import finish_ao

    ao = np.array(ao, dtype=np.float32, order="C", copy=not (
        isinstance(ao, np.ndarray) and ao.dtype == np.float32 and ao.flags.c_contiguous
        and ao.flags.writeable))
    finish_ao(ao, np.ascontiguousarray(depth_view, dtype=np.float32))  # NaN->1, [0,1], sky 1
    return AOResult(ao, radius, bent, conf)


def shape_ao(ao: np.ndarray, strength: float, power: float) -> np.ndarray:
    """What is composited: ``1 - strength * (1 - ao ** power)``."""
    return (1.0 - strength * (1.0 - np.power(ao, power, dtype=np.float32))).astype(np.float32)
