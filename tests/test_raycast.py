"""The reference-scene ray caster: analytic AO, thin-lens geometry, conventions, determinism."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from ssaopost._kernels import raycast as rk
from ssaopost._kernels._jit import threads
from ssaopost.errors import SettingsError
from ssaopost.io import exr
from ssaopost.measure import scenes
from ssaopost.measure.scenes import Box, Lighting, Material, Plane, SceneSpec, Sphere

GREY = {"grey": Material((0.5, 0.5, 0.5))}
NO_SUN = Lighting(sun_rgb=(0.0, 0.0, 0.0))


def _spec(primitives, materials=GREY, eye=(0.0, 0.0, 1.0), target=(0.0, 5.0, 0.0),
          focal=35.0, fstop=2.0, focus_point=(0.0, 5.0, 0.0), ao_distance=0.5,
          lighting=Lighting()):
    return SceneSpec(name="test", description="", exercises="", materials=materials,
                     primitives=tuple(primitives), eye=eye, target=target,
                     focal_length_mm=focal, fstop=fstop, focus_point=focus_point,
                     ao_distance_m=ao_distance, lighting=lighting)


def _ao_at(primitives, points, normals, prim, ao_distance, strata=64, seed=0):
    """AO at world points (N, 3) with normals (N, 3) lying on primitive ``prim``."""
    prims, _m, _e = scenes.scene_arrays(_spec(primitives))
    pts = np.ascontiguousarray(np.asarray(points, np.float64)[None])
    nrm = np.ascontiguousarray(np.asarray(normals, np.float64)[None])
    idx = np.full(pts.shape[:2], prim, np.int32)
    out = np.empty(pts.shape[:2], np.float32)
    rk.ambient_occlusion(prims, pts, nrm, idx, np.zeros(3), float(ao_distance), strata, seed, out)
    return out[0].astype(np.float64)


def _wall_prediction(a):
    a = min(a, 1.0)
    return 1.0 - (math.acos(a) - a * math.sqrt(1.0 - a * a)) / math.pi


FLOOR = Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "grey")


# ----------------------------------------------------------------------------- AO, analytic

def test_open_plane_ao_is_one():
    spec = _spec([FLOOR], eye=(0.0, 0.0, 0.7), target=(0.3, 4.0, 0.0), ao_distance=2.0)
    r = scenes.render_scene(spec, 48, 32, ao_rays=64, dof_rays=4, aa_rays=4, measure_noise=False)
    geo = np.isfinite(r.depth_view)
    assert 0.3 < geo.mean() < 1.0          # floor and sky both present
    assert np.all(r.ao[geo] == 1.0)
    assert np.all(r.ao[~geo] == 0.0)
    # points given directly, at grazing and random positions, also open
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(-50, 50, (40, 2)), np.zeros(40)]
    ao = _ao_at([FLOOR], pts, np.tile([0.0, 0.0, 1.0], (40, 1)), 0, 10.0, strata=16)
    assert np.all(ao == 1.0)


@pytest.mark.parametrize("a", [1e-9, 0.1, 0.3, 0.5, 0.7, 0.9, 1.0, 1.5])
@pytest.mark.parametrize("wall", ["plane", "rotated_box"])
def test_wall_crease_matches_formula(a, wall):
    """Floor point at distance d from the foot of an infinite wall: 1 - (acos a - a sqrt(1-a^2))/pi."""
    radius = 0.8
    d = a * radius
    if wall == "plane":
        wall_prim = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), "grey")
        along, outward = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    else:  # a thick box, yawed 30 degrees, with its +X face through the origin
        yaw = math.radians(30.0)
        outward = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        along = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        centre = -outward * 5.0
        wall_prim = Box(tuple(centre), (5.0, 500.0, 500.0), "grey", (0.0, 0.0, 30.0))
    ts = np.linspace(-3.0, 3.0, 24)
    pts = d * outward[None] + ts[:, None] * along[None]
    ao = _ao_at([FLOOR, wall_prim], pts, np.tile([0.0, 0.0, 1.0], (len(ts), 1)), 0, radius)
    expected = _wall_prediction(a)
    assert np.max(np.abs(ao - expected)) < 0.006, (ao.min(), ao.max(), expected)
    assert abs(ao.mean() - expected) < 0.002
    if a < 1e-6:
        assert abs(ao.mean() - 0.5) < 0.002


@pytest.mark.parametrize("h_over_r", [0.2, 0.5, 0.8])
def test_ceiling_slab_matches_formula(h_over_r):
    """Under an infinite ceiling at height h, cosine-weighted open fraction is (h/R)^2."""
    radius = 1.5
    h = h_over_r * radius
    ceiling = Box((0.0, 0.0, h + 0.5), (1e3, 1e3, 0.5), "grey", (0.0, 0.0, 17.0))
    pts = np.c_[np.linspace(-2, 2, 16), np.linspace(1, -1, 16), np.zeros(16)]
    ao = _ao_at([FLOOR, ceiling], pts, np.tile([0.0, 0.0, 1.0], (16, 1)), 0, radius)
    assert np.max(np.abs(ao - h_over_r ** 2)) < 0.006


def test_sphere_on_plane_contact_is_dark_and_far_is_open():
    sphere = Sphere((0.0, 0.0, 0.5), 0.5, "grey")
    pts = np.array([[0.02, 0.0, 0.0], [0.3, 0.0, 0.0], [3.0, 0.0, 0.0]])
    ao = _ao_at([FLOOR, sphere], pts, np.tile([0.0, 0.0, 1.0], (3, 1)), 0, 0.5)
    assert ao[0] < ao[1] < ao[2] == 1.0
    assert ao[0] < 0.35


def test_no_point_gives_zero_and_ao_is_a_fraction_of_rays():
    prims, _m, _e = scenes.scene_arrays(_spec([FLOOR]))
    pts = np.zeros((2, 3, 3))
    nrm = np.zeros((2, 3, 3))
    nrm[..., 2] = 1.0
    idx = np.array([[0, -1, 0], [-1, 0, -1]], np.int32)
    out = np.full((2, 3), 7.0, np.float32)
    rk.ambient_occlusion(prims, pts, nrm, idx, np.zeros(3), 1.0, 3, 0, out)
    assert np.array_equal(out, np.where(idx >= 0, 1.0, 0.0))


# ----------------------------------------------------------------------------- intersection

def test_rotated_box_hits_lie_on_its_surface():
    box = Box((0.3, -0.2, 0.5), (0.4, 0.2, 0.7), "grey", (25.0, -40.0, 70.0))
    prims, _m, _e = scenes.scene_arrays(_spec([box]))
    rot = prims[0, 8:17].reshape(3, 3)
    half = np.array(box.half_extents)
    rng = np.random.default_rng(3)
    hits = exits = 0
    for _ in range(300):
        o = rng.normal(size=3) * 3.0
        target = np.array(box.centre) + rng.uniform(-1, 1, 3) * 0.8
        d = target - o
        d /= np.linalg.norm(d)
        t, face = rk.intersect(prims, 0, *o, *d, 0.0, math.inf)
        local = lambda p: (np.atleast_2d(p) - np.array(box.centre)) @ rot  # noqa: E731
        inside = lambda p: np.all(np.abs(local(p)) <= half, axis=-1)  # noqa: E731
        if face < 0:
            # a miss: no point along the ray is inside (dense check)
            assert not inside(o + np.linspace(0, 10, 4001)[:, None] * d).any()
            continue
        hits += 1
        p = o + t * d
        lp = local(p)[0]
        assert abs(np.max(np.abs(lp) / half) - 1.0) < 1e-9
        n = np.array(rk.surface_normal(prims, 0, face, *p))
        assert abs(np.linalg.norm(n) - 1.0) < 1e-12
        if inside(o)[0]:   # leaving through the exit face, outward normal along the ray
            exits += 1
            assert inside(o + (t - 1e-6) * d)[0] and not inside(o + (t + 1e-6) * d)[0]
            assert np.dot(n, d) > 0
        else:
            assert not inside(o + (t - 1e-6) * d)[0] and inside(o + (t + 1e-6) * d)[0]
            assert np.dot(n, d) < 0
    assert hits > 100 and exits > 0


def test_sphere_and_plane_intersections():
    prims, _m, _e = scenes.scene_arrays(_spec([Sphere((0.0, 5.0, 0.0), 1.0, "grey"), FLOOR]))
    t, f = rk.intersect(prims, 0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, math.inf)
    assert f == 0 and abs(t - 4.0) < 1e-12
    t, f = rk.intersect(prims, 0, 0.0, 5.0, 0.0, 0.0, 1.0, 0.0, 0.0, math.inf)  # from inside
    assert f == 0 and abs(t - 1.0) < 1e-12
    t, f = rk.intersect(prims, 1, 0.0, 0.0, 2.0, 0.0, 0.6, -0.8, 0.0, math.inf)
    assert f == 0 and abs(t - 2.5) < 1e-12
    t, f = rk.intersect(prims, 1, 0.0, 0.0, 2.0, 0.0, 0.6, -0.8, 0.0, 2.0)  # beyond tmax
    assert f < 0 and t == math.inf


# ----------------------------------------------------------------------------- camera / gbuffer

def test_gbuffer_conventions_on_a_fronto_parallel_wall_and_floor():
    wall = Plane((0.0, 4.0, 0.0), (0.0, -1.0, 0.0), "grey")
    spec = _spec([wall], eye=(0.0, 0.0, 1.0), target=(0.0, 5.0, 1.0))
    r = scenes.render_scene(spec, 40, 24, ao_rays=4, dof_rays=4, aa_rays=4, measure_noise=False)
    assert np.allclose(r.depth_view, 4.0, rtol=1e-6)
    assert np.allclose(r.normal_view, [0.0, 0.0, 1.0], atol=1e-6)
    cam = r.camera
    x, y, z = cam.pixel_to_view(np.arange(40)[None, :], np.arange(24)[:, None], r.depth_view)
    assert np.allclose(r.position_view[..., 0], x, atol=1e-5)
    assert np.allclose(r.position_view[..., 1], y, atol=1e-5)
    assert np.allclose(r.position_view[..., 2], z, atol=1e-5)
    # tilted camera over a floor: the camera-space normal is R^T (0, 0, 1), N.z > 0
    spec = _spec([FLOOR], eye=(0.0, 0.0, 1.0), target=(1.0, 3.0, -0.5))
    r = scenes.render_scene(spec, 40, 24, ao_rays=4, dof_rays=4, aa_rays=4, measure_noise=False)
    geo = np.isfinite(r.depth_view)
    expected = r.cam_to_world[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    assert geo.any() and np.allclose(r.normal_view[geo], expected, atol=1e-6)
    assert np.all(r.normal_view[~geo] == 0.0) and np.all(r.ao[~geo] == 0.0)
    # planar depth: every floor pixel's camera-space point lies on the floor plane
    m = r.cam_to_world
    p_world = r.position_view[geo].astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    assert np.max(np.abs(p_world[:, 2])) < 1e-5 * r.depth_view[geo].max()


def test_sphere_depth_at_the_centre_pixel():
    spec = _spec([Sphere((0.0, 6.0, 1.0), 1.5, "grey")], eye=(0.0, 0.0, 1.0),
                 target=(0.0, 6.0, 1.0))
    r = scenes.render_scene(spec, 41, 31, ao_rays=4, dof_rays=4, aa_rays=4, measure_noise=False)
    # pixel (20, 15) is centred on the optical axis for odd sizes
    assert abs(r.depth_view[15, 20] - 4.5) < 1e-5
    assert np.allclose(r.normal_view[15, 20], [0, 0, 1], atol=1e-6)


# ----------------------------------------------------------------------------- thin lens

def _colour(spec, w, h, lens_radius, focus, strata, seed=0):
    prims, mats, env = scenes.scene_arrays(spec)
    m = scenes.look_at(spec.eye, spec.target)
    f_px = spec.focal_length_mm / spec.sensor_width_mm * w
    out = np.empty((h, w, 3), np.float32)
    rk.render_colour(prims, mats, env, m, f_px, 0.5 * w, 0.5 * h, float(lens_radius),
                     float(focus), strata, seed, out, 1.0, np.zeros(1),
                     np.zeros((1, 1)), 0.0, 0.0)
    return out, f_px


def _textured_spec():
    mats = {"floor": Material((0.6, 0.5, 0.4), (0.1, 0.1, 0.1), "checker", 0.3),
            "box": Material((0.2, 0.4, 0.8), (0.9, 0.9, 0.9), "bricks", 0.2, 0.1),
            "ball": Material((0.8, 0.2, 0.2))}
    prims = [Plane((0, 0, 0), (0, 0, 1), "floor"),
             Box((0.3, 3.0, 0.4), (0.4, 0.4, 0.4), "box", (0, 0, 30)),
             Sphere((-0.6, 2.0, 0.3), 0.3, "ball"),
             Plane((0, 8, 0), (0, -1, 0), "box")]   # a back wall: no far, aliased floor
    return _spec(prims, mats, eye=(0.0, 0.0, 0.8), target=(0.0, 3.0, 0.3))


def test_thin_lens_with_vanishing_aperture_equals_pinhole():
    spec = _textured_spec()
    pin, _ = _colour(spec, 48, 32, 0.0, 1.0, 4)
    errs = []
    for radius in (2e-2, 2e-3, 2e-4, 1e-9):
        dof, _ = _colour(spec, 48, 32, radius, 3.0, 4)
        errs.append(float(np.mean(np.abs(dof - pin))))
    assert errs[0] > errs[1] > errs[2] > errs[3]
    dof, _ = _colour(spec, 48, 32, 1e-9, 3.0, 4)
    assert np.allclose(dof, pin, atol=1e-5)


def test_focus_plane_stays_sharp_at_any_aperture():
    """Every lens ray aimed at a point of the focus plane meets that point: no blur there."""
    mats = {"wall": Material((0.8, 0.3, 0.2), (0.9, 0.9, 0.85), "bricks", 0.15, 0.1)}
    wall = Plane((0.0, 2.5, 0.0), (0.0, -1.0, 0.0), "wall")
    spec = _spec([wall], mats, eye=(0.0, 0.0, 1.0), target=(0.0, 2.5, 1.0), lighting=NO_SUN)
    pin, _ = _colour(spec, 48, 32, 0.0, 1.0, 4)
    dof, _ = _colour(spec, 48, 32, 0.2, 2.5, 4)
    assert pin.std() > 0.02
    assert np.allclose(dof, pin, atol=1e-4)


@pytest.mark.parametrize("depth,focus", [(2.0, 1.0), (1.0, 3.0)])
def test_defocused_step_edge_has_the_thin_lens_disc_profile(depth, focus):
    """A vertical step edge at depth Z through a lens focused at S is blurred by a disc of
    diameter (f/N) f_px |1/S - 1/Z|: its profile is the disc's segment-area fraction."""
    mats = {"step": Material((1.0, 1.0, 1.0), (0.0, 0.0, 0.0), "checker", 100.0)}
    # checker cell boundary at x = 0 only (the plane point is offset to keep z, y in one cell)
    wall = Plane((0.0, depth, -50.0), (0.0, -1.0, 0.0), "step")
    light = Lighting(sun_rgb=(0, 0, 0), ambient_above=(1, 1, 1), ambient_below=(1, 1, 1))
    spec = _spec([wall], mats, eye=(0.0, 0.0, 0.0), target=(0.0, 1.0, 0.0), lighting=light)
    w, h = 64, 4
    lens_radius = 0.3
    img, f_px = _colour(spec, w, h, lens_radius, focus, 16)
    profile = img[..., 0].mean(axis=0).astype(np.float64)
    diameter = 2 * lens_radius * f_px * abs(1 / focus - 1 / depth)
    assert 10 < diameter < 40
    rho = 0.5 * diameter
    xs = np.arange(w) + 0.5 - 0.5 * w
    sub = np.linspace(-0.5, 0.5, 41)[None, :] + xs[:, None]   # box filter over the pixel
    a = np.clip(-sub / rho, -1.0, 1.0)
    frac = (np.arccos(a) - a * np.sqrt(1 - a * a)) / np.pi   # share of the disc right of the edge
    expected = frac.mean(axis=1)
    assert np.max(np.abs(profile - expected)) < 0.03
    assert np.all(profile[:3] < 1e-6) and np.all(profile[-3:] > 1 - 1e-6)


# ----------------------------------------------------------------------------- the catalogue

TINY = dict(ao_rays=16, dof_rays=16, aa_rays=4, measure_noise=False)


def test_catalogue_scenes_render_finite_at_tiny_size():
    assert len(scenes.SCENES) >= 5
    for name in scenes.SCENES:
        r = scenes.render_scene(name, 32, 18, **TINY)
        geo = np.isfinite(r.depth_view)
        for arr in (r.colour_pinhole, r.colour_dof, r.normal_view, r.position_view, r.ao):
            assert np.all(np.isfinite(arr)), name
        assert np.all(r.depth_view[~geo] == np.inf) and not np.isnan(r.depth_view).any()
        assert np.all(r.depth_view[geo] > 0)
        assert np.all((r.ao >= 0) & (r.ao <= 1))
        lengths = np.linalg.norm(r.normal_view, axis=-1)
        assert np.allclose(lengths[geo], 1.0, atol=1e-5) and np.all(lengths[~geo] == 0)
        facing = np.sum(r.normal_view * r.position_view, axis=-1)   # n . p < 0: faces the eye
        assert np.all(facing[geo] < 1e-6 * r.depth_view[geo]), name
        assert np.all(r.colour_pinhole >= 0) and np.all(r.colour_dof >= 0)


def test_catalogue_covers_the_issue():
    def prims(kind):
        return sum(isinstance(p, kind) for s in scenes.SCENES.values() for p in s.primitives)
    assert prims(Plane) and prims(Sphere) and prims(Box)
    assert any(any(p.rotation_deg != (0.0, 0.0, 0.0) for p in s.primitives if isinstance(p, Box))
               for s in scenes.SCENES.values())
    r = scenes.render_scene("sky_objects", 32, 18, **TINY)
    assert r.sky.mean() > 0.3
    r = scenes.render_scene("depth_range", 64, 36, **TINY)
    d = r.depth_view[np.isfinite(r.depth_view)]
    assert d.min() < 0.6 and d.max() > 150


def test_render_is_identical_on_one_and_two_threads():
    kw = dict(ao_rays=16, dof_rays=16, aa_rays=4, measure_noise=False)
    with threads(1):
        a = scenes.render_scene("fence", 40, 24, **kw)
    with threads(2):
        b = scenes.render_scene("fence", 40, 24, **kw)
    for name in ("colour_pinhole", "colour_dof", "depth_view", "normal_view", "ao"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_seeds_change_the_noise_only():
    a = scenes.render_scene("corner_contact", 32, 18, ao_rays=64, dof_rays=16, aa_rays=4,
                            seed=0, measure_noise=True)
    assert a.noise["ao_pass"]["rms_diff"] > 0
    assert a.noise["ao_pass"]["per_render_sigma_estimate"] < 0.05
    assert a.noise["dof_beauty_rgb"]["per_render_sigma_estimate"] < 0.1


def test_sample_counts_must_be_perfect_squares():
    with pytest.raises(SettingsError):
        scenes.render_scene("fence", 8, 8, ao_rays=200)
    with pytest.raises(SettingsError):
        scenes.render_scene("fence", 8, 8, dof_rays=0)
    with pytest.raises(SettingsError):
        scenes.render_scene("no_such_scene", 8, 8)


def test_write_scene_matches_the_reference_layout(tmp_path):
    r = scenes.render_scene("sky_objects", 32, 18, ao_rays=16, dof_rays=4, aa_rays=4,
                            measure_noise=True)
    paths = scenes.write_scene(r, tmp_path)
    pin = exr.read_exr(paths["pinhole"]).parts[0]
    fmt = dict(zip(pin.channel_names, pin.channel_formats))
    assert set(fmt) >= {"R", "G", "B", "A", "Z", "N.X", "N.Y", "N.Z", "AO"}
    assert all(fmt[c] == "half" for c in "RGBA") and fmt["Z"] == fmt["AO"] == "float"
    z = pin.channel("Z")
    assert np.all(z[r.sky] == np.float32(1e10)) and np.allclose(z[~r.sky], r.depth_view[~r.sky])
    assert np.array_equal(pin.channel("AO"), r.ao)
    for name, value in (("camera:focal_length_mm", 50.0), ("camera:sensor_width_mm", 36.0),
                        ("camera:fstop", 1.4), ("ao:distance_m", 0.5),
                        ("camera:focus_distance", r.focus_distance)):
        assert abs(pin.attribute(name) - value) < 1e-5 * max(1.0, value), name
    m = np.array(pin.attribute("camera:to_world"), np.float64).reshape(4, 4)
    assert np.allclose(m, r.cam_to_world, atol=1e-6)
    dof = exr.read_exr(paths["dof"]).parts[0]
    assert set(dof.channel_names) == {"R", "G", "B", "A"}
    doc = json.loads(open(paths["json"]).read())
    assert doc["camera"]["resolution"] == [32, 18]
    assert doc["camera"]["focal_length_mm"] == 50.0 and doc["camera"]["sensor_width_mm"] == 36.0
    assert abs(doc["camera"]["focal_length_px"] - 50.0 / 36.0 * 32) < 1e-9
    assert doc["dof"]["focus_distance_m"] == r.focus_distance and doc["dof"]["fstop"] == 1.4
    assert doc["ao_distance_m"] == 0.5
    for key in ("ao_pass", "dof_beauty_rgb"):
        assert doc["noise_floor"][key]["per_render_sigma_estimate"] >= 0


def test_kernels_agree_without_jit(tmp_path):
    """The kernels run as plain Python (NUMBA_DISABLE_JIT=1) give the same tiny render."""
    code = ("import numpy as np, sys; from ssaopost.measure import scenes; "
            "r = scenes.render_scene('corner_contact', 8, 6, ao_rays=4, dof_rays=4, aa_rays=1, "
            "measure_noise=False); "
            "np.savez(sys.argv[1], ao=r.ao, dof=r.colour_dof, depth=r.depth_view)")
    env = dict(os.environ, NUMBA_DISABLE_JIT="1",
               PYTHONPATH=os.pathsep.join([os.path.dirname(os.path.dirname(__file__))]
                                          + sys.path))
    out = tmp_path / "nojit.npz"
    subprocess.run([sys.executable, "-c", code, str(out)], check=True, env=env, timeout=120)
    ref = np.load(out)
    r = scenes.render_scene("corner_contact", 8, 6, ao_rays=4, dof_rays=4, aa_rays=1,
                            measure_noise=False)
    assert np.allclose(r.depth_view, ref["depth"], rtol=1e-6)
    assert np.allclose(r.colour_dof, ref["dof"], atol=1e-4)
    assert np.mean(r.ao != ref["ao"]) < 0.05
