"""Shared fixtures: tiny analytic scenes written as EXR files in tmp_path."""

from __future__ import annotations

import numpy as np
import pytest

from ssaopost._kernels import _jit
from ssaopost.geometry.camera import Camera


@pytest.fixture(autouse=True, scope="session")
def _parallel_even_on_small_images():
    """Test images are small: let every launch run in parallel bands anyway, so the 1-thread vs
    2-thread determinism tests compare serial with truly banded runs."""
    saved = _jit.MIN_PARALLEL_ELEMENTS
    _jit.MIN_PARALLEL_ELEMENTS = 0
    yield
    _jit.MIN_PARALLEL_ELEMENTS = saved


def make_camera(w=48, h=32, fov_deg=60.0) -> Camera:
    f_px = 0.5 * w / np.tan(np.radians(fov_deg) / 2)
    return Camera(w, h, float(f_px), w / 2, h / 2, float(f_px * 36.0 / w), 36.0)


def pixel_rays(cam: Camera):
    """Unnormalised view rays (dx, dy, -1) through every pixel centre, shape (H, W, 3)."""
    i = (np.arange(cam.width) + 0.5 - cam.cx) / cam.f_px
    j = -(np.arange(cam.height) + 0.5 - cam.cy) / cam.f_px
    d = np.empty((cam.height, cam.width, 3))
    d[..., 0] = i[None, :]
    d[..., 1] = j[:, None]
    d[..., 2] = -1.0
    return d


def trace_planes(cam: Camera, planes):
    """Planar depth and normals of the nearest of several planes (point, normal); inf = sky."""
    d = pixel_rays(cam)
    depth = np.full((cam.height, cam.width), np.inf)
    normals = np.zeros((cam.height, cam.width, 3))
    for point, normal in planes:
        point = np.asarray(point, float)
        normal = np.asarray(normal, float) / np.linalg.norm(normal)
        denom = d @ normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (point @ normal) / denom   # ray p = t * d, planar depth = t (since d.z = -1)
        hit = (t > 1e-6) & np.isfinite(t) & (t < depth)
        depth[hit] = t[hit]
        normals[hit] = normal
    # orient toward the camera
    facing = np.sum(normals * d, axis=-1) > 0
    normals[facing] *= -1
    return depth.astype(np.float32), normals.astype(np.float32)


def textured(h, w, seed=0, channels=4):
    rng = np.random.default_rng(seed)
    c = rng.uniform(0.05, 1.0, (h, w, channels)).astype(np.float32)
    if channels == 4:
        c[..., 3] = 1.0
    return c


def write_frame(path, color, depth, normals=None, *, names=("R", "G", "B", "A"),
                depth_name="Z", normal_names=("N.X", "N.Y", "N.Z"), extra=None, attributes=None):
    from ssaopost.io.exr import write_channels

    ch = {n: color[..., k] for k, n in enumerate(names[:color.shape[-1]])}
    formats = {n: "half" for n in ch}
    d = np.where(np.isfinite(depth), depth, 1e10).astype(np.float32)
    ch[depth_name] = d
    if normals is not None:
        for k, n in enumerate(normal_names):
            ch[n] = normals[..., k]
    for n, a in (extra or {}).items():
        ch[n] = a
    write_channels(path, ch, formats=formats, attributes=attributes)
    return path


@pytest.fixture
def corner_scene():
    """An inner 90 degree corner: two walls at +-45 degrees meeting in a vertical crease at
    depth 3 in the middle of the image (columns 23/24)."""
    cam = make_camera(48, 32, 60.0)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))])
    return cam, depth, normals


@pytest.fixture
def frame_file(tmp_path, corner_scene):
    cam, depth, normals = corner_scene
    color = textured(cam.height, cam.width)
    return write_frame(tmp_path / "frame.exr", color, depth, normals)
