"""Normal policy: validate the given camera-space normals, repair what is broken, or rebuild."""

from __future__ import annotations

import warnings

import numpy as np

from .._kernels.normals import normals_from_depth, repair_normals
from ..errors import SsaoPostWarning
from .camera import Camera


def reconstruct_normals(depth_view: np.ndarray, camera: Camera) -> np.ndarray:
    """Camera-space unit normals (H, W, 3) float32 from planar depth (+inf sky -> zero)."""
    from .._kernels import use_kernels

    depth_view = np.ascontiguousarray(depth_view, dtype=np.float32)
    if not use_kernels():
        return normals_from_depth_numpy(depth_view, float(camera.f_px), float(camera.cx),
                                        float(camera.cy))
    out = np.empty(depth_view.shape + (3,), np.float32)
    normals_from_depth(depth_view, float(camera.f_px), float(camera.cx), float(camera.cy), out)
    return out


def normals_from_depth_numpy(depth_view: np.ndarray, f_px: float, cx: float,
                             cy: float) -> np.ndarray:
    """The NumPy form of the ``normals_from_depth`` kernel (same neighbour choice and sign;
    float64, so equal to it to rounding): for :func:`ssaopost._kernels.numpy_only`."""
    z = depth_view.astype(np.float64)
    h, w = z.shape
    finite = z < np.inf
    xs = (np.arange(w) + 0.5 - cx) / f_px
    ys = -(np.arange(h) + 0.5 - cy) / f_px
    with np.errstate(invalid="ignore", over="ignore"):
        p = np.stack([xs[None, :] * z, ys[:, None] * z, -z], axis=-1)   # view-space positions

    def tangent(axis):
        # of the two neighbours along ``axis``, the one with the smaller depth step (the -1
        # side on a tie), as (neighbour - pixel) * side; 0 where neither is finite
        t = np.zeros((h, w, 3))
        best = np.full((h, w), np.inf)
        for side in (-1, 1):
            zn = np.full((h, w), np.inf)
            pn = np.zeros((h, w, 3))
            src = slice(1, None) if side == 1 else slice(None, -1)
            dst = slice(None, -1) if side == 1 else slice(1, None)
            if axis == 1:
                zn[:, dst], pn[:, dst] = z[:, src], p[:, src]
            else:
                zn[dst], pn[dst] = z[src], p[src]
            with np.errstate(invalid="ignore"):
                d = np.abs(zn - z)
                take = (zn < np.inf) & (d < best)
            best = np.where(take, d, best)
            with np.errstate(invalid="ignore"):
                t = np.where(take[..., None], (pn - p) * side, t)
        return t

    tx = tangent(1)
    ty = -tangent(0)                       # -ty points up
    n = np.cross(tx, ty)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        length = np.sqrt(np.sum(n * n, axis=-1))
        ok = (length > 0) & (length < np.inf)
        n = n / np.where(ok, length, 1.0)[..., None]
        facing = np.stack([-xs[None, :] * z, -ys[:, None] * z, z], axis=-1)
        facing /= np.sqrt(np.sum(facing * facing, axis=-1))[..., None]
    n = np.where(ok[..., None], n, facing)
    n[~finite] = 0.0
    return n.astype(np.float32)


def prepare_normals(normal_view: np.ndarray | None, depth_view: np.ndarray,
                    camera: Camera, *, overwrite_input: bool = False) -> np.ndarray:
    """Unit camera-space normals for every geometry pixel.

    Given normals are renormalised (anti-aliased edge normals are shorter than 1). Pixels whose
    normal is zero, NaN or infinite are replaced by the depth-derived normal; normals facing
    away from the camera (possible on silhouettes and with flipped geometry) are flipped to face
    it. No normals at all: all rebuilt from depth, with a warning.

    ``normal_view`` is not modified unless ``overwrite_input`` (then a float32 C-contiguous
    array is repaired in place and returned, saving a frame-sized copy).
    """
    if normal_view is None:
        warnings.warn("no normal channels; reconstructing normals from depth",
                      SsaoPostWarning, stacklevel=2)
        return reconstruct_normals(depth_view, camera)
    if overwrite_input and normal_view.dtype == np.float32 and normal_view.flags.c_contiguous \
            and normal_view.flags.writeable:
        n = normal_view
    else:
        n = np.array(normal_view, dtype=np.float32)  # a copy: the caller's array is not modified
    depth = np.ascontiguousarray(depth_view, dtype=np.float32)
    if n.shape != depth.shape + (3,):
        raise ValueError(f"normal_view must be {depth.shape + (3,)}, got {n.shape}")
    counts = np.zeros((depth.shape[0], 2), np.int64)
    repair_normals(n, depth, float(camera.f_px), float(camera.cx), float(camera.cy), counts)
    repaired, geometry = (int(v) for v in counts.sum(axis=0))
    if geometry and repaired > 0.01 * geometry:
        warnings.warn(f"{repaired / geometry:.1%} of geometry pixels had zero or invalid normals; "
                      "rebuilt those from depth", SsaoPostWarning, stacklevel=2)
    return n
