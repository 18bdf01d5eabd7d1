"""``ssaopost batch`` and :mod:`ssaopost.frames.batch`: expansion, ranges, chunks, resume, failures,
kill safety, presets, focus over a sequence, workers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import make_camera, textured, trace_planes, write_frame
from ssaopost_cli.main import cli
from ssaopost_cli.report import Report

from ssaopost.errors import InputError, SettingsError, WorkerCrashError
from ssaopost.frames import batch, focus, sequence
from ssaopost.io.exr import read_exr
from ssaopost.settings import AOSettings, CameraSettings, DOFSettings, Settings

# Explicit effect options for every run, so that defaults changing elsewhere do not matter.
FAST = ["--ao-method", "hemisphere", "--ao-samples", "8", "--dof-method", "gather",
        "--ao-radius", "0.5", "--fstop", "2", "--fov", "60"]


def _settings(**dof):
    return Settings(camera=CameraSettings(fov_deg=60.0),
                    ao=AOSettings(method="hemisphere", samples=8, radius=0.5),
                    dof=DOFSettings(method="gather", fstop=2.0, **dof))


def _frame(path, k=0, w=48, h=32, focus_z=None):
    cam = make_camera(w, h, 60.0)
    if focus_z is None:
        planes = [((0, 0, -3.0 - 0.05 * k), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))]
    else:  # a wall facing the camera at depth focus_z
        planes = [((0, 0, -focus_z), (0, 0, 1))]
    depth, normals = trace_planes(cam, planes)
    return write_frame(path, textured(h, w, seed=k), depth, normals)


def _sequence(folder, n, first=1, pad=4, name="shot"):
    folder.mkdir(parents=True, exist_ok=True)
    return [_frame(folder / f"{name}.{first + k:0{pad}d}.exr", k) for k in range(n)]


def _run(args):
    return CliRunner().invoke(cli, ["batch"] + [str(a) for a in args] + FAST)


def _visible(folder):
    return sorted(p.name for p in Path(folder).iterdir() if not p.name.startswith("."))


def _recorded(path):
    part = read_exr(path).parts[0]
    return json.loads(part.attribute("ssaopost:settings"))


# --------------------------------------------------------------------------- failures, resume

def test_damaged_frame_fails_alone_exit_3_then_rerun_skips(tmp_path):
    _sequence(tmp_path / "in", 4)
    bad = tmp_path / "in" / "shot.0003.exr"
    bad.write_bytes(b"v/1\x01" + b"\x00" * 40)  # EXR magic, then garbage
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "-j", "1"])
    assert r.exit_code == 3, r.output
    assert "shot.0003.exr" in r.output and "Traceback" not in r.output
    fail_lines = [ln for ln in r.output.splitlines() if ln.startswith("failed:")]
    assert len(fail_lines) == 1 and "shot.0003.exr" in fail_lines[0]
    assert _visible(tmp_path / "out") == ["shot.0001.exr", "shot.0002.exr", "shot.0004.exr"]
    assert "3 written, 0 skipped, 1 failed" in r.output
    before = {p: os.stat(p).st_mtime_ns for p in (tmp_path / "out").iterdir()}
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "-j", "1"])
    assert r.exit_code == 3 and "0 written, 3 skipped, 1 failed" in r.output
    assert {p: os.stat(p).st_mtime_ns for p in (tmp_path / "out").iterdir()} == before
    bad.unlink()
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "-j", "1"])
    assert r.exit_code == 0 and "3 skipped" in r.output


def test_overwrite_replaces_existing_outputs(tmp_path):
    _sequence(tmp_path / "in", 2)
    (tmp_path / "out").mkdir()
    stale = tmp_path / "out" / "shot.0001.exr"
    stale.write_bytes(b"old")
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "-j", "1"])
    assert r.exit_code == 0 and "1 written, 1 skipped" in r.output
    assert stale.read_bytes() == b"old"
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "-j", "1", "--overwrite"])
    assert r.exit_code == 0 and "2 written, 0 skipped" in r.output
    assert read_exr(stale).parts[0].width == 48


def test_fail_fast_stops_at_first_failure(tmp_path):
    _sequence(tmp_path / "in", 4)
    (tmp_path / "in" / "shot.0001.exr").write_text("not an exr")
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "-j", "1", "--fail-fast"])
    assert r.exit_code == 3 and "not an OpenEXR file" in r.output
    assert "3 not run" in r.output
    assert _visible(tmp_path / "out") == []


def test_fatal_errors_before_any_frame_exit_1(tmp_path):
    _sequence(tmp_path / "in", 1)
    (tmp_path / "empty").mkdir()
    r = _run([tmp_path / "empty", "-o", tmp_path / "out"])
    assert r.exit_code == 1 and "no .exr files" in r.output
    r = _run([tmp_path / "in", "-o", tmp_path / "in"])          # outputs would be the inputs
    assert r.exit_code == 1 and "output folder" in r.output
    _sequence(tmp_path / "other", 1)                              # two shot.0001.exr
    r = _run([tmp_path / "in", tmp_path / "other", "-o", tmp_path / "out"])
    assert r.exit_code == 1 and "collide" in r.output
    r = _run([tmp_path / "in" / "nothing.*.exr", "-o", tmp_path / "out"])
    assert r.exit_code == 1 and "no .exr file matches" in r.output


@pytest.mark.parametrize("args", [["--frames", "5-1"], ["--chunk", "4/3"], ["--chunk", "x"],
                                  ["--focus-smoothing", "median:4"], ["--jobs", "0"]])
def test_bad_batch_options_are_usage_errors(tmp_path, args):
    _sequence(tmp_path / "in", 1)
    r = _run([tmp_path / "in", "-o", tmp_path / "out"] + args)
    assert r.exit_code == 2, r.output
    assert not (tmp_path / "out").exists()


def test_focus_options_conflicts_are_usage_errors(tmp_path):
    _sequence(tmp_path / "in", 1)
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "--focus-smoothing", "median",
              "--focus-distance", "3"])
    assert r.exit_code == 2 and "--focus-distance" in r.output
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "--focus-smoothing", "median", "--no-dof"])
    assert r.exit_code == 2


# --------------------------------------------------------------------------- inputs, ranges

@pytest.mark.parametrize("pattern", ["shot.####.exr", "shot.%04d.exr"])
def test_sequence_patterns_with_frame_step(tmp_path, pattern):
    _sequence(tmp_path / "in", 5)
    r = _run([tmp_path / "in" / pattern, "-o", tmp_path / "out", "--frames", "1-4x2", "-j", "1"])
    assert r.exit_code == 0, r.output
    assert _visible(tmp_path / "out") == ["shot.0001.exr", "shot.0003.exr"]


def test_sequence_missing_frame_in_range_is_a_frame_failure(tmp_path):
    _sequence(tmp_path / "in", 2)
    r = _run([tmp_path / "in" / "shot.####.exr", "-o", tmp_path / "out", "--frames", "1-3", "-j", "1"])
    assert r.exit_code == 3 and "shot.0003.exr" in r.output and "no such file" in r.output
    assert _visible(tmp_path / "out") == ["shot.0001.exr", "shot.0002.exr"]


def test_parse_frames_and_sequences(tmp_path):
    assert sequence.parse_frames("1001-1005x2") == [1001, 1003, 1005]
    assert sequence.parse_frames("1-3, 7,5-5:1") == [1, 2, 3, 5, 7]
    assert sequence.parse_frames("1-9:4") == [1, 5, 9]
    assert sequence.parse_frames("-2--1") == [-2, -1]
    for bad in ["", "3-1", "1-5x0", "a-b", "1-100000000"]:
        with pytest.raises(SettingsError):
            sequence.parse_frames(bad)
    p = sequence.parse_sequence(str(tmp_path / "a_####.exr"))
    assert p.width == 4 and p.path(7) == str(tmp_path / "a_0007.exr")
    assert sequence.parse_sequence("x.%d.exr").path(12) == "x.12.exr"
    assert sequence.parse_sequence("x.%03d.exr").path(12) == "x.012.exr"
    assert sequence.parse_sequence("plain.exr") is None
    with pytest.raises(InputError):
        sequence.parse_sequence("a.##.#.exr")
    assert sequence.frame_number("shot_v002.1001.exr") == 1001
    assert sequence.frame_number("beauty.exr") is None


def test_expansion_sorts_skips_hidden_and_filters_frames(tmp_path):
    for n in (10, 9, 100):
        _frame(tmp_path / f"f.{n}.exr")
    (tmp_path / ".f.11.abcd1234.tmp.exr").write_bytes(b"partial")
    (tmp_path / "notes.txt").write_text("x")
    names = [os.path.basename(p) for p, _f in sequence.expand_inputs([tmp_path])]
    assert names == ["f.9.exr", "f.10.exr", "f.100.exr"]
    # unpadded pattern finds the same frames; a glob too
    seq = sequence.expand_inputs([tmp_path / "f.#.exr"])
    assert [f for _p, f in seq] == [9, 10, 100]
    assert len(sequence.expand_inputs([tmp_path / "f.*.exr"])) == 3
    # --frames filters files by their number
    assert [f for _p, f in sequence.expand_inputs([tmp_path], frames=[9, 100, 5])] == [9, 100]


def test_chunks_partition_exactly():
    items = list(range(1001, 1011))
    for n in (1, 3, 4, 7, 10, 13):
        parts = [sequence.select_chunk(items, k, n) for k in range(1, n + 1)]
        assert sum(parts, []) == items                    # union, in order, disjoint
        sizes = [len(p) for p in parts]
        assert max(sizes) - min(sizes) <= 1
    assert sequence.parse_chunk("2/3") == (2, 3)


def test_chunk_cli_writes_only_its_part(tmp_path):
    _sequence(tmp_path / "in", 7)
    written = []
    for k in (1, 2, 3):
        out = tmp_path / f"out{k}"
        r = _run([tmp_path / "in" / "shot.####.exr", "-o", out, "--frames", "1-7",
                  "--chunk", f"{k}/3", "-j", "1"])
        assert r.exit_code == 0, r.output
        written.append(_visible(out))
    assert written[1] == ["shot.0003.exr", "shot.0004.exr"]
    assert sorted(sum(written, [])) == [f"shot.{i:04d}.exr" for i in range(1, 8)]


# --------------------------------------------------------------------------- presets

def test_config_defaults_flag_override_and_unknown_key(tmp_path):
    _sequence(tmp_path / "in", 1)
    preset = tmp_path / "preset.toml"
    preset.write_text('fstop = 4\nao_samples = 4\n"max-coc" = 12.5\nno-ao = true\nfocus-pixel = [4, 5]\n')
    runner = CliRunner()
    base = ["batch", str(tmp_path / "in"), "--ao-method", "hemisphere", "--dof-method", "gather",
            "--fov", "60", "-j", "1", "--config", str(preset)]
    r = runner.invoke(cli, base + ["-o", str(tmp_path / "a")])
    assert r.exit_code == 0, r.output
    rec = _recorded(tmp_path / "a" / "shot.0001.exr")
    assert rec["dof"]["fstop"] == 4 and rec["dof"]["max_coc_px"] == 12.5 and rec["ao"] is None
    assert rec["dof"]["focus_pixel"] == [4, 5]
    r = runner.invoke(cli, base + ["-o", str(tmp_path / "b"), "--fstop", "2"])
    assert r.exit_code == 0, r.output
    assert _recorded(tmp_path / "b" / "shot.0001.exr")["dof"]["fstop"] == 2
    # apply takes the same preset
    r = runner.invoke(cli, ["apply", str(tmp_path / "in" / "shot.0001.exr"), "-o",
                            str(tmp_path / "c.exr"), "--config", str(preset), "--fov", "60"])
    assert r.exit_code == 0, r.output
    assert _recorded(tmp_path / "c.exr")["dof"]["fstop"] == 4
    # unknown keys and bad values are usage errors
    preset.write_text("ao-radus = 0.3\n")
    r = runner.invoke(cli, base + ["-o", str(tmp_path / "d")])
    assert r.exit_code == 2 and "ao-radus" in r.output and "ao-radius" in r.output
    preset.write_text('fstop = "wide"\n')
    r = runner.invoke(cli, base + ["-o", str(tmp_path / "d")])
    assert r.exit_code == 2
    preset.write_text("[ao]\nradius = 1\n")
    r = runner.invoke(cli, base + ["-o", str(tmp_path / "d")])
    assert r.exit_code == 2 and "'ao'" in r.output
    assert not (tmp_path / "d").exists()


# --------------------------------------------------------------------------- focus

JUMPY = [3.0, 3.1, 6.0, 3.2, 3.3, 3.3, 7.0, 3.5, 3.6, 3.6]   # autofocus catching a background


def test_focus_smoothing_reduces_jumps(tmp_path):
    jobs = [batch.FrameJob(str(_frame(tmp_path / f"s.{k + 1:04d}.exr", focus_z=z)),
                           str(tmp_path / "out" / f"s.{k + 1:04d}.exr"), k + 1)
            for k, z in enumerate(JUMPY)]
    raw = [s.distance for s in focus.focus_first_pass(jobs, _settings())]
    np.testing.assert_allclose(raw, JUMPY, rtol=1e-5)
    raw_jump = np.max(np.abs(np.diff(1.0 / np.array(raw))))
    for spec in ("median:3", "ema:0.3"):
        smoothed = focus.assign_focus(jobs, _settings(), smoothing=focus.parse_focus_smoothing(spec))
        d = np.array([j.focus_distance for j in smoothed])
        jump = np.max(np.abs(np.diff(1.0 / d)))
        assert jump < 0.35 * raw_jump, (spec, d)
        assert all(j.focus_source.endswith("smoothed") for j in smoothed)
    med = [j.focus_distance for j in focus.assign_focus(jobs, _settings(),
                                                        smoothing=focus.FocusSmoothing("median", 3))]
    assert max(med) < 3.7                                   # single-frame spikes gone
    # a farm chunk sees the same smoothed focus as the whole sequence
    full = focus.assign_focus(jobs, _settings(), smoothing=focus.FocusSmoothing("ema", alpha=0.5))
    part = focus.assign_focus(jobs[4:7], _settings(), smoothing=focus.FocusSmoothing("ema", alpha=0.5),
                              all_jobs=jobs)
    np.testing.assert_allclose([j.focus_distance for j in part],
                               [j.focus_distance for j in full[4:7]], rtol=1e-3)


def test_smooth_focus_keeps_failed_frames_and_infinity():
    out = focus.smooth_focus([2.0, None, float("inf"), 2.0, 2.0], focus.FocusSmoothing("median", 3))
    assert out[1] is None and out[2] == 2.0
    assert focus.smooth_focus([5.0] * 4, focus.FocusSmoothing("ema", alpha=0.2)) == pytest.approx([5.0] * 4)


def test_focus_smoothing_cli_records_smoothed_focus(tmp_path):
    (tmp_path / "in").mkdir()
    for k, z in enumerate(JUMPY[:5]):
        _frame(tmp_path / "in" / f"s.{k + 1:04d}.exr", focus_z=z)
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "-j", "1", "--focus-smoothing", "median:3"])
    assert r.exit_code == 0, r.output
    focus = [_recorded(tmp_path / "out" / f"s.{k + 1:04d}.exr")["dof"]["focus_distance"]
             for k in range(5)]
    assert focus[2] == pytest.approx(3.2, rel=1e-4)      # the 6.0 spike is replaced


def test_focus_curve_interpolation(tmp_path):
    curve_file = tmp_path / "pull.csv"
    curve_file.write_text("frame,distance\n# a focus pull\n1, 2.0\n5,4.0\n\n9,inf\n")
    curve = focus.read_focus_curve(curve_file)
    assert curve == [(1.0, 2.0), (5.0, 4.0), (9.0, float("inf"))]
    assert focus.focus_from_curve(curve, 0) == 2.0
    assert focus.focus_from_curve(curve, 3) == pytest.approx(3.0)
    assert focus.focus_from_curve(curve, 7) == pytest.approx(8.0)   # halfway to inf in 1/d
    assert focus.focus_from_curve(curve, 20) == float("inf")
    for bad in ("1,2\n1,3\n", "1,-2\n", "1;2\n3;4\n", ""):
        curve_file.write_text(bad)
        with pytest.raises(InputError):
            focus.read_focus_curve(curve_file)
    # through the CLI: each frame's recorded focus follows the curve
    _sequence(tmp_path / "in", 3)
    curve_file.write_text("1,2.0\n3,3.0\n")
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "-j", "1", "--focus-curve", curve_file])
    assert r.exit_code == 0, r.output
    got = [_recorded(tmp_path / "out" / f"shot.{k:04d}.exr")["dof"]["focus_distance"] for k in (1, 2, 3)]
    assert got == pytest.approx([2.0, 2.5, 3.0])
    # a file without a frame number cannot follow a curve: fatal before any frame
    (tmp_path / "nonum").mkdir()
    _frame(tmp_path / "nonum" / "beauty.exr")
    r = _run([tmp_path / "nonum", "-o", tmp_path / "out2", "--focus-curve", curve_file])
    assert r.exit_code == 1 and "frame number" in r.output
    assert _visible(tmp_path / "out2") == []


# --------------------------------------------------------------------------- debug, temps

def test_debug_exports_per_frame_and_resume_of_missing_debug(tmp_path):
    _sequence(tmp_path / "in", 2)
    dbg = tmp_path / "dbg"
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "-j", "1", "--debug-dir", dbg])
    assert r.exit_code == 0, r.output
    expect = sorted(f"shot.{k:04d}.{kind}.{ext}" for k in (1, 2) for kind in ("ao", "coc")
                    for ext in ("exr", "png"))
    assert _visible(dbg) == expect
    (dbg / "shot.0002.coc.png").unlink()   # as if killed between the output and its debug images
    r = _run([tmp_path / "in", "-o", tmp_path / "out", "-j", "1", "--debug-dir", dbg])
    assert r.exit_code == 0 and "1 written, 1 skipped" in r.output
    assert _visible(dbg) == expect


def test_stale_temporaries_are_removed_fresh_ones_kept(tmp_path):
    _sequence(tmp_path / "in", 2)
    out = tmp_path / "out"
    out.mkdir()
    stale = out / ".shot.0001.k3j4h5g6.tmp.exr"      # left by a killed run
    stale.write_bytes(b"partial")
    old = time.time() - 3600
    os.utime(stale, (old, old))
    live = out / ".shot.0002.a1b2c3d4.tmp.exr"       # a writer touching it right now
    live.write_bytes(b"being written")
    future = time.time() + 3600
    os.utime(live, (future, future))
    other = out / ".unrelated.zzzzzzzz.tmp.exr"      # not a frame of this batch
    other.write_bytes(b"x")
    os.utime(other, (old, old))
    r = _run([tmp_path / "in", "-o", out, "-j", "1"])
    assert r.exit_code == 0, r.output
    assert not stale.exists() and live.exists() and other.exists()
    assert _visible(out) == ["shot.0001.exr", "shot.0002.exr"]


def _cli_env():
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[1])
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    return env


def test_sigkill_mid_batch_leaves_only_complete_frames_and_rerun_finishes(tmp_path):
    n = 40
    src = tmp_path / "in"
    src.mkdir()
    for k in range(n):
        _frame(src / f"k.{k + 1:04d}.exr", k, w=128, h=96)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ssaopost_cli.main", "batch", str(src), "-o", str(out),
           "-j", "2", "-q"] + FAST[:2] + ["--ao-samples", "64"] + FAST[4:]
    proc = subprocess.Popen(cmd, env=_cli_env(), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if out.is_dir() and any(not p.startswith(".") for p in os.listdir(out)):
                break
            time.sleep(0.002)
        os.killpg(proc.pid, signal.SIGKILL)   # the farm kills the task: parent and workers
    finally:
        proc.wait(timeout=30)
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL, "the batch finished before it could be killed"
    done = _visible(out)
    assert 0 < len(done) < n
    for name in done:                          # every visible output is a complete frame
        assert read_exr(out / name).parts[0].pixels.shape == (96, 128, 4 + 1 + 3)
    assert all(p.endswith(".tmp.exr") for p in os.listdir(out) if p.startswith("."))
    r = CliRunner().invoke(cli, cmd[3:7] + ["-j", "1"] + cmd[10:])
    assert r.exit_code == 0, r.output
    assert f"{n - len(done)} written, {len(done)} skipped, 0 failed" in r.output
    assert sorted(os.listdir(out)) == [f"k.{k + 1:04d}.exr" for k in range(n)]   # no temps left


# --------------------------------------------------------------------------- workers

@pytest.mark.parametrize("workers", [[], ["--isolate"]], ids=["threads", "processes"])
def test_two_jobs_give_the_same_pixels_as_one(tmp_path, workers):
    _sequence(tmp_path / "in", 3)
    (tmp_path / "in" / "shot.0002.exr").write_text("broken")
    r1 = _run([tmp_path / "in", "-o", tmp_path / "j1", "-j", "1"])
    r2 = _run([tmp_path / "in", "-o", tmp_path / "j2", "-j", "2"] + workers)
    assert r1.exit_code == r2.exit_code == 3, r2.output
    assert "shot.0002.exr" in r2.output and "not an OpenEXR file" in r2.output
    assert _visible(tmp_path / "j1") == _visible(tmp_path / "j2") == ["shot.0001.exr", "shot.0003.exr"]
    for name in _visible(tmp_path / "j1"):
        a = read_exr(tmp_path / "j1" / name).parts[0]
        b = read_exr(tmp_path / "j2" / name).parts[0]
        np.testing.assert_array_equal(a.pixels, b.pixels)
        assert a.attribute("ssaopost:settings") == b.attribute("ssaopost:settings")


def _die_on_three(item):
    if item == 3:
        os._exit(7)            # a worker crash (segfault, OOM kill) while on this item
    return item * 10


def test_worker_crash_fails_only_its_frame():
    with batch.WorkerPool(2, 1) as pool:
        got = dict(batch._pool_map(pool, _die_on_three, [1, 2, 3, 4, 5],
                                   on_crash=lambda item: f"crashed {item}"))
    assert got == {0: 10, 1: 20, 2: "crashed 3", 3: 40, 4: 50}


def test_worker_crash_result_is_a_frame_error():
    res = batch._crash_result(batch.FrameJob("in/a.exr", "out/a.exr", 1))
    assert isinstance(res.error, WorkerCrashError) and "a.exr" in str(res.error)


def test_plan_workers_never_oversubscribes():
    cores = batch.machine_cores()
    for jobs in (None, 1, 2, 3, 64):
        n, t = batch.plan_workers(8, jobs)
        assert 1 <= n <= 8 and t >= 1
        assert n * t <= max(cores, n)
    assert batch.plan_workers(1, 8)[0] == 1


def test_report_codes_and_summary():
    from ssaopost.frames.pipeline import FrameResult

    rep = Report(total=4)
    assert rep.done(FrameResult("a.exr", "o/a.exr")) is None
    assert rep.done(FrameResult("b.exr", "o/b.exr", skipped=True)) is None
    line = rep.done(FrameResult("c.exr", None, error=SettingsError("--focus-pixel", "9,9", "outside")))
    assert line.startswith("failed: c.exr: invalid --focus-pixel")
    rep.elapsed_s = 2.0
    s = str(rep)
    assert "4 frames: 1 written, 1 skipped, 1 failed, 1 not run" in s and "0.50 frames/s" in s
    assert "failed frames: c.exr" in s and rep.return_code == 3
    assert Report(total=1, written=1).return_code == 0
    assert Report(interrupted=True).return_code == 130
