"""The paper's gather DOF and the CoC plumbing."""

import numpy as np
import pytest
from conftest import make_camera, textured
from reference import gather_dof_reference
from tolerances import KERNEL_ATOL, KERNEL_RTOL

from ssaopost._kernels._jit import threads
from ssaopost.dof.dispatch import apply_dof
from ssaopost.dof.gather import apply_gather_dof
from ssaopost.dof.optics import LensConstants, coc_px
from ssaopost.settings import DOFSettings

GATHER = DOFSettings(method="gather", fstop=1.4, focus_distance=1.0)


def test_constant_image_unchanged():
    cam = make_camera(32, 24)
    color = np.full((24, 32, 4), 0.37, np.float32)
    depth = np.linspace(0.3, 10, 32 * 24, dtype=np.float32).reshape(24, 32)
    out = apply_dof(color, depth, cam, GATHER).color
    np.testing.assert_allclose(out, color, rtol=1e-6)


def test_scene_at_focus_unchanged():
    cam = make_camera(32, 24)
    color = textured(24, 32)
    depth = np.full((24, 32), 1.0, np.float32)
    res = apply_dof(color, depth, cam, GATHER)
    assert np.abs(res.coc_px).max() < 1e-4
    np.testing.assert_array_equal(res.color, color)


def test_kernel_matches_naive_reference():
    rng = np.random.default_rng(1)
    color = textured(16, 16, seed=2)
    depth = rng.uniform(0.5, 4.0, (16, 16)).astype(np.float32)
    depth[3:6, 3:9] = 0.6  # a near block
    coc = coc_px(depth, LensConstants(0.02, 300.0, 1.5, 9.0))
    out = apply_gather_dof(color, depth, coc)
    ref = gather_dof_reference(color, depth, coc)
    np.testing.assert_allclose(out, ref, rtol=KERNEL_RTOL, atol=KERNEL_ATOL)


def test_no_bleed_of_sharp_foreground_into_blurred_background():
    cam = make_camera(48, 32)
    color = np.zeros((32, 48, 4), np.float32)
    color[..., 3] = 1
    depth = np.full((32, 48), 20.0, np.float32)  # far, blurred background (black)
    depth[:, 20:28] = 1.0                         # in-focus bright bar
    color[:, 20:28, :3] = 1.0
    out = apply_dof(color, depth, cam, DOFSettings(method="gather", fstop=1.0,
                                                   focus_distance=1.0, max_coc_px=12)).color
    # background pixels next to the bar stay background: no bright halo
    assert out[:, 14:19, :3].max() < 1e-6
    np.testing.assert_array_equal(out[:, 20:28], color[:, 20:28])


def test_identical_at_one_and_two_threads():
    cam = make_camera(48, 32)
    color = textured(32, 48)
    depth = np.linspace(0.3, 8, 48 * 32, dtype=np.float32).reshape(32, 48)
    with threads(1):
        a = apply_dof(color, depth, cam, GATHER).color
    with threads(2):
        b = apply_dof(color, depth, cam, GATHER).color
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("focus", [0.06, 1.0, np.inf])
def test_hdr_negative_and_sky_stay_finite(focus):
    cam = make_camera(32, 24)
    color = textured(24, 32)
    color[5, 5, :3] = 1e5
    color[12:, 16:, :3] = -0.5  # renderer filter ringing can leave negative colour
    depth = np.full((24, 32), 3.0, np.float32)
    depth[:, :8] = np.inf
    res = apply_dof(color, depth, cam, DOFSettings(method="gather", fstop=0.5, focus_distance=focus))
    assert np.isfinite(res.color).all() and np.isfinite(res.coc_px).all()
    assert res.color[..., :3].min() < 0  # negative values are kept, not clipped
