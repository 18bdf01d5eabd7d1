"""End to end through process_file: composite, pass-through, debug outputs."""

import json

import numpy as np
import pytest
from conftest import write_frame

from ssaopost.errors import OutputError, OutputExistsError
from ssaopost.frames.pipeline import process_file
from ssaopost.io.exr import read_exr
from ssaopost.settings import AOSettings, DOFSettings, OutputSettings, Settings


def _settings(**out):
    return Settings(ao=AOSettings(method="hemisphere", radius=0.5),
                    dof=DOFSettings(method="gather", fstop=2.0, focus_distance=2.5),
                    output=OutputSettings(**out))


def test_composite_passthrough_and_record(tmp_path, frame_file):
    before = frame_file.read_bytes()
    r = process_file(frame_file, tmp_path / "out.exr", _settings())
    assert frame_file.read_bytes() == before  # input never modified
    src = read_exr(frame_file).parts[0]
    out = read_exr(tmp_path / "out.exr").parts[0]
    assert out.channel_names == src.channel_names
    assert out.channel_formats == src.channel_formats
    for name in ("Z", "N.X", "N.Y", "N.Z", "A"):
        np.testing.assert_array_equal(out.channel(name), src.channel(name))
    assert not np.array_equal(out.channel("R"), src.channel("R"))
    rec = json.loads(out.attribute("ssaopost:settings"))
    assert rec["ao"]["radius"] == 0.5 and out.attribute("ssaopost:version")
    assert set(r.timings) >= {"read", "ao", "dof", "write", "total"}


def test_debug_dir_and_channels(tmp_path, frame_file):
    r = process_file(frame_file, tmp_path / "out.exr",
                     _settings(debug_dir=str(tmp_path / "dbg"), debug_channels=True))
    ao = read_exr(tmp_path / "dbg" / "out.ao.exr").parts[0]
    coc = read_exr(tmp_path / "dbg" / "out.coc.exr").parts[0]
    assert ao.channel_names == ("Y",) and coc.channel_names == ("Y",)
    a = ao.channel("Y")
    assert 0 <= a.min() and a.max() <= 1 and a.min() < 0.99
    c = coc.channel("Y")
    assert c.min() < 0 < c.max()  # signed: both sides of the focal plane are in the frame
    assert (tmp_path / "dbg" / "out.ao.png").exists() and (tmp_path / "dbg" / "out.coc.png").exists()
    out = read_exr(tmp_path / "out.exr").parts[0]
    np.testing.assert_array_equal(out.channel("AO.Y"), a)
    np.testing.assert_array_equal(out.channel("CoC.Y"), c)
    assert len(r.outputs) == 5


def test_effects_off_is_identity_on_colour(tmp_path, frame_file):
    s = Settings(ao=None, dof=None)
    process_file(frame_file, tmp_path / "o.exr", s)
    np.testing.assert_array_equal(read_exr(tmp_path / "o.exr").parts[0].pixels,
                                  read_exr(frame_file).parts[0].pixels)


def test_ao_layer_rebuilds_colour(tmp_path, corner_scene):
    cam, depth, normals = corner_scene
    h, w = depth.shape
    color = np.full((h, w, 4), 0.8, np.float32)
    diffuse = np.full((h, w), 0.5, np.float32)
    path = write_frame(tmp_path / "f.exr", color, depth, normals,
                       extra={"diffuse.R": diffuse, "diffuse.G": diffuse, "diffuse.B": diffuse})
    from ssaopost.settings import ChannelMap

    s = Settings(ao=AOSettings(method="hemisphere", radius=1.0), dof=None,
                 channels=ChannelMap(ao_layer="diffuse"), output=OutputSettings(debug_channels=True))
    process_file(path, tmp_path / "o.exr", s)
    out = read_exr(tmp_path / "o.exr").parts[0]
    ao = out.channel("AO.Y")
    expected = 0.8 - 0.5 * (1 - ao)
    np.testing.assert_allclose(out.channel("R"), expected, atol=2e-3)  # half-float colour


def test_refusals(tmp_path, frame_file):
    with pytest.raises(OutputError, match="is the input"):
        process_file(frame_file, frame_file, _settings(overwrite=True))
    (tmp_path / "exists.exr").write_bytes(b"x")
    with pytest.raises(OutputExistsError):
        process_file(frame_file, tmp_path / "exists.exr", _settings())
    assert (tmp_path / "exists.exr").read_bytes() == b"x"


def test_missing_normals_warns_and_rebuilds(tmp_path, corner_scene):
    cam, depth, normals = corner_scene
    from conftest import textured

    path = write_frame(tmp_path / "f.exr", textured(*depth.shape), depth, None)
    r = process_file(path, tmp_path / "o.exr", _settings())
    assert any("reconstructing normals" in w for w in r.warnings)
