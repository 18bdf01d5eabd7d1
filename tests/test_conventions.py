"""Conventions other VFX tools share: oiiotool's and Houdini's frame tokens, %V view names."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import make_camera, textured, trace_planes, write_frame
from ssaopost_cli.main import cli

from ssaopost.errors import InputError
from ssaopost.frames import sequence
from ssaopost.io.exr import read_exr

PLAIN = ["--no-ao", "--no-dof", "-j", "1"]


def _frame(path: Path, seed=0):
    path.parent.mkdir(parents=True, exist_ok=True)
    cam = make_camera(24, 16, 60.0)
    depth, normals = trace_planes(cam, [((0, 0, -3.0 - 0.1 * seed), (0, 0, 1))])
    return write_frame(path, textured(16, 24, seed=seed), depth, normals)


def _visible(folder: Path):
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith(".")) \
        if folder.exists() else []


def _batch(*args):
    return CliRunner().invoke(cli, ["batch"] + [str(a) for a in args])


# --------------------------------------------------------------------------- frame tokens

@pytest.mark.parametrize("name, width, frame12", [
    ("a.@@@@.exr", 4, "a.0012.exr"), ("a.@.exr", 1, "a.12.exr"), ("a.@@@.exr", 3, "a.012.exr"),
    ("a.####.exr", 4, "a.0012.exr"), ("a.#.exr", 1, "a.12.exr"), ("a.%04d.exr", 4, "a.0012.exr"),
    ("a.$F4.exr", 4, "a.0012.exr"), ("a.$F.exr", 0, "a.12.exr"), ("a_$F3.b.exr", 3, "a_012.b.exr"),
])
def test_frame_tokens(name, width, frame12):
    p = sequence.parse_sequence(name)
    assert p.width == width and p.path(12) == frame12


@pytest.mark.parametrize("name", ["a.$FF.exr", "a.$FPS.exr", "a.$F4x.exr", "a.$F3_b.exr", "a.b.exr"])
def test_not_frame_tokens(name):
    assert sequence.parse_sequence(name) is None


def test_two_frame_tokens_are_refused():
    for name in ("a.@@.####.exr", "a.$F4.%04d.exr"):
        with pytest.raises(InputError, match="more than one frame placeholder"):
            sequence.parse_sequence(name)


@pytest.mark.parametrize("pattern, names", [
    ("shot.@@@@.exr", ["shot.0001.exr", "shot.0002.exr", "shot.0003.exr"]),
    ("shot.$F4.exr", ["shot.0001.exr", "shot.0002.exr", "shot.0003.exr"]),
    ("shot.$F.exr", ["shot.1.exr", "shot.2.exr", "shot.3.exr"]),
])
def test_batch_reads_oiiotool_and_houdini_patterns(tmp_path, pattern, names):
    for k, n in enumerate(names + ["shot.0004.exr" if "0" in names[0] else "shot.4.exr"]):
        _frame(tmp_path / "in" / n, k)
    r = _batch(tmp_path / "in" / pattern, "-o", tmp_path / "out", "--frames", "1-3", *PLAIN)
    assert r.exit_code == 0, r.output
    assert _visible(tmp_path / "out") == names
    # without --frames: the frames that exist, padding respected
    r = _batch(tmp_path / "in" / pattern, "-o", tmp_path / "all", *PLAIN)
    assert r.exit_code == 0, r.output
    assert len(_visible(tmp_path / "all")) == 4


# --------------------------------------------------------------------------- view names

def _stereo(folder: Path, token_of=lambda v: v):
    for f in (1, 2):
        for k, view in enumerate(("left", "right")):
            _frame(folder / f"shot.{token_of(view)}.{f:04d}.exr", seed=2 * f + k)


def test_substitute_view():
    assert sequence.substitute_view("/s/shot.%V.####.exr", "left") == "/s/shot.left.####.exr"
    assert sequence.substitute_view("/s/shot_%v.%04d.exr", "right") == "/s/shot_r.%04d.exr"
    assert sequence.substitute_view("/s/shot.####.exr", None) == "/s/shot.####.exr"
    with pytest.raises(InputError, match="--view"):
        sequence.substitute_view("/s/shot.%V.####.exr", None)


def test_view_pattern_picks_that_views_files(tmp_path):
    _stereo(tmp_path / "in")
    r = _batch(tmp_path / "in" / "shot.%V.####.exr", "--view", "left", "--frames", "1-2",
               "-o", tmp_path / "out", *PLAIN)
    assert r.exit_code == 0, r.output     # one-view files: --view chose the files, not a view inside
    assert _visible(tmp_path / "out") == ["shot.left.0001.exr", "shot.left.0002.exr"]
    r = _batch(tmp_path / "in" / "shot.%V.####.exr", "--view", "right", "-o", tmp_path / "out", *PLAIN)
    assert r.exit_code == 0, r.output     # without --frames: the right view's existing frames
    assert _visible(tmp_path / "out") == ["shot.left.0001.exr", "shot.left.0002.exr",
                                          "shot.right.0001.exr", "shot.right.0002.exr"]
    r = _batch(tmp_path / "in" / "shot.%V.####.exr", "-o", tmp_path / "none", *PLAIN)
    assert r.exit_code == 1 and "--view" in r.output and "Traceback" not in r.output
    # a file not named by %V keeps --view's meaning: a view inside the file
    r = _batch(tmp_path / "in" / "shot.left.0001.exr", "--view", "left", "-o", tmp_path / "o2", *PLAIN)
    assert r.exit_code == 3 and "no view 'left'" in r.output


def test_short_view_token_and_focus_pass(tmp_path):
    _stereo(tmp_path / "in", token_of=lambda v: v[0])
    r = _batch(tmp_path / "in" / "shot.%v.####.exr", "--view", "left", "--frames", "1-2",
               "-o", tmp_path / "out", "--no-ao", "--dof-method", "gather", "--fstop", "2",
               "--fov", "60", "--focus-smoothing", "median:3", "-j", "1")
    assert r.exit_code == 0, r.output     # the focus pass reads the files as the frames do
    assert _visible(tmp_path / "out") == ["shot.l.0001.exr", "shot.l.0002.exr"]
    for name in _visible(tmp_path / "out"):
        recorded = json.loads(read_exr(tmp_path / "out" / name).parts[0].attribute("ssaopost:settings"))
        assert recorded["dof"]["focus_distance"] is not None   # smoothed, not left to autofocus


# --------------------------------------------------------------------------- --compression

FAST = ["--ao-method", "hemisphere", "--ao-samples", "8", "--dof-method", "gather",
        "--ao-radius", "0.5", "--fstop", "2", "--fov", "60"]


def _compressed_frame(path: Path, compression: str):
    cam = make_camera(24, 16, 60.0)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))])
    return write_frame(path, textured(16, 24), depth, normals, attributes={"compression": compression})


def _compression(path) -> tuple[str, float | None]:
    part = read_exr(path).parts[0]   # what OpenImageIO's spec says, as oiiotool --info -v shows
    return part.attribute("compression"), part.attribute("openexr:dwaCompressionLevel")


def _apply(*args):
    return CliRunner().invoke(cli, ["apply"] + [str(a) for a in args])


@pytest.mark.parametrize("option, expected", [
    ("zip", ("zip", None)), ("zips", ("zips", None)), ("piz", ("piz", None)), ("rle", ("rle", None)),
    ("none", ("none", None)), ("DWAA:60", ("dwaa", 60.0)), ("dwab", ("dwab", None)),
])
def test_compression_option_reaches_the_file(tmp_path, option, expected):
    src = _compressed_frame(tmp_path / "in.exr", "piz" if option != "piz" else "zip")
    r = _apply(src, "-o", tmp_path / "out.exr", "--no-ao", "--no-dof", "--compression", option)
    assert r.exit_code == 0, r.output
    got = _compression(tmp_path / "out.exr")
    assert got[0] == expected[0]
    if expected[1] is not None:
        assert got[1] == pytest.approx(expected[1])


def test_compression_defaults_to_the_inputs_and_debug_exrs_follow(tmp_path):
    src = _compressed_frame(tmp_path / "in.exr", "piz")
    r = _apply(src, "-o", tmp_path / "a.exr", "--debug-dir", tmp_path / "da", *FAST)
    assert r.exit_code == 0, r.output
    for p in (tmp_path / "a.exr", tmp_path / "da" / "a.ao.exr", tmp_path / "da" / "a.coc.exr"):
        assert _compression(p)[0] == "piz", p
    r = _apply(src, "-o", tmp_path / "b.exr", "--debug-dir", tmp_path / "db", *FAST,
               "--compression", "dwab:90")
    assert r.exit_code == 0, r.output
    for p in (tmp_path / "b.exr", tmp_path / "db" / "b.ao.exr", tmp_path / "db" / "b.coc.exr"):
        assert _compression(p) == ("dwab", pytest.approx(90.0)), p
    oiiotool = shutil.which("oiiotool", path=os.path.dirname(sys.executable)) or shutil.which("oiiotool")
    if oiiotool:
        info = subprocess.run([oiiotool, "--info", "-v", str(tmp_path / "b.exr")],
                              capture_output=True, text=True).stdout
        assert 'compression: "dwab"' in info and "dwaCompressionLevel: 90" in info


def test_batch_compression_and_preset(tmp_path):
    (tmp_path / "in").mkdir()
    _compressed_frame(tmp_path / "in" / "s.0001.exr", "zip")
    preset = tmp_path / "p.toml"
    preset.write_text('compression = "rle"\n')
    r = _batch(tmp_path / "in", "-o", tmp_path / "out", "--config", preset, *PLAIN)
    assert r.exit_code == 0, r.output
    assert _compression(tmp_path / "out" / "s.0001.exr")[0] == "rle"


@pytest.mark.parametrize("bad", ["lzw", "zip:3", "dwaa:0", "dwaa:x", "dwab:-1", ""])
def test_bad_compression_is_a_usage_error(tmp_path, bad):
    src = _compressed_frame(tmp_path / "in.exr", "zip")
    r = _apply(src, "-o", tmp_path / "out.exr", "--no-ao", "--no-dof", "--compression", bad)
    assert r.exit_code == 2 and "--compression" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "out.exr").exists()


def test_unsupported_compression_is_one_line_before_any_frame(tmp_path, monkeypatch):
    from ssaopost.io import exr

    monkeypatch.setattr(exr, "compression_supported", lambda name: name != "htj2k256")
    (tmp_path / "in").mkdir()
    _compressed_frame(tmp_path / "in" / "s.0001.exr", "zip")
    r = _batch(tmp_path / "in", "-o", tmp_path / "out", "--compression", "htj2k", *PLAIN)
    assert r.exit_code == 2 and "Traceback" not in r.output
    (line,) = [ln for ln in r.output.splitlines() if "htj2k" in ln]
    assert "OpenImageIO" in line and "zip" in line
    assert _visible(tmp_path / "out") == []


def test_htj2k_where_supported(tmp_path):
    from ssaopost.io import exr

    if not exr.compression_supported("htj2k256"):
        pytest.skip("this OpenImageIO build cannot write HTJ2K")
    src = _compressed_frame(tmp_path / "in.exr", "zip")
    r = _apply(src, "-o", tmp_path / "out.exr", "--no-ao", "--no-dof", "--compression", "htj2k")
    assert r.exit_code == 0, r.output
    assert _compression(tmp_path / "out.exr")[0] == "htj2k256"
    assert exr.compression_supported("zip") and not exr.compression_supported("nonsense")


def test_output_settings_compression_validation():
    from ssaopost.errors import SettingsError
    from ssaopost.settings import OutputSettings

    assert OutputSettings(compression=" DWAA:45 ").compression == "dwaa:45"
    assert OutputSettings().compression is None
    with pytest.raises(SettingsError, match="--compression"):
        OutputSettings(compression="b44x")
