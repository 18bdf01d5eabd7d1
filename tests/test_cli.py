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


class _FakeHelper:
    """Stands in for the background-compile process of a cold start."""

    def __init__(self):
        self.killed = self.waited = False

    def poll(self):
        return 0

    def kill(self):
        self.killed = True

    def wait(self, timeout=None):
        self.waited = True
        return 0


@pytest.fixture
def cold_cache(monkeypatch):
    """A numba cache seen as empty until the helper process (a fake) starts: then as warm, as
    once the real helper has written its first entries."""
    import ssaopost._kernels as kernels
    from ssaopost.frames import warmup

    monkeypatch.delenv("NUMBA_DISABLE_JIT", raising=False)
    helpers = []
    monkeypatch.setattr(kernels, "cache_is_warm", lambda stages=(): bool(helpers))

    def start():
        helpers.append(_FakeHelper())
        return helpers[-1]
    monkeypatch.setattr(warmup, "start_background_compile", start)
    return helpers


def test_cold_cache_a_refused_input_gets_its_one_line_alone(runner, tmp_path, frame_file,
                                                           cold_cache):
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(tmp_path / "o.exr"),
                            "--depth-channel", "depth.V"])
    assert r.exit_code == 1
    assert len(r.output.strip().splitlines()) == 1 and "available: " in r.output
    assert "compiling numba kernels" not in r.output
    # the helper compiling for the next run is stopped, so the error comes at once
    assert len(cold_cache) == 1 and cold_cache[0].killed


def test_cold_cache_says_compiling_once_the_input_is_read(runner, tmp_path, frame_file,
                                                          cold_cache):
    r = runner.invoke(cli, ["apply", str(frame_file), "-o", str(tmp_path / "o.exr"),
                            "--fov", "60", "--fstop", "2", "--focus-distance", "3"])
    assert r.exit_code == 0, r.output
    lines = r.output.strip().splitlines()
    assert lines[0].startswith("compiling numba kernels") and len(lines) >= 2
    assert sum(line.startswith("compiling numba kernels") for line in lines) == 1
    assert cold_cache[0].waited and not cold_cache[0].killed


def test_nothing_compiles_with_the_jit_disabled(monkeypatch):
    import ssaopost._kernels as kernels

    monkeypatch.setattr(kernels, "cache_is_warm", lambda stages=(): False)
    monkeypatch.setenv("NUMBA_DISABLE_JIT", "1")
    assert not kernels.needs_compiling()
    for on in ("0", "", "yes"):       # numba reads an integer; "yes" leaves its JIT on
        monkeypatch.setenv("NUMBA_DISABLE_JIT", on)
        assert kernels.needs_compiling()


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
