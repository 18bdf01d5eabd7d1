"""A USD camera as a camera source (--camera shot.usd:/World/cam), on stages written here."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import make_camera, textured, trace_planes, write_frame
from ssaopost_cli.main import cli

from ssaopost.io.exr import read_exr
from ssaopost.io.usd_camera import UsdCameraSpec, parse_usd_camera

W, H = 64, 40
FOCAL_MM, APERTURE_MM, FSTOP = 50.0, 36.0, 1.4


def _stage(path: Path, meters_per_unit: float, focus_keys: dict, *, kind="Camera"):
    """A stage holding /World/cam: a 50 mm lens on a 36 mm filmback at f/1.4, its focus
    distance keyed at the given time codes (scene units)."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    UsdGeom.Xform.Define(stage, "/World")
    if kind != "Camera":
        UsdGeom.Xform.Define(stage, "/World/cam")
    else:
        cam = UsdGeom.Camera.Define(stage, "/World/cam")
        tenth = 1.0 / (100.0 * meters_per_unit)   # tenths of a scene unit per mm
        cam.GetFocalLengthAttr().Set(FOCAL_MM * tenth)
        cam.GetHorizontalApertureAttr().Set(APERTURE_MM * tenth)
        cam.GetFStopAttr().Set(FSTOP)
        for t, d in focus_keys.items():
            cam.GetFocusDistanceAttr().Set(float(d), float(t))
        cam.GetClippingRangeAttr().Set((0.1 / meters_per_unit * 0.01, 1e4))
    stage.GetRootLayer().Save()
    return path


def _wall_frames(folder: Path, depth_units: float, frames):
    """A wall facing the camera at planar depth ``depth_units`` (scene units), WxH pixels."""
    folder.mkdir(parents=True, exist_ok=True)
    cam = make_camera(W, H, 60.0)
    depth, normals = trace_planes(cam, [((0, 0, -depth_units), (0, 0, 1))])
    for f in frames:
        write_frame(folder / f"shot.{f}.exr", textured(H, W, seed=f), depth, normals)


def _expected_coc_px(focus, depth, units_per_metre):
    # the thin lens in the pinhole image (ssaopost's model): A * f_px * (1/S - 1/Z), A = f / N
    f_px = W * FOCAL_MM / APERTURE_MM
    aperture = FOCAL_MM * 1e-3 * units_per_metre / FSTOP
    return aperture * f_px * (1.0 / focus - 1.0 / depth)


def _centre_coc(path):
    part = read_exr(path).parts[0]
    return float(part.channel("CoC.Y")[H // 2, W // 2])


def test_parse_usd_camera():
    assert parse_usd_camera("shot.usd:/World/cam") == UsdCameraSpec("shot.usd", "/World/cam")
    assert parse_usd_camera("/a/b.USDA") == UsdCameraSpec("/a/b.USDA", None)
    assert parse_usd_camera("c:/x/shot.usdz:/cam") == UsdCameraSpec("c:/x/shot.usdz", "/cam")
    assert parse_usd_camera("cam.json") is None and parse_usd_camera(None) is None


@pytest.mark.parametrize("meters_per_unit", [0.01, 1.0])
def test_animated_focus_distance_drives_the_dof_frame_by_frame(tmp_path, meters_per_unit):
    pytest.importorskip("pxr", reason="usd-core is not installed (pip install 'ssaopost[usd]')")
    upm = 1.0 / meters_per_unit
    depth = 3.0 * upm                               # the wall: 3 m away, in scene units
    keys = {1001: 3.0 * upm, 1003: 1.0 * upm}       # a focus pull from the wall to 1 m
    stage = _stage(tmp_path / "shot.usda", meters_per_unit, keys)
    _wall_frames(tmp_path / "in", depth, (1001, 1002, 1003))
    r = CliRunner().invoke(cli, [
        "-v", "batch", str(tmp_path / "in" / "shot.####.exr"), "--frames", "1001-1003",
        "-o", str(tmp_path / "out"), "--camera", f"{stage}:/World/cam", "--no-ao",
        "--dof-method", "gather", "--debug-channels", "-j", "1"])
    assert r.exit_code == 0, r.output
    focus = {1001: keys[1001], 1002: 0.5 * (keys[1001] + keys[1003]), 1003: keys[1003]}
    for f, s in focus.items():
        want = _expected_coc_px(s, depth, upm)      # metres stage: the same pixels
        assert _centre_coc(tmp_path / "out" / f"shot.{f}.exr") == pytest.approx(want, rel=2e-3, abs=2e-3)
    assert _expected_coc_px(focus[1003], depth, upm) == pytest.approx(2.116, abs=1e-3)
    assert f"f/{FSTOP:g} focus {focus[1002]:.4g}" in r.output
    rec = read_exr(tmp_path / "out" / "shot.1002.exr").parts[0].attribute("ssaopost:settings")
    assert f'"units_per_metre": {upm}' in rec


def test_usd_camera_values_and_sources(tmp_path):
    pytest.importorskip("pxr", reason="usd-core is not installed")
    from ssaopost.io.usd_camera import camera_from_usd

    stage = _stage(tmp_path / "s.usda", 0.01, {1001: 250.0})
    v = camera_from_usd(UsdCameraSpec(str(stage), "/World/cam"), 1001)
    assert v["focal_length_mm"] == pytest.approx(FOCAL_MM, rel=1e-6)
    assert v["sensor_width_mm"] == pytest.approx(APERTURE_MM, rel=1e-6)
    assert v["fstop"] == pytest.approx(FSTOP) and v["focus_distance"] == pytest.approx(250.0)
    assert v["near"] == pytest.approx(0.1) and v["far"] == pytest.approx(1e4)
    assert np.allclose(v["world_to_camera"], np.eye(4))
    assert "USD focusDistance" in v["_source"]["focus_distance"] and "1001" in v["_source"]["focus_distance"]
    # the only camera is found without a prim path; no frame number: the earliest sample
    assert camera_from_usd(UsdCameraSpec(str(stage), None), None)["focus_distance"] == pytest.approx(250.0)


def test_usd_camera_errors_are_one_line(tmp_path):
    pytest.importorskip("pxr", reason="usd-core is not installed")
    _wall_frames(tmp_path / "in", 3.0, (1,))
    stage = _stage(tmp_path / "s.usda", 1.0, {1: 2.0})
    other = _stage(tmp_path / "x.usda", 1.0, {}, kind="Xform")
    for spec, msg in ((f"{stage}:/World/nope", "no prim /World/nope"),
                      (f"{other}:/World/cam", "not a UsdGeom.Camera"),
                      (f"{tmp_path}/missing.usd:/cam", "no such USD file")):
        r = CliRunner().invoke(cli, ["apply", str(tmp_path / "in" / "shot.1.exr"), "-o",
                                     str(tmp_path / "o.exr"), "--camera", spec, "--no-ao"])
        assert r.exit_code == 2 and msg in r.output and "Traceback" not in r.output, r.output
        assert not (tmp_path / "o.exr").exists()


def test_without_usd_core_a_one_line_install_hint(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pxr", None)     # as if usd-core were not installed
    _wall_frames(tmp_path / "in", 3.0, (1,))
    r = CliRunner().invoke(cli, ["batch", str(tmp_path / "in"), "-o", str(tmp_path / "out"),
                                 "--camera", "shot.usd:/World/cam", "--no-ao"])
    assert r.exit_code == 2 and "Traceback" not in r.output
    (line,) = [ln for ln in r.output.splitlines() if "usd" in ln.lower()]
    assert "pip install 'ssaopost[usd]'" in line
    assert not (tmp_path / "out").exists()
