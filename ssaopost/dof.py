"""Depth of field: focus, circle of confusion and the method dispatch.

Methods: ``lens`` (layered scatter-as-gather matching a thin-lens render;
:mod:`ssaopost.dof_lens`) and ``gather`` (the paper's square CoC gather; here).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ._kernels.gather import gather_dof
from .camera import (DEFAULT_FSTOP, Camera, LensConstants, autofocus_distance, check_focus,
                     coc_px, lens_constants)
from .settings import DOFSettings


@dataclass
class DOFResult:
    color: np.ndarray            # (H, W, C) float32
    coc_px: np.ndarray           # (H, W) float32 signed diameter
    focus_distance: float
    fstop: float
    lens: LensConstants


def resolve_focus(depth_view: np.ndarray, camera: Camera, settings: DOFSettings,
                  header_focus: float | None = None, centre=None) -> tuple[float, str]:
    """Focus distance and where it came from: flag, pixel autofocus, header, centre autofocus.

    ``centre`` is the (x, y) array pixel of the display window's centre (with overscan it is not
    the array's centre); default the array centre."""
    if settings.focus_distance is not None:
        return check_focus(settings.focus_distance, camera, settings, from_user=True), "flag"
    if settings.focus_pixel is not None:
        d = autofocus_distance(depth_view, settings.focus_pixel)
        return check_focus(d, camera, settings, from_user=False), "focus pixel"
    if header_focus is not None and math.isfinite(header_focus) and header_focus > 0:
        return check_focus(header_focus, camera, settings, from_user=False), "header"
    d = autofocus_distance(depth_view, centre)
    return check_focus(d, camera, settings, from_user=False), "centre autofocus"


def compute_coc(depth_view: np.ndarray, camera: Camera, settings: DOFSettings,
                focus_distance: float, fstop: float) -> tuple[np.ndarray, LensConstants]:
    """Signed CoC diameter (H, W) float32 in pixels, negative in front of the focal plane."""
    lens = lens_constants(camera, settings, focus_distance, fstop)
    return coc_px(depth_view, lens), lens


def apply_gather_dof(color: np.ndarray, depth_view: np.ndarray, coc: np.ndarray, *,
                     stride: int = 1) -> np.ndarray:
    """The paper's gather DOF (see :mod:`ssaopost._kernels.gather`). ``stride`` > 1 samples
    every stride-th offset of the square window (a cheaper, noisier quality level)."""
    if not (isinstance(stride, int) and stride >= 1):
        raise ValueError(f"bug: stride must be a positive integer, got {stride!r}")
    color = np.ascontiguousarray(color, dtype=np.float32)
    out = np.empty_like(color)
    gather_dof(color, np.ascontiguousarray(depth_view, np.float32),
               np.ascontiguousarray(coc, np.float32), int(stride), out)
    return out


def apply_dof(color: np.ndarray, depth_view: np.ndarray, camera: Camera, settings: DOFSettings,
              *, header_focus: float | None = None, header_fstop: float | None = None,
              centre=None, overwrite_input: bool = False) -> DOFResult:
    """Depth of field of one frame. ``color`` (H, W, C) float32 scene-linear; input unchanged
    unless ``overwrite_input`` (then the lens method may reuse it for the result, saving a
    frame-sized buffer; the values are the same).

    ``centre``: array pixel of the display window's centre, for the centre autofocus."""
    focus, _source = resolve_focus(depth_view, camera, settings, header_focus, centre)
    fstop = settings.fstop or header_fstop or DEFAULT_FSTOP
    coc, lens = compute_coc(depth_view, camera, settings, focus, fstop)
    if settings.method == "gather":
        out = apply_gather_dof(color, depth_view, coc)
    else:
        from .axial_ca import axial_lens_dof, exact_axial_lens_dof
        from .dof_lens import apply_lens_dof

        lens_settings = dataclasses.replace(settings, max_coc_px=lens.max_coc_px)
        if settings.axial_ca != 0.0 and settings.axial_ca_exact:
            out = exact_axial_lens_dof(color, depth_view, coc, lens_settings,
                                       lens.coc_at_infinity_px)
        elif settings.axial_ca != 0.0:
            out = axial_lens_dof(color, depth_view, coc, lens_settings, lens.coc_at_infinity_px,
                                 overwrite_input=overwrite_input)
        else:
            out = apply_lens_dof(color, depth_view, coc, lens_settings,
                                 overwrite_input=overwrite_input)
    return DOFResult(out, coc, focus, fstop, lens)
