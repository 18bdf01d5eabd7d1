"""The normal-space decision (``--normal-space``, :func:`ssaopost.geometry.spaces.detect_normal_space`):
camera-space normals are kept where depth is a poor judge (grazing and far surfaces, bump-mapped
shading normals), world-space normals are still found and rotated, and the override is obeyed.
Issue 20: a camera-space Cycles render with a grazing ground was rebuilt from depth."""

import math

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import make_camera, trace_planes

from ssaopost.errors import SettingsError
from ssaopost.geometry.spaces import apply_normal_space, detect_normal_space
from ssaopost.settings import CameraSettings


def rot(axis, deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    a = math.radians(deg)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k


def street(w=96, h=64, fov=70.0):
    """Eye height 1.6 m over a ground plane that runs to the horizon (grazing, far), a facing
    wall 30 m away and a side wall: most geometry pixels are grazing ground."""
    cam = make_camera(w, h, fov)
    depth, normals = trace_planes(cam, [((0, -1.6, 0), (0, 1, 0)), ((0, 0, -30.0), (0, 0, 1)),
                                        ((-4.0, 0, 0), (1, 0, 0.05))])
    return cam, depth, normals


def half_depth(depth):
    """The depth as a half-float channel holds it (read back as float32)."""
    return np.where(np.isfinite(depth), depth.astype(np.float16).astype(np.float32), np.inf)


def bumped(normals, depth, deg=14.0, seed=3):
    """Shading normals of a bump map: every geometry normal tilted by ``deg`` degrees about a
    slowly turning in-plane axis (smooth from pixel to pixel, like a bump texture)."""
    h, w = depth.shape
    yy, xx = np.mgrid[0:h, 0:w]
    phase = 0.07 * xx + 0.05 * yy + seed
    out = normals.astype(np.float64).copy()
    for y in range(h):
        for x in range(w):
            n = out[y, x]
            if not np.isfinite(depth[y, x]):
                continue
            t = np.cross(n, [0.3, 0.9, 0.2] if abs(n[1]) < 0.9 else [1.0, 0, 0])
            t /= np.linalg.norm(t)
            b = np.cross(n, t)
            axis = math.cos(phase[y, x]) * t + math.sin(phase[y, x]) * b
            out[y, x] = rot(axis, deg) @ n
    return out.astype(np.float32)


def test_grazing_and_far_ground_under_half_depth_keeps_camera_space():
    # half-float depth: on the grazing, far ground one pixel's depth step is a few quanta and
    # the depth normal is wrong by tens of degrees (yet smooth); the exact camera-space normals
    # must not be thrown away because of it
    cam, depth, normals = street()
    ns = detect_normal_space(normals, half_depth(depth), cam)
    assert ns.usable and ns.space in ("camera", "unknown") and ns.rotation is None, ns
    assert ns.evidence["grazing"] + ns.evidence["unresolved"] > 0


def test_grazing_ground_left_out_of_the_comparison():
    cam, depth, normals = street()
    ns = detect_normal_space(normals, depth, cam)
    assert ns.space == "camera" and ns.usable
    assert ns.evidence["grazing"] > 0.15 * ns.evidence["geometry"]
    assert ns.evidence["trusted"] < ns.evidence["geometry"] - ns.evidence["grazing"]


def test_bump_mapped_shading_normals_kept_as_camera_space():
    cam, depth, normals = street()
    shading = bumped(normals, depth)
    ns = detect_normal_space(shading, depth, cam)
    assert ns.space == "camera" and ns.usable and ns.rotation is None, ns
    assert ns.camera_median_deg > 8.0          # the old test alone would have rejected them


@pytest.mark.parametrize("deg", [25.0, 90.0])
def test_world_space_still_found_with_bump_and_grazing(deg):
    cam, depth, normals = street()
    r = rot((0.4, 1.0, 0.2), deg)
    for given in (normals, bumped(normals, depth, 6.0)):
        world = (given.astype(np.float64) @ r.T).astype(np.float32)
        ns = detect_normal_space(world, depth, cam)
        assert ns.space == "world" and ns.usable, ns
        back = apply_normal_space(world, ns)
        geo = np.isfinite(depth)
        err = np.degrees(np.arccos(np.clip(np.sum(back[geo] * given[geo], -1), -1, 1)))
        assert np.median(err) < (1.0 if given is normals else 4.0)   # bump: 6 deg


def test_camera_looking_along_a_world_axis():
    # walls face the same way in both frames, only the ground differs: still world space
    cam, depth, normals = street()
    r = rot((1.0, 0, 0), -90.0)                 # camera Y up -> world Z up
    world = (normals.astype(np.float64) @ r.T).astype(np.float32)
    ns = detect_normal_space(world, depth, cam)
    assert ns.space == "world", ns


def test_override_camera_and_world():
    cam, depth, normals = street()
    rng = np.random.default_rng(0)
    garbage = rng.normal(size=normals.shape).astype(np.float32)
    forced = detect_normal_space(garbage, depth, cam, space="camera")
    assert forced.space == "camera" and forced.usable and forced.rotation is None
    assert "--normal-space camera" in forced.method
    # forced world: the header matrix is used as it is, even where camera space would fit
    r = rot((0, 1, 0), 30.0)
    w2c = np.eye(4)
    w2c[:3, :3] = r
    ns = detect_normal_space(normals, depth, cam, space="world", world_to_camera=w2c,
                             matrix_source="hdr")
    assert ns.space == "world" and np.allclose(ns.rotation, r, atol=1e-9)
    with pytest.raises(ValueError):
        detect_normal_space(normals, depth, cam, space="screen")


def test_normal_space_setting_validated():
    assert CameraSettings(normal_space="world").normal_space == "world"
    with pytest.raises(SettingsError, match="--normal-space"):
        CameraSettings(normal_space="object")


def test_cli_normal_space_option(tmp_path):
    from cli.main import cli
    from ssaopost.io.exr import ExrImage, ExrPart, write_exr

    cam, depth, normals = street(64, 48)
    rng = np.random.default_rng(1)
    noisy = rng.normal(size=normals.shape).astype(np.float32)   # fits no frame
    chans = {"R": np.full(depth.shape, 0.5), "G": np.full(depth.shape, 0.5),
             "B": np.full(depth.shape, 0.5), "Z": np.where(np.isfinite(depth), depth, 1e10),
             "N.X": noisy[..., 0], "N.Y": noisy[..., 1], "N.Z": noisy[..., 2]}
    names = tuple(chans)
    px = np.stack([np.asarray(chans[n], np.float32) for n in names], -1)
    src = tmp_path / "f.exr"
    write_exr(src, [ExrPart(None, px, names, ("float",) * len(names))])
    r = CliRunner().invoke(cli, ["info", str(src), "--normal-space", "camera"])
    assert r.exit_code == 0, r.output
    assert "--normal-space camera" in r.output
    r = CliRunner().invoke(cli, ["info", str(src), "--normal-space", "sideways"])
    assert r.exit_code == 2 and "Traceback" not in r.output
