"""``ssaopost info``: the library dict and the CLI, on tiny synthetic renderer files."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from ssaopost_cli.main import cli
from test_renderers import (
    C2W,
    H,
    W,
    _exr_matrices,
    blender_file,
    box_scene,
    part,
    rot,
    sky_to_1e10,
    stereo_multipart,
)

from ssaopost.frames.info import describe_file, format_text
from ssaopost.io.exr import write_exr
from ssaopost.settings import CameraSettings, ChannelMap, Settings


def _flat_with(path, attrs):
    cam, depth, normals = box_scene(fov=60.0)
    ch = {"R": np.full((H, W), 0.5), "G": np.full((H, W), 0.5), "B": np.full((H, W), 0.5),
          "Z": sky_to_1e10(depth)}
    write_exr(path, [part(None, ch, attrs=attrs)], overwrite=True)
    return path


CONVENTIONS = {
    "openexr": ([("pinholeFocalLength", "float", 42.0), ("sensorOverallDimensions", "float2", (24.0, 16.0)),
                 ("aperture", "float", 4.0), ("focus", "float", 3.5)],
                {"focal_length_mm": 42.0, "sensor_width_mm": 24.0, "fstop": 4.0, "focus_distance": 3.5},
                "EXR pinholeFocalLength"),
    "arnold": ([("CameraFocalLength", "float", 55.0), ("CameraFilmApertureHorizontal", "float", 36.0)],
               {"focal_length_mm": 55.0, "sensor_width_mm": 36.0}, "Arnold CameraFocalLength"),
    "vray": ([("cameraFov", "float", 54.4322), ("cameraAperture", "float", 36.0),
              ("cameraFocalLength", "float", 35.0), ("cameraFNumber", "float", 8.0),
              ("cameraTargetDistance", "float", 4.0)],
             {"fov_deg": 54.4322, "sensor_width_mm": 36.0, "fstop": 8.0, "focus_distance": 4.0},
             "V-Ray cameraFov"),
    "redshift": ([("rs/camera/fov", "float", math.radians(40.0)), ("rs/camera/aperture", "float2", (36.0, 24.0)),
                  ("rs/camera/FStop", "float", 2.8), ("rs/camera/DOFFocusDistance", "float", 7.5)],
                 {"fov_deg": 40.0, "sensor_width_mm": 36.0, "fstop": 2.8, "focus_distance": 7.5},
                 "Redshift rs/camera/fov (radians)"),
    "unreal": ([("unreal/camera/FinalImage/fov", "string", "50.0"),
                ("unreal/camera/FinalImage/sensorWidth", "string", "23.76"),
                ("unreal/camera/FinalImage/fstop", "string", "2.0"),
                ("unreal/camera/FinalImage/focalDistance", "string", "300.0")],
               {"fov_deg": 50.0, "sensor_width_mm": 23.76, "fstop": 2.0, "focus_distance": 300.0},
               "Unreal unreal/camera/FinalImage/fov"),
    "blender": ([("Lens", "string", "85.00 mm")], {"focal_length_mm": 85.0}, "Blender stamp Lens"),
}


@pytest.mark.parametrize("name", sorted(CONVENTIONS))
def test_info_reports_each_convention(tmp_path, name):
    attrs, expect, source = CONVENTIONS[name]
    d = describe_file(_flat_with(tmp_path / f"{name}.exr", attrs))
    cam = d["camera"]
    for key, value in expect.items():
        assert cam[key] == pytest.approx(value, rel=1e-5), key
    key = "fov_deg" if "fov_deg" in expect else "focal_length_mm"
    assert cam["sources"][key] == source
    assert json.dumps(d, default=str)   # JSON-ready


def test_info_matrix_convention(tmp_path):
    w2c, w2n = _exr_matrices(C2W, 47.0, W / H)
    d = describe_file(_flat_with(tmp_path / "m.exr", [("worldToCamera", "matrix", tuple(w2c.ravel())),
                                                      ("worldToNDC", "matrix", tuple(w2n.ravel()))]))
    assert d["camera"]["fov_deg"] == pytest.approx(47.0, abs=1e-4)
    assert d["camera"]["sources"]["world_to_camera"] == "EXR worldToCamera"
    np.testing.assert_allclose(d["camera"]["world_to_camera"], np.linalg.inv(C2W), atol=1e-5)


def test_info_multipart_multiview_without_normals(tmp_path):
    stereo_multipart(tmp_path / "s.exr")
    d = describe_file(tmp_path / "s.exr")
    assert [p["name"] for p in d["parts"]] == ["left.rgba", "left.depth", "right.rgba",
                                               "right.depth", "notes"]
    assert d["views"]["names"] == ["left", "right"] and d["views"]["selected"] == "left"
    assert d["parts"][1]["windows"].startswith("cropped")
    assert d["parts"][0]["channels"][0] == {"name": "R", "type": "half"}
    assert d["roles"]["depth"] == {"part": 1, "channel": "Z"} and d["roles"]["normals"] is None
    assert any(n.startswith("normals: none") for n in d["apply_needs"])
    assert d["camera"]["sources"]["focal_length_mm"] == "EXR pinholeFocalLength (part 0)"
    d = describe_file(tmp_path / "s.exr", Settings(channels=ChannelMap(view="right")))
    assert d["roles"]["color_part"] == 2 and d["roles"]["depth"]["part"] == 3
    text = format_text(d)
    assert "views: left, right" in text and "apply would still need" in text


def test_info_blender_like_file(tmp_path):
    cam, depth, normals = box_scene(fov=60.0)
    blender_file(tmp_path / "b.exr", cam, depth, normals, world_rot=rot((1, 0.2, 0.1), 75))
    d = describe_file(tmp_path / "b.exr")
    assert d["normals"]["space"].startswith("world space: fitted a rotation")
    assert d["depth_kind"].startswith("planar (detected")
    assert "position pass" in d["camera"]["sources"]["focal_length_mm"]
    assert d["camera"]["fov_deg"] == pytest.approx(60.0, abs=1e-3)
    d = describe_file(tmp_path / "b.exr", Settings(camera=CameraSettings(fov_deg=60.0)))
    assert d["camera"]["sources"]["fov_deg"] == "flag"


def test_info_cli_text_and_json(tmp_path):
    stereo_multipart(tmp_path / "s.exr")
    runner = CliRunner()
    r = runner.invoke(cli, ["info", str(tmp_path / "s.exr")])
    assert r.exit_code == 0, r.output
    assert "part 0 'left.rgba' view left" in r.output and "depth kind:" in r.output
    r = runner.invoke(cli, ["info", str(tmp_path / "s.exr"), "--json", "--view", "right"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["views"]["selected"] == "right" and d["roles"]["color_part"] == 2
    r = runner.invoke(cli, ["info", str(tmp_path / "s.exr"), "--view", "centre"])
    assert r.exit_code == 1 and "no view 'centre'" in r.output
    r = runner.invoke(cli, ["apply", str(tmp_path / "s.exr"), "-o", str(tmp_path / "o.exr"),
                            "--ao-radius", "0.5", "--view", "right", "--flatten"])
    assert r.exit_code == 0, r.output
