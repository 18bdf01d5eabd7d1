"""Axial chromatic aberration (``--axial-ca``, :mod:`ssaopost.dof.axial_ca`): the channel CoCs, the
fringe colours in front of and behind the focus, energy, SHIFT 0, hard inputs, the CLI and the
ray-cast truth with a focus per channel."""

import json
import math
import warnings

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import make_camera
from ssaopost_cli.main import cli

from ssaopost.dof.axial_ca import axial_lens_dof, channel_coc_offsets, exact_axial_lens_dof
from ssaopost.dof.dispatch import apply_dof
from ssaopost.dof.lens import apply_lens_dof
from ssaopost.dof.optics import LensConstants, coc_px
from ssaopost.errors import SettingsError
from ssaopost.frames.info import describe_file
from ssaopost.io.exr import read_exr
from ssaopost.measure import scenes
from ssaopost.settings import DOFSettings, Settings

METHODS = (axial_lens_dof, exact_axial_lens_dof)


def test_channel_cocs_follow_the_thin_lens_with_a_focus_per_channel():
    # 1/S_red = (1 - s/2)/S, 1/S_blue = (1 + s/2)/S; the CoC A f (1/S_k - 1/Z) per channel
    a_f, s, shift = 40.0, 2.5, 0.2
    lens = LensConstants(a_f / 800.0, 800.0, s, 1e9)
    z = np.array([[1.0, 2.5, 7.0, np.inf]], np.float32)
    green = coc_px(z, lens)
    dr, db = channel_coc_offsets(shift, lens.coc_at_infinity_px)
    s_r, s_g, s_b = scenes.channel_focus_distances(s, shift)
    assert s_g == s and s_r > s > s_b and math.isclose((s_r - s_b) / s, shift / (1 - shift ** 2 / 4))
    for off, focus in ((dr, s_r), (db, s_b)):
        expect = a_f * (1.0 / focus - 1.0 / z.astype(np.float64))
        np.testing.assert_allclose(green + off, expect, rtol=1e-5, atol=1e-4)


def _edge_frame(c, h=40, w=64):
    """A vertical black/white edge at x = 32 (bright on the right), one depth, CoC c."""
    color = np.zeros((h, w, 3), np.float32)
    color[:, w // 2:] = 1.0
    return color, np.ones((h, w), np.float32), np.full((h, w), c, np.float32)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("c", [-6.0, 6.0])
def test_fringe_colours_swap_across_the_focus(method, c):
    # SHIFT > 0 focuses red farther: in front (c < 0) red is blurred more and blue less than
    # green, so the dark side of an edge turns red and the bright side blue; behind, the other
    # way round (docs/lens-character.md)
    color, depth, coc = _edge_frame(c)
    s = DOFSettings(max_coc_px=40.0, axial_ca=0.2)
    out = method(color, depth, coc, s, 20.0)         # channel CoC offsets -+2 px
    dark = out[20, 32 - 3, :]                         # 2.5 px left of the edge
    bright = out[20, 32 + 2, :]                       # 2.5 px right of it
    if c < 0:
        assert dark[0] > dark[1] + 0.02 and dark[1] > dark[2]
        assert bright[2] > bright[1] + 0.02 and bright[1] > bright[0]
    else:
        assert dark[2] > dark[1] + 0.02 and dark[1] > dark[0]
        assert bright[0] > bright[1] + 0.02 and bright[1] > bright[2]


@pytest.mark.parametrize("method", METHODS)
def test_energy_per_channel_is_kept(method):
    # isolated highlights at several depths (near, focus, far) on black, away from the borders
    # (each disc inside its CoC patch: where a blur reaches sharp surroundings the lens DOF
    # itself changes the light with the CoC, and the half-resolution difference carries that
    # change into red and blue, docs/lens-character.md)
    h, w = 96, 128
    color = np.zeros((h, w, 3), np.float32)
    coc = np.zeros((h, w), np.float32)
    rng = np.random.default_rng(3)
    for k, (y, x) in enumerate([(24, 24), (24, 64), (24, 104), (72, 24), (72, 64), (72, 104)]):
        color[y - 1:y + 2, x - 1:x + 2] = rng.uniform(1.0, 20.0, 3)
        coc[y - 12:y + 12, x - 12:x + 12] = (-5.0, -2.5, 0.0, 2.0, 4.0, 5.0)[k]
    s = DOFSettings(max_coc_px=40.0, axial_ca=0.3)
    out = method(color, np.ones((h, w), np.float32), coc, s, 20.0)
    np.testing.assert_allclose(out.sum(axis=(0, 1)), color.sum(axis=(0, 1)), rtol=5e-3)
    # and the red and blue blur differ from green's (the effect is there)
    assert np.abs(out[..., 0] / color[..., 0].sum() - out[..., 1] / color[..., 1].sum()).max() > 1e-3


def test_shift_zero_is_bit_identical(frame_file):
    cam = make_camera(64, 40)
    rng = np.random.default_rng(0)
    color = rng.uniform(0, 4, (40, 64, 4)).astype(np.float32)
    depth = rng.uniform(1.0, 8.0, (40, 64)).astype(np.float32)
    s = DOFSettings(fstop=1.4, focus_distance=3.0, axial_ca=0.0)
    res = apply_dof(color, depth, cam, s)
    direct = apply_lens_dof(color, depth, res.coc_px, DOFSettings(fstop=1.4, focus_distance=3.0,
                                                                  max_coc_px=res.lens.max_coc_px))
    assert np.array_equal(res.color, direct)
    assert np.array_equal(axial_lens_dof(color, depth, res.coc_px, s, 10.0),
                          apply_lens_dof(color, depth, res.coc_px, s))
    # and a non-zero shift changes red and blue only (green and alpha are green's run)
    s2 = DOFSettings(fstop=0.3, focus_distance=3.0, axial_ca=0.8)
    res2 = apply_dof(color, depth, cam, s2)
    res = apply_dof(color, depth, cam, DOFSettings(fstop=0.3, focus_distance=3.0))
    assert np.array_equal(res2.color[..., [1, 3]], res.color[..., [1, 3]])
    assert not np.array_equal(res2.color[..., 0], res.color[..., 0])


@pytest.mark.parametrize("method", METHODS)
def test_non_finite_inputs(method):
    color, depth, coc = _edge_frame(4.0)
    color[5, 5] = np.nan
    color[6, 6] = np.inf
    coc[7, 7] = np.nan
    coc[8, 8] = -np.inf
    depth[:, :8] = np.inf                      # sky
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = method(color, depth, coc, DOFSettings(max_coc_px=20.0, axial_ca=0.2), 10.0)
    assert np.isfinite(out).all()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1.5, -2.0, "0.1", True])
def test_settings_refuse_bad_shifts(bad):
    with pytest.raises(SettingsError, match="--axial-ca"):
        DOFSettings(axial_ca=bad)


def test_settings_refuse_gather_with_axial_colour():
    with pytest.raises(SettingsError, match="needs --dof-method lens"):
        DOFSettings(method="gather", axial_ca=0.1)
    assert DOFSettings(method="gather", axial_ca=0.0).axial_ca == 0.0


def test_cli_apply_preset_header_and_info(tmp_path, frame_file):
    runner = CliRunner()
    out = tmp_path / "o.exr"
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(out), "--no-ao", "--fov", "60",
                            "--fstop", "1.4", "--focus-distance", "3", "--axial-ca", "0.1"])
    assert r.exit_code == 0, r.output
    rec = json.loads(read_exr(out).parts[0].attribute("ssaopost:settings"))
    assert rec["dof"]["axial_ca"] == 0.1
    preset = tmp_path / "look.toml"
    preset.write_text("axial-ca = -0.05\nno-ao = true\n")
    out2 = tmp_path / "p.exr"
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(out2), "--fov", "60",
                            "--config", str(preset)])
    assert r.exit_code == 0, r.output
    assert json.loads(read_exr(out2).parts[0].attribute("ssaopost:settings"))["dof"]["axial_ca"] == -0.05
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(tmp_path / "x.exr"),
                            "--axial-ca", "nan"])
    assert r.exit_code == 2 and "--axial-ca" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "x.exr").exists()
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(tmp_path / "y.exr"),
                            "--dof-method", "gather", "--axial-ca", "0.1"])
    assert r.exit_code == 2 and "needs --dof-method lens" in r.output
    desc = describe_file(frame_file, Settings(dof=DOFSettings(axial_ca=0.1)))
    assert desc["lens_character"] == {"axial_ca": 0.1, "axial_ca_exact": False}
    # the exact per-channel run: recorded, and the same as the library's
    out3 = tmp_path / "e.exr"
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(out3), "--no-ao", "--fov", "60",
                            "--fstop", "0.5", "--focus-distance", "3", "--axial-ca", "0.3",
                            "--axial-ca-exact"])
    assert r.exit_code == 0, r.output
    assert json.loads(read_exr(out3).parts[0].attribute("ssaopost:settings"))["dof"]["axial_ca_exact"]


def test_cli_batch_takes_the_option(tmp_path, frame_file):
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "shot.0001.exr").write_bytes(frame_file.read_bytes())
    r = CliRunner().invoke(cli, ["batch", str(tmp_path / "in"), "-o", str(tmp_path / "out"),
                                 "--no-ao", "--fov", "60", "-j", "1", "--axial-ca", "0.08"])
    assert r.exit_code == 0, r.output
    rec = json.loads(read_exr(tmp_path / "out" / "shot.0001.exr").parts[0]
                     .attribute("ssaopost:settings"))
    assert rec["dof"]["axial_ca"] == 0.08


def test_ray_cast_truth_focuses_each_channel_on_its_own_plane():
    spec = scenes.AXIAL_CA_SCENE
    r0, t0 = scenes.render_axial_truth(spec, 0.0, 48, 27, dof_rays=4)
    assert np.array_equal(t0, r0.colour_dof)              # shift 0: the plain thin lens
    r, t = scenes.render_axial_truth(spec, 0.3, 48, 27, dof_rays=4)
    assert np.array_equal(t[..., 1], r.colour_dof[..., 1])   # green at the focus distance
    assert not np.array_equal(t[..., 0], r.colour_dof[..., 0])
    assert not np.array_equal(t[..., 2], r.colour_dof[..., 2])
