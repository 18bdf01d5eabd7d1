"""Normal policy: validate the given camera-space normals, repair what is broken, or rebuild."""

from __future__ import annotations

import warnings

import numpy as np

from ._kernels.normals import normals_from_depth
from .camera import Camera
from .errors import SsaoPostWarning


def reconstruct_normals(depth_view: np.ndarray, camera: Camera) -> np.ndarray:
    """Camera-space unit normals (H, W, 3) float32 from planar depth (+inf sky -> zero)."""
    depth_view = np.ascontiguousarray(depth_view, dtype=np.float32)
    out = np.empty(depth_view.shape + (3,), np.float32)
    normals_from_depth(depth_view, float(camera.f_px), float(camera.cx), float(camera.cy), out)
    return out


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
    with np.errstate(invalid="ignore", over="ignore"):
        # float32 is exact enough for a unit vector; huge components overflow to inf -> "bad"
        length = np.sqrt(n[..., 0] * n[..., 0] + n[..., 1] * n[..., 1] + n[..., 2] * n[..., 2])
        bad = ~np.isfinite(length) | (length < 1e-6)
        geometry = np.isfinite(depth_view)
        length[bad] = 1.0
        n /= length[..., None]
        n[bad] = 0.0
    del length
    need = bad & geometry
    if need.any():
        rebuilt = reconstruct_normals(depth_view, camera)
        n[need] = rebuilt[need]
        del rebuilt
        if need.mean() > 0.01:
            warnings.warn(f"{need.mean():.1%} of geometry pixels had zero or invalid normals; "
                          "rebuilt those from depth", SsaoPostWarning, stacklevel=2)
    # Back-facing normals (n . view_dir > 0, with view_dir from the camera to the point) flipped.
    h, w = depth_view.shape
    vx = (np.arange(w, dtype=np.float32) + 0.5 - camera.cx) / camera.f_px
    vy = -(np.arange(h, dtype=np.float32) + 0.5 - camera.cy) / camera.f_px
    facing = n[..., 0] * vx[None, :] + n[..., 1] * vy[:, None] - n[..., 2]
    flip = facing > 0
    del facing
    n[flip] = -n[flip]
    del flip
    n[~geometry] = 0.0
    return n
