"""Normal policy: validate the given camera-space normals, repair what is broken, or rebuild."""

from __future__ import annotations

import warnings

import numpy as np

from ._kernels.normals import normals_from_depth, repair_normals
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
