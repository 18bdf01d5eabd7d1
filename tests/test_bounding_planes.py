"""Issue 20: a large plane with nothing visible behind it (a ground, a floor, a wall) continues
where the depth buffer does not show it (ssaopost.ao.gtao.bounding_planes, BOUNDING_PLANES)."""

from __future__ import annotations

import numpy as np

from ssaopost._kernels import raycast as rk
from ssaopost.ao import gtao as gtao_mod
from ssaopost.ao.gtao import bounding_planes, compute_gtao
from ssaopost.geometry.camera import Camera
from ssaopost.measure import scenes
from ssaopost.settings import AOSettings

CAM = Camera(320, 240, 440.0, 160.0, 120.0, 50.0, 36.0)


def _rays(cam=CAM):
    i = (np.arange(cam.width) + 0.5 - cam.cx) / cam.f_px
    j = -(np.arange(cam.height) + 0.5 - cam.cy) / cam.f_px
    return np.meshgrid(i, j)


def test_the_ground_is_found_a_table_top_is_not():
    # a level camera 1.6 m above the ground; the left half of the frame shows a table top
    # 0.6 m above the ground (infinite towards the back), the right half the ground
    dx, dy = _rays()
    with np.errstate(divide="ignore"):
        t_ground = np.where(dy < 0, 1.6 / -dy, np.inf)
        t_table = np.where(dy < 0, 1.0 / -dy, np.inf)
    left = dx < 0
    depth = np.where(left, t_table, t_ground).astype(np.float32)
    normals = np.zeros(depth.shape + (3,), np.float32)
    normals[..., 1] = 1.0
    planes = bounding_planes(depth, normals, CAM)
    assert planes.shape == (1, 4), planes
    np.testing.assert_allclose(planes[0], [0.0, 1.0, 0.0, 1.6], atol=1e-3)
    # the table alone (nothing behind it) bounds what is seen
    planes = bounding_planes(np.where(left, t_table, np.inf).astype(np.float32), normals, CAM)
    np.testing.assert_allclose(planes[0], [0.0, 1.0, 0.0, 1.0], atol=1e-3)
    assert bounding_planes(depth, normals, CAM, max_planes=0).shape == (0, 4)
    assert bounding_planes(np.full(depth.shape, np.inf, np.float32), normals, CAM).shape == (0, 4)


def test_bump_mapped_normals_still_give_the_plane():
    dx, dy = _rays()
    with np.errstate(divide="ignore"):
        depth = np.where(dy < 0, 1.6 / -dy, np.inf).astype(np.float32)
    rng = np.random.default_rng(1)
    normals = np.zeros(depth.shape + (3,), np.float32)
    normals[..., 1] = 1.0
    normals[..., [0, 2]] = rng.normal(0.0, 0.15, depth.shape + (2,))      # about 9 degrees
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    planes = bounding_planes(depth, normals, CAM)
    np.testing.assert_allclose(planes[0], [0.0, 1.0, 0.0, 1.6], atol=2e-3)


def _column_rows(w=192, h=108):
    spec = scenes.SCENES["column_rows"]
    prims, _, _ = scenes.scene_arrays(spec)
    m = scenes.look_at(spec.eye, spec.target, spec.up)
    f_px = spec.focal_length_mm / spec.sensor_width_mm * w
    cam = Camera(w, h, float(f_px), 0.5 * w, 0.5 * h, spec.focal_length_mm, spec.sensor_width_mm)
    depth, nv, pv, pw, nw, pi = rk.empty_gbuffer(h, w)
    rk.render_gbuffer(prims, m, cam.f_px, cam.cx, cam.cy, depth, nv, pv, pw, nw, pi)
    truth = np.empty((h, w), np.float32)
    rk.ambient_occlusion(prims, pw, nw, pi, m[:3, 3].copy(), float(spec.ao_distance_m), 8, 0,
                         truth)
    return depth, nv, cam, truth, pw[..., 2], pi, spec.ao_distance_m


def test_the_ground_occludes_the_columns_lower_metre(monkeypatch):
    # the nearer columns' bases lie below the frame and the farther ones' ground in front is
    # hidden behind the columns before them: only the ground's plane, seen between the rows,
    # occludes their lower metre (truth about 0.5 at the base, 1 a metre up)
    depth, nv, cam, truth, height, prim, radius = _column_rows()
    sel = (prim >= 1) & (height < 1.0) & np.isfinite(depth)
    assert sel.sum() > 500
    bias = {}
    for k in (0, 3):
        monkeypatch.setattr(gtao_mod, "BOUNDING_PLANES", k)
        ao = compute_gtao(depth, nv, cam, AOSettings(quality="high"), radius).ao
        bias[k] = float(np.mean(ao[sel] - truth[sel]))
    assert bias[0] > 0.04, bias             # without the plane the lower metre is too bright
    assert abs(bias[3]) < 0.3 * bias[0], bias
