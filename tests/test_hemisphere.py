"""The paper's hemisphere SSAO: analytic cases, the naive reference, determinism."""

import numpy as np
import pytest
from conftest import make_camera, trace_planes
from reference import hemisphere_ao_reference
from tolerances import HEMISPHERE_FLIP_FRACTION, KERNEL_ATOL

from ssaopost._kernels._jit import threads
from ssaopost._kernels.hemisphere import hemisphere_ao
from ssaopost.ao.dispatch import compute_ao, shape_ao
from ssaopost.ao.hemisphere import (
    HEMISPHERE_BIAS_FRACTION,
    compute_hemisphere_ao,
    hemisphere_kernel,
)
from ssaopost.geometry.normals import prepare_normals, reconstruct_normals
from ssaopost.settings import AOSettings

HEMI = AOSettings(method="hemisphere", radius=0.5)


def test_fronto_parallel_plane_is_unoccluded():
    cam = make_camera(32, 24)
    depth, normals = trace_planes(cam, [((0, 0, -4.0), (0, 0, 1))])
    ao = compute_ao(depth, normals, cam, HEMI).ao
    assert ao.min() >= 0.99


def test_inner_corner_darker_than_open_plane(corner_scene):
    cam, depth, normals = corner_scene
    ao = compute_ao(depth, normals, cam, AOSettings(method="hemisphere", radius=1.0)).ao
    assert 0.0 <= ao.min() and ao.max() <= 1.0
    near_crease = ao[4:-4, 22:26].mean()
    open_walls = np.r_[ao[4:-4, 1:4].ravel(), ao[4:-4, -4:-1].ravel()].mean()
    assert near_crease < open_walls - 0.1


def test_sky_is_one_and_tiny_radius_costs_nothing():
    cam = make_camera(16, 12)
    depth = np.full((12, 16), np.inf, np.float32)
    normals = np.zeros((12, 16, 3), np.float32)
    assert (compute_ao(depth, normals, cam, HEMI).ao == 1).all()
    depth, normals = trace_planes(cam, [((0, -0.5, 0), (0, 1, 0)), ((0, 0, -3.0), (0, 0, 1))])
    ao = compute_ao(depth, normals, cam, AOSettings(method="hemisphere", radius=1e-5)).ao
    assert (ao == 1).all()


def test_kernel_matches_naive_reference(corner_scene):
    cam, depth, normals = corner_scene
    depth, normals = depth[:16, :16].copy(), normals[:16, :16].copy()
    depth[10:16, 0:3] = np.inf
    pts, noise = hemisphere_kernel(16, 3)
    radius = 0.6
    out = np.empty(depth.shape, np.float32)
    hemisphere_ao(depth, normals, pts, noise, cam.f_px, cam.cx, cam.cy, radius,
                  HEMISPHERE_BIAS_FRACTION * radius, out)
    ref = hemisphere_ao_reference(depth, normals, pts, noise, cam.f_px, cam.cx, cam.cy, radius,
                                  HEMISPHERE_BIAS_FRACTION * radius)
    diff = np.abs(out - ref)
    # identical up to rare depth-comparison flips at float rounding (one sample: 1/16)
    assert (diff > KERNEL_ATOL).mean() <= HEMISPHERE_FLIP_FRACTION
    assert diff.max() <= 1 / 16 + KERNEL_ATOL


def test_identical_at_one_and_two_threads(corner_scene):
    cam, depth, normals = corner_scene
    with threads(1):
        a = compute_hemisphere_ao(depth, normals, cam, HEMI, 0.5)
    with threads(2):
        b = compute_hemisphere_ao(depth, normals, cam, HEMI, 0.5)
    np.testing.assert_array_equal(a, b)
    c = compute_hemisphere_ao(depth, normals, cam, HEMI, 0.5)
    np.testing.assert_array_equal(a, c)


@pytest.mark.parametrize("bad", [0.0, np.nan, -1.0, np.inf, 1e10])
def test_nan_inf_sweep_stays_in_range(corner_scene, bad):
    cam, depth, normals = corner_scene
    from ssaopost.geometry.camera import linearize_depth

    raw = depth.copy()
    raw[::3, ::5] = bad
    d = linearize_depth(raw, "planar", cam)
    n = normals.copy()
    n[::4, ::3] = np.nan
    n[1::4, ::3] = 0.0
    n[2::4, ::3] *= 7.0  # unnormalised
    n[3::4, ::3] *= -1.0  # back-facing
    nv = prepare_normals(n, d, cam)
    assert np.isfinite(nv).all()
    ao = compute_ao(d, nv, cam, HEMI).ao
    assert np.isfinite(ao).all() and ao.min() >= 0 and ao.max() <= 1
    assert (ao[~np.isfinite(d)] == 1).all()


def test_reconstructed_normals_match_analytic(corner_scene):
    cam, depth, normals = corner_scene
    rebuilt = reconstruct_normals(depth, cam)
    cos = np.sum(rebuilt * normals, axis=-1)
    assert np.median(cos) > 0.9999
    assert (cos > 0.99).mean() > 0.95  # only the two crease columns (of 48) may mix


def test_shape_ao_strength_and_power():
    ao = np.array([0.0, 0.5, 1.0], np.float32)
    np.testing.assert_allclose(shape_ao(ao, 1.0, 1.0), ao)
    np.testing.assert_allclose(shape_ao(ao, 0.0, 1.0), 1.0)
    np.testing.assert_allclose(shape_ao(ao, 0.5, 2.0), [0.5, 0.625, 1.0])
