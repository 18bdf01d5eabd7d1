"""Issue 20: the ground in front of a wall occludes the wall's base (tangent-plane
continuation across depth jumps), and the AO confidence channel (range, sky, same AO, where it
is low, the debug outputs, the bench figures)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ssaopost._kernels._jit import threads
from ssaopost.ao import gtao as gtao_mod
from ssaopost.ao.gtao import compute_gtao
from ssaopost.geometry.camera import Camera
from ssaopost.measure.bench import confidence_stats, interior_mask
from ssaopost.settings import AOSettings


def _wall_on_ground(w=320, h=240, f=440.0, wall_z=25.0, eye=1.6):
    """A level camera ``eye`` above a ground plane, a wall facing it ``wall_z`` away. Returns
    depth, normals, each pixel's height above the ground and the wall mask."""
    i = (np.arange(w) + 0.5 - w / 2) / f
    j = -(np.arange(h) + 0.5 - h / 2) / f
    dx, dy = np.meshgrid(i, j)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = np.where(dy < 0, -eye / dy, np.inf)
    t = np.minimum(t_ground, wall_z)
    wall = t_ground > wall_z
    normals = np.where(wall[..., None], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]).astype(np.float32)
    height = eye + dy * t
    return t.astype(np.float32), normals, height, wall


def _analytic_wall_ao(height, radius):
    """Cosine-weighted visibility of a vertical wall point ``height`` above an infinite
    ground (hard cut-off R): the ground blocks the projected-disk segment below -h/R."""
    a = np.clip(height / radius, 0.0, 1.0)
    return 1.0 - (np.arccos(a) - a * np.sqrt(1.0 - a * a)) / math.pi


def test_ground_in_front_of_a_wall_darkens_its_base(monkeypatch):
    # at 25 m the metre of ground in front of the wall spans about one pixel: the samples step
    # over it, and only the ground's plane continued back to the wall's base occludes it
    depth, normals, height, wall = _wall_on_ground()
    cam = Camera(320, 240, 440.0, 160.0, 120.0, 50.0, 36.0)
    radius = 1.0
    truth = _analytic_wall_ao(height, radius)
    rows = np.zeros_like(wall)
    rows[:, 40:-40] = True
    sel = wall & rows & (height > 0.05) & (height < 0.7 * radius)
    errs = {}
    monkeypatch.setattr(gtao_mod, "BOUNDING_PLANES", 0)    # the continuation alone
    for on in (False, True):
        monkeypatch.setattr(gtao_mod, "PLANE_JOIN", on)
        ao = compute_gtao(depth, normals, cam, AOSettings(quality="high"), radius).ao
        errs[on] = float(np.mean(ao[sel] - truth[sel]))
    assert errs[False] > 0.08            # without it the base stays far too bright
    assert abs(errs[True]) < 0.5 * errs[False], errs


def test_confidence_leaves_the_ao_unchanged_and_is_deterministic():
    depth, normals, _h, _wall = _wall_on_ground(160, 120, 220.0)
    depth[:10, :] = np.inf                      # some sky
    cam = Camera(160, 120, 220.0, 80.0, 60.0, 50.0, 36.0)
    s = AOSettings(quality="medium")
    plain = compute_gtao(depth, normals, cam, s, 1.0)
    with_c = compute_gtao(depth, normals, cam, s, 1.0, confidence=True)
    assert plain.confidence is None
    np.testing.assert_array_equal(plain.ao, with_c.ao)
    c = with_c.confidence
    assert c.shape == depth.shape and c.dtype == np.float32
    assert np.all((c >= 0) & (c <= 1)) and np.all(c[~np.isfinite(depth)] == 1)
    with threads(1):
        c1 = compute_gtao(depth, normals, cam, s, 1.0, confidence=True).confidence
    np.testing.assert_array_equal(c, c1)


def test_confidence_low_beside_a_thin_floating_occluder():
    # a box face 0.3 m in front of a wall, taken as 0.1 m thick: the space between its back
    # and the wall is unseen (free in the estimate, a guess); open wall far from it rests on
    # seen geometry only
    w = h = 96
    f = 120.0
    cam = Camera(w, h, f, w / 2, h / 2, 50.0, 36.0)
    depth = np.full((h, w), 3.0, np.float32)
    depth[40:56, 40:56] = 2.7
    normals = np.zeros((h, w, 3), np.float32)
    normals[..., 2] = 1.0
    c = compute_gtao(depth, normals, cam, AOSettings(quality="high", thickness=0.2), 0.5,
                     confidence=True).confidence
    near = c[42:54, 36:40].mean()       # wall just beside the box
    far = c[8:20, 8:20].mean()          # open wall
    assert far > 0.99 and near < 0.93, (near, far)


def test_bench_confidence_figures_and_interior():
    est = np.array([[0.5, 0.9], [1.0, 0.2]])
    truth = np.array([[0.4, 0.9], [0.8, 0.2]])
    conf = np.array([[0.2, 0.95], [0.3, 0.99]])
    mask = np.ones((2, 2), bool)
    st = confidence_stats(est, truth, conf, mask)
    assert st["conf_err_low"] == pytest.approx((0.1 + 0.2) / 2)
    assert st["conf_err_high"] == pytest.approx(0.0)
    assert st["conf_high_fraction"] == pytest.approx(0.5)
    assert confidence_stats(est, truth, None, mask) == {}
    m = interior_mask(np.ones((100, 200), bool))
    assert m.sum() == 90 * 180 and not m[4].any() and m[5, 10]


def test_cli_debug_writes_the_confidence(tmp_path, frame_file):
    from click.testing import CliRunner

    from cli.main import cli
    from ssaopost.io.exr import read_exr

    out = tmp_path / "o.exr"
    r = CliRunner().invoke(cli, ["apply", str(frame_file), "-o", str(out), "--no-dof",
                                 "--ao-radius", "0.5", "--debug-dir", str(tmp_path / "d"),
                                 "--debug-channels"])
    assert r.exit_code == 0, r.output
    conf = read_exr(tmp_path / "d" / "o.aoconf.exr").parts[0]
    assert conf.channel_names == ("Y",)
    c = conf.channel("Y")
    assert 0 <= c.min() and c.max() <= 1
    np.testing.assert_array_equal(read_exr(out).parts[0].channel("AO.conf"), c)
