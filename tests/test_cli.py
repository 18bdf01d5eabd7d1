"""The command line through click's CliRunner: exit codes, messages, refusals."""

import os
import subprocess
import sys

import pytest
from click.testing import CliRunner

from ssaopost_cli.main import cli


@pytest.fixture
def runner():
    return CliRunner()


def test_apply_writes_output_and_debug(runner, tmp_path, frame_file):
    out = tmp_path / "out.exr"
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(out), "--fov", "60",
                            "--ao-radius", "0.5", "--fstop", "2", "--focus-distance", "3",
                            "--debug-dir", str(tmp_path / "dbg")])
    assert r.exit_code == 0, r.output
    assert out.exists() and (tmp_path / "dbg" / "out.ao.exr").exists()
    assert "wrote" in r.output


def test_refused_overwrite_then_overwrite(runner, tmp_path, frame_file):
    out = tmp_path / "out.exr"
    out.write_bytes(b"keep me")
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(out)])
    assert r.exit_code == 1
    assert "exists; pass --overwrite" in r.output and "Traceback" not in r.output
    assert out.read_bytes() == b"keep me"
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(out), "--overwrite", "--no-dof"])
    assert r.exit_code == 0, r.output


def test_output_equal_to_input_is_refused(runner, frame_file):
    before = frame_file.read_bytes()
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(frame_file), "--overwrite"])
    assert r.exit_code == 1 and "is the input file" in r.output
    assert frame_file.read_bytes() == before


@pytest.mark.parametrize("args, option", [
    (["--fstop", "0"], "--fstop"),
    (["--ao-radius", "-1"], "--ao-radius"),
    (["--max-coc", "0"], "--max-coc"),
    (["--fov", "180"], "--fov"),
    (["--focus-distance", "0.01", "--focal-length", "50"], "--focus-distance"),
    (["--ao-quality", "best"], "--ao-quality"),
    (["--ao-grid", "0"], "--ao-grid"),
])
def test_invalid_settings_exit_2_before_reading(runner, tmp_path, args, option):
    # the input does not even exist: settings are checked first
    r = runner.invoke(cli, ["apply", str(tmp_path / "missing.exr"), "-o", str(tmp_path / "o.exr")] + args)
    assert r.exit_code == 2, r.output
    assert option in r.output
    assert not (tmp_path / "o.exr").exists()


def test_missing_channel_message_lists_available(runner, tmp_path, frame_file):
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(tmp_path / "o.exr"),
                            "--depth-channel", "depth.V"])
    assert r.exit_code == 1
    assert "available: " in r.output and "N.X" in r.output
    assert len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "o.exr").exists()


def test_not_an_exr(runner, tmp_path):
    bad = tmp_path / "bad.exr"
    bad.write_text("nope")
    r = runner.invoke(cli, ["apply", str(bad), "-o", str(tmp_path / "o.exr")])
    assert r.exit_code == 1 and "not an OpenEXR file" in r.output
    assert not (tmp_path / "o.exr").exists()


def test_help_does_not_import_numba():
    code = ("import sys; from ssaopost_cli.main import cli; "
            "from click.testing import CliRunner; r = CliRunner().invoke(cli, ['apply', '--help']); "
            "assert r.exit_code == 0; print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_version_and_show_versions(runner):
    r = runner.invoke(cli, ["--version"])
    assert r.exit_code == 0 and "0.1.0" in r.output
    r = runner.invoke(cli, ["--show-versions"])
    assert r.exit_code == 0 and "numba:" in r.output and "OpenImageIO:" in r.output
