"""Depth-kind detection on a scene full of silhouettes (the case that once read planar depth
as 1/Z: triples across depth jumps voted at random)."""

import numpy as np
import pytest
from conftest import make_camera, pixel_rays, trace_planes

from ssaopost.geometry.spaces import detect_depth_kind


@pytest.fixture(scope="module")
def fence():
    cam = make_camera(160, 96, 50.0)
    depth, _n = trace_planes(cam, [((0, -1.0, 0), (0, 1, 0)), ((0, 0, -6.0), (0, 0, 1))])
    cols = (np.arange(160) // 8) % 2 == 0          # thin bars 1.2 units from the camera
    depth[:, cols] = np.minimum(depth[:, cols], 1.2)
    return cam, depth


def test_planar_with_silhouettes_is_planar(fence):
    cam, depth = fence
    assert detect_depth_kind(depth, cam).kind == "planar"


def test_inverse_and_radial_are_found(fence):
    cam, depth = fence
    inv = (1.0 / depth).astype(np.float32)
    assert detect_depth_kind(inv, cam).kind == "inverse"
    ray = np.linalg.norm(pixel_rays(cam), axis=-1)
    assert detect_depth_kind((depth * ray).astype(np.float32), cam).kind == "radial"
