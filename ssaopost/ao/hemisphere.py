"""AO method 'hemisphere': the paper's SSAO (a kernel of points in the normal-oriented
hemisphere tested against the depth buffer) and its silhouette-aware 4x4 blur.

The baseline the default GTAO (:mod:`ssaopost.ao.gtao`) is measured against. The kernels are
in :mod:`ssaopost._kernels.hemisphere`.
"""

from __future__ import annotations

import numpy as np

from .._kernels.hemisphere import depth_aware_box_blur, hemisphere_ao
from ..geometry.camera import Camera
from ..settings import AOSettings

#: learnopengl/the paper scale kernel points toward the centre: length lerp(0.1, 1, (i/N)^2).
HEMISPHERE_MIN_SCALE = 0.1
#: Depth bias against self-occlusion, as a fraction of the radius (learnopengl uses 0.025
#: scene units for a radius of 0.5, i.e. 5 %).
HEMISPHERE_BIAS_FRACTION = 0.05
#: The paper's blur: a 4x4 box (half size 2).
HEMISPHERE_BLUR_HALF = 2
#: Blur neighbours count only within this relative depth difference (silhouette guard).
BLUR_REL_DEPTH_TOLERANCE = 0.05


def hemisphere_kernel(n_samples: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The paper's sample kernel (N, 3) and 4x4 rotation noise (16, 3), tangent space."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1.0, 1.0, (n_samples, 3))
    pts[:, 2] = rng.uniform(0.0, 1.0, n_samples)
    pts /= np.maximum(np.linalg.norm(pts, axis=1, keepdims=True), 1e-9)
    pts *= rng.uniform(0.0, 1.0, (n_samples, 1))
    t = (np.arange(n_samples) / n_samples) ** 2
    pts *= (HEMISPHERE_MIN_SCALE + t * (1.0 - HEMISPHERE_MIN_SCALE))[:, None]
    noise = np.zeros((16, 3))
    noise[:, :2] = rng.uniform(-1.0, 1.0, (16, 2))
    return pts.astype(np.float64), noise.astype(np.float64)


def compute_hemisphere_ao(depth_view: np.ndarray, normal_view: np.ndarray, camera: Camera,
                          settings: AOSettings, radius_world: float) -> np.ndarray:
    """The paper's hemisphere SSAO followed by its (silhouette-aware) 4x4 blur."""
    depth_view = np.ascontiguousarray(depth_view, dtype=np.float32)
    normal_view = np.ascontiguousarray(normal_view, dtype=np.float32)
    kernel_pts, noise = hemisphere_kernel(settings.samples, settings.seed)
    raw = np.empty(depth_view.shape, np.float32)
    hemisphere_ao(depth_view, normal_view, kernel_pts, noise, float(camera.f_px),
                  float(camera.cx), float(camera.cy), float(radius_world),
                  float(HEMISPHERE_BIAS_FRACTION * radius_world), raw)
    if not settings.denoise:
        return raw
    out = np.empty_like(raw)
    depth_aware_box_blur(raw, depth_view, HEMISPHERE_BLUR_HALF, BLUR_REL_DEPTH_TOLERANCE, out)
    return out
