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


def _wall_point_ao(h, radius, n=2000):
    """Cosine-weighted AO of a point on a wall h above an infinite floor (normal along the
    wall's, cut-off radius): 1 minus the measure of the directions that meet the floor within
    radius, on an (n x n) midpoint grid of the cosine-weighted disc parametrisation."""
    u = (np.arange(n) + 0.5) / n
    s2, phi = np.meshgrid(u, 2.0 * np.pi * u)
    down = np.sqrt(s2) * np.sin(phi)        # the direction's component towards the floor
    return 1.0 - float(np.mean(down * radius > h))


def test_a_floor_under_a_tenth_of_the_frame_is_found():
    # a level camera 0.63 m above a floor looking at a wall 12 m away (the principal point low
    # in the frame): the floor, seen at 3 degrees, is 7 % of the frame (a grazing floor below a
    # backdrop, as the bokeh scenes' and the generated fence's), and the wall's band within R
    # of the floor is occluded by it (analytic truth); without the floor's plane the march
    # alone leaves that band too bright
    cam = Camera(320, 240, 440.0, 160.0, 200.0, 50.0, 36.0)
    dx, dy = _rays(cam)
    with np.errstate(divide="ignore"):
        t_floor = np.where(dy < 0, 0.63 / -dy, np.inf)
    depth = np.minimum(t_floor, 12.0).astype(np.float32)
    floor = t_floor < 12.0
    assert 0.05 < floor.mean() < 0.1
    normals = np.zeros(depth.shape + (3,), np.float32)
    normals[..., 2] = np.where(floor, 0.0, 1.0)
    normals[..., 1] = np.where(floor, 1.0, 0.0)
    planes = bounding_planes(depth, normals, cam)
    assert planes.shape == (2, 4), planes
    np.testing.assert_allclose(planes[1], [0.0, 1.0, 0.0, 0.63], atol=1e-3)
    radius = 0.3
    ao = compute_gtao(depth, normals, cam, AOSettings(quality="high"), radius).ao
    height = 0.63 + dy * 12.0               # of each wall pixel above the floor
    band = ~floor & (height > 0.02) & (height < 0.25)
    assert band.sum() > 100
    truth = np.vectorize(lambda h: _wall_point_ao(h, radius, 400))(height[band])
    assert abs(float(np.mean(ao[band] - truth))) < 0.01, float(np.mean(ao[band] - truth))
