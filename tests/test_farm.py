"""On the farm: the shipped Open Job Description template (run by a real OpenJD runtime,
``openjd run``), ``farm-template``, and ``--progress`` (openjd_* lines on stdout)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import make_camera, textured, trace_planes, write_frame
from ssaopost_cli import farm
from ssaopost_cli.main import cli
from ssaopost_cli.progress import OPENJD_ENV, resolve_mode

ROOT = Path(__file__).resolve().parents[1]
TEMPLATE = ROOT / "farm" / farm.TEMPLATE_FILE
PACKAGED = ROOT / "cli" / "templates" / farm.TEMPLATE_FILE
# No effects: these tests are about the plumbing (frames, chunks, failures, progress), not pixels.
PLAIN = ["--no-ao", "--no-dof"]


def _sequence(folder: Path, n: int, first: int = 1, pad: int = 4):
    folder.mkdir(parents=True, exist_ok=True)
    cam = make_camera(24, 16, 60.0)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (0, 0, 1))])
    return [write_frame(folder / f"shot.{first + k:0{pad}d}.exr", textured(16, 24, seed=k),
                        depth, normals) for k in range(n)]


def _damage(path: Path):
    path.write_bytes(b"v/1\x01" + b"\x00" * 40)  # EXR magic, then garbage


def _visible(folder: Path):
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith(".")) \
        if folder.exists() else []


def _tool(name):
    """An executable of this environment (beside the interpreter) or from PATH."""
    return shutil.which(name, path=os.path.dirname(sys.executable)) or shutil.which(name)


# --------------------------------------------------------------------------- the template file

def test_shipped_template_is_the_repository_file_and_farm_template_prints_it():
    assert TEMPLATE.read_bytes() == PACKAGED.read_bytes(), \
        "farm/ and cli/templates/ must hold the same template: copy one onto the other"
    r = CliRunner().invoke(cli, ["farm-template", "openjd"])
    assert r.exit_code == 0, r.output
    assert r.stdout.encode() == TEMPLATE.read_bytes()
    assert CliRunner().invoke(cli, ["farm-template"]).stdout == r.stdout  # openjd is the default


def test_wheel_ships_the_template():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    data = project["tool"]["setuptools"]["package-data"]["ssaopost_cli"]
    assert "templates/*.yaml" in data and project["tool"]["setuptools"]["package-dir"]["ssaopost_cli"] == "cli"


def test_template_parameters_and_task_command():
    yaml = pytest.importorskip("yaml")
    doc = yaml.safe_load(TEMPLATE.read_text())
    assert doc["specificationVersion"] == "jobtemplate-2023-09"
    assert "TASK_CHUNKING" in doc["extensions"]
    params = {p["name"]: p for p in doc["parameterDefinitions"]}
    assert list(params) == ["Input", "OutputDir", "Frames", "ChunkSize", "Options"] == list(farm.PARAMETERS)
    assert [params[n]["type"] for n in params] == ["STRING", "STRING", "STRING", "INT", "STRING"]
    assert params["ChunkSize"]["default"] == 10 and params["Options"]["default"] == ""
    (step,) = doc["steps"]
    (frame,) = step["parameterSpace"]["taskParameterDefinitions"]
    assert frame["type"] == "CHUNK[INT]" and frame["range"] == "{{Param.Frames}}"
    # NONCONTIGUOUS: a stepped Frames (1001-1100:2) still fills each chunk (ssaopost reads lists)
    assert frame["chunks"] == {"defaultTaskCount": "{{Param.ChunkSize}}",
                               "rangeConstraint": "NONCONTIGUOUS"}
    # the script's task line is task_argv(), the one every docs/farm.md recipe is built on
    run = step["script"]["actions"]["onRun"]
    assert run["command"] == "bash"
    assert run["args"][1:] == ["{{Param.Input}}", "{{Param.OutputDir}}", "{{Task.Param.Frame}}",
                               "{{Param.Options}}"]
    line = " ".join(farm.task_argv('"$1"', '"$2"', '"$3"', progress="openjd"))
    assert "\nexec " + line + " " in step["script"]["embeddedFiles"][0]["data"]


def test_recipes_share_the_task_command():
    p = farm.PARAMETERS
    head = farm.task_argv(p["Input"], p["OutputDir"], "FRAMES")
    for kind, token in (("deadline", "<STARTFRAME>-<ENDFRAME>"), ("opencue", "#FRAMESPEC#")):
        text = farm.recipe(kind)
        assert " ".join(head[1:]).replace("FRAMES", token) + " " + p["Options"] in text, kind
    tractor = farm.recipe("tractor")
    compile(tractor, "tractor", "exec")  # valid Python
    assert ", ".join(repr(a) for a in head[:6]) in tractor and "'--config', '/show/look.toml'" in tractor
    with pytest.raises(ValueError):
        farm.recipe("slurm")


@pytest.fixture
def openjd():
    exe = _tool("openjd")
    if exe is None:
        pytest.skip("openjd-cli is not installed (pip install '.[test]')")
    if shutil.which("bash") is None:
        pytest.skip("the template's task script needs bash")
    return exe


def test_openjd_check_accepts_the_printed_template(openjd, tmp_path):
    printed = tmp_path / "t.yaml"
    printed.write_text(CliRunner().invoke(cli, ["farm-template", "openjd"]).stdout)
    r = subprocess.run([openjd, "check", str(printed)], capture_output=True, text=True)
    assert r.returncode == 0 and "passes validation" in r.stdout, r.stdout + r.stderr


def _openjd_run(openjd, params: dict, *extra):
    exe = _tool("ssaopost")
    assert exe is not None, "the ssaopost command is not installed in this environment"
    env = {**os.environ, "PATH": os.path.dirname(exe) + os.pathsep + os.environ.get("PATH", "")}
    env.pop(OPENJD_ENV, None)
    args = [openjd, "run", str(TEMPLATE)]
    for k, v in params.items():
        args += ["-p", f"{k}={v}"]
    return subprocess.run(args + list(extra), capture_output=True, text=True, env=env, timeout=300)


def _chunks(log: str):
    """Each task's frames, as the runtime logged its chunk (1001-1002 or 1001,1002)."""
    from ssaopost.frames.sequence import parse_frames

    return [parse_frames(c) for c in re.findall(r"Frame\(CHUNK\[INT\]\) = (\S+)", log)]


def _summaries(log: str):
    return [tuple(map(int, m)) for m in
            re.findall(r"^\S+\s+\d+ frames?: (\d+) written, (\d+) skipped, (\d+) failed", log, re.M)]


@pytest.mark.slow
def test_openjd_run_chunks_failures_and_resume(openjd, tmp_path):
    src = tmp_path / "render dir"           # blanks in paths and in Options survive the task
    _sequence(src, 6, first=1001)
    look = tmp_path / "my look" / "look.toml"
    look.parent.mkdir()
    look.write_text("no-ao = true\nno-dof = true\n")
    params = {"Input": str(src / "shot.####.exr"), "OutputDir": str(tmp_path / "post"),
              "Frames": "1001-1006", "ChunkSize": 2, "Options": f"--config '{look}' -j 1"}

    r = _openjd_run(openjd, params)
    log = r.stdout + r.stderr
    assert r.returncode == 0, log
    assert _chunks(log) == [[1001, 1002], [1003, 1004], [1005, 1006]]
    assert _summaries(log) == [(2, 0, 0)] * 3      # every frame written exactly once
    assert _visible(tmp_path / "post") == [f"shot.{f}.exr" for f in range(1001, 1007)]
    assert log.count("openjd_progress: 100") == 3

    stamps = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "post").iterdir()}
    r = _openjd_run(openjd, params)                 # a rerun (a requeued job) skips them all
    log = r.stdout + r.stderr
    assert r.returncode == 0, log
    assert _summaries(log) == [(0, 2, 0)] * 3
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "post").iterdir()} == stamps

    # every other frame: the chunks still hold ChunkSize frames each
    r = _openjd_run(openjd, {**params, "Frames": "1001-1006:2", "OutputDir": str(tmp_path / "x2")})
    log = r.stdout + r.stderr
    assert r.returncode == 0, log
    assert _chunks(log) == [[1001, 1003], [1005]]
    assert _visible(tmp_path / "x2") == ["shot.1001.exr", "shot.1003.exr", "shot.1005.exr"]

    # A damaged frame fails its own task; the farm runs the other tasks, whose frames appear.
    _damage(src / "shot.1003.exr")
    params["OutputDir"] = str(tmp_path / "post2")
    codes = {}
    for chunk in ("1001-1002", "1003-1004", "1005-1006"):
        r = _openjd_run(openjd, params, "--step", "ssaopost", "--task-param", f"Frame={chunk}")
        codes[chunk] = r.returncode
        if chunk == "1003-1004":
            log = r.stdout + r.stderr
            fails = re.findall(r"openjd_fail: (.*)", log)
            assert len(fails) == 1 and "shot.1003.exr" in fails[0], log
            assert _summaries(log) == [(1, 0, 1)]
    assert codes["1001-1002"] == 0 and codes["1005-1006"] == 0 and codes["1003-1004"] != 0
    assert _visible(tmp_path / "post2") == [f"shot.{f}.exr" for f in (1001, 1002, 1004, 1005, 1006)]


# --------------------------------------------------------------------------- --progress

def _batch(args, env=None):
    env = {OPENJD_ENV: None, **(env or {})}   # None: unset, even if this suite runs under OpenJD
    return CliRunner().invoke(cli, ["batch"] + [str(a) for a in args] + PLAIN, env=env)


def _openjd_lines(text):
    return [ln for ln in text.splitlines() if ln.startswith("openjd_")]


def test_progress_auto_in_an_openjd_session_prints_openjd_lines(tmp_path):
    _sequence(tmp_path / "in", 4)
    _damage(tmp_path / "in" / "shot.0002.exr")
    r = _batch([tmp_path / "in", "-o", tmp_path / "out", "-j", "1"],
               env={OPENJD_ENV: str(tmp_path)})
    assert r.exit_code == 3, r.output
    lines = _openjd_lines(r.stdout)
    assert lines and len(lines) == len(r.stdout.splitlines())   # stdout holds nothing else
    progress = [float(ln.split(":", 1)[1]) for ln in lines if ln.startswith("openjd_progress:")]
    assert progress == [0.0, 25.0, 50.0, 75.0, 100.0]
    fails = [ln for ln in lines if ln.startswith("openjd_fail:")]
    assert len(fails) == 1 and "shot.0002.exr" in fails[0]
    assert any(ln.startswith("openjd_status: 4/4 frames, 1 failed") for ln in lines)
    assert "openjd_" not in r.stderr and "failed: " in r.stderr   # the usual report stays on stderr


def test_progress_modes_lines_none_bar_and_quiet(tmp_path):
    _sequence(tmp_path / "in", 2)
    out = tmp_path / "out"
    r = _batch([tmp_path / "in", "-o", out, "--overwrite"])          # not a terminal: lines
    assert r.exit_code == 0, r.output
    assert "progress: 1/2 frames (50%)" in r.stderr and "progress: 2/2 frames (100%)" in r.stderr
    assert _openjd_lines(r.stdout) == []
    r = _batch([tmp_path / "in", "-o", out, "--overwrite", "--progress", "none"])
    assert r.exit_code == 0 and "progress:" not in r.stderr and r.stdout == ""
    r = _batch([tmp_path / "in", "-o", out, "--overwrite", "--progress", "bar"])
    assert r.exit_code == 0 and "2/2" in r.stderr and "progress:" not in r.stderr
    r = _batch([tmp_path / "in", "-o", out, "--overwrite", "--progress", "openjd"])
    lines = _openjd_lines(r.stdout)
    assert lines[-3:-1] == ["openjd_progress: 100", "openjd_status: 2/2 frames"]
    assert lines[-1].startswith("openjd_status: 2 frames: 2 written, 0 skipped, 0 failed")
    r = _batch([tmp_path / "in", "-o", out, "--overwrite", "-q"])
    assert r.exit_code == 0 and r.stderr == "" and r.stdout == ""
    r = _batch([tmp_path / "in", "-o", out, "--overwrite", "-q"], env={OPENJD_ENV: str(tmp_path)})
    assert "openjd_progress: 100" in r.stdout and r.stderr == ""     # the farm still reads it
    r = _batch([tmp_path / "in", "-o", out, "--progress", "sometimes"])
    assert r.exit_code == 2


class _Stream:
    def __init__(self, tty):
        self.tty = tty

    def isatty(self):
        return self.tty


def test_resolve_mode():
    assert resolve_mode(None, quiet=False, env={}, stream=_Stream(True)) == "bar"
    assert resolve_mode("auto", quiet=False, env={}, stream=_Stream(False)) == "lines"
    assert resolve_mode("auto", quiet=False, env={OPENJD_ENV: "/tmp/s"}, stream=_Stream(True)) == "openjd"
    assert resolve_mode("auto", quiet=False, env={OPENJD_ENV: ""}, stream=_Stream(True)) == "bar"
    assert resolve_mode("bar", quiet=True, env={}, stream=_Stream(True)) == "none"
    assert resolve_mode("openjd", quiet=True, env={}, stream=_Stream(False)) == "openjd"
    assert resolve_mode("none", quiet=False, env={OPENJD_ENV: "x"}, stream=_Stream(True)) == "none"


def test_farm_docs_are_current():
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "farm_docs.py"), "--check",
                        str(ROOT / "docs" / "farm.md")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    readme = (ROOT / "README.md").read_text()
    assert "farm/ssaopost-batch.openjd.yaml" in readme and "docs/farm.md" in readme
    assert "--progress" in readme
