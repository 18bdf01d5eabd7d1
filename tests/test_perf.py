"""The perf section's pieces that do not time anything: the frames' sample noise and the
report table (the timings themselves live in ``ssaopost bench --perf``, never in a test)."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest

from ssaopost.measure import perf


def test_render_noise_is_seeded_unbiased_and_of_the_stated_size():
    flat = np.full((200, 300), 0.25, np.float32)
    a = perf.render_noise(flat, 3)
    np.testing.assert_array_equal(a, perf.render_noise(flat, 3))
    assert a.dtype == np.float32 and not np.array_equal(a, perf.render_noise(flat, 4))
    rel = a / flat - 1.0
    assert abs(rel.mean()) < 0.1 * perf.RENDER_NOISE
    assert abs(rel.std() / perf.RENDER_NOISE - 1.0) < 0.02


def test_noise_makes_a_flat_frame_compress_like_a_render():
    # flat shading (a few distinct values) deflates far better than a render does
    ys, xs = np.mgrid[0:256, 0:256]
    flat = np.where((xs // 32 + ys // 32) % 2 == 0, 0.2, 0.7).astype(np.float32)
    ratio = [len(zlib.compress(v.tobytes(), 4)) / v.nbytes for v in (flat, perf.render_noise(flat, 0))]
    assert ratio[0] < 0.05 and ratio[1] > 0.3


def _fake_result():
    t = {"total": 1.0, "read": 0.1, "ao": 0.3, "dof": 0.2, "write": 0.4}
    b = {"per_frame_s": 0.8, "frames_per_s": 1.25, "jobs": 2, "threads_per_job": 1,
         "cores_used": 1.9}
    return {"frame_1080p": t, "io_1080p_s": 0.5, "ratio_frame_over_io": 2.0, "batch_1080p": b,
            "ratio_batch_frame_over_io": 1.6, "io_1080p_flat_s": 0.4, "batch_1080p_flat": b,
            "ratio_batch_frame_over_io_flat": 2.0, "file_mb": {"1080p": 28.2, "1080p_flat": 7.8},
            "ratio_batch_frame_over_io_rounds": [1.5, 1.6, 1.9], "io_1080p_over_s": 0.55,
            "batch_1080p_over": dict(b, per_frame_s=0.85), "ratio_batch_frame_over_io_over": 1.55,
            "ratio_batch_frame_over_io_over_rounds": [1.4, 1.55, 1.7],
            "batch_360p_1": b, "batch_360p_n": b, "batch_360p_1x1": b, "batch_360p_speedup": 1.3,
            "batch_360p_speedup_1x1": 1.6, "frame_4k": t, "frame_1080p_scaling": t,
            "ratio_4k_over_1080p": 3.3, "frame_4k_1thread": t, "speedup_2_cores_4k": 1.6,
            "frame_4k_same_grid": t, "ratio_4k_over_1080p_same_grid": 3.9,
            "ao_grid": {"1080p": 3, "4k": 4}, "speedup_cpu_loop": [1.62, 1.95],
            "speedup_2_cores_4k_rounds": [1.5, 1.6, 1.8],
            "startup": {"help_s": 0.1, "warm_64px_s": 0.8, "cold_64px_s": 11.0,
                        "cold_run_says_compiling": True},
            "peak_1080p": {"peak_gib": 0.4, "total_s": 1.0}}


def test_perf_table_reports_both_frames_and_every_target():
    table = perf.perf_markdown(_fake_result())
    assert ("| ratio batch frame / I/O (target <= 2) | 1.60 | frame with sample noise, 28.2 MB; "
            "median of 3 rounds (per round 1.50-1.90x) |") in table
    assert ("(a re-run with `--overwrite`): I/O, batch frame | 0.550 s, 0.850 s | ratio 1.55; "
            "median of 3 rounds (per round 1.40-1.70x) |") in table
    assert "0.400 s, 0.800 s" in table
    assert "ratio 2.00; 7.8 MB, 3.6x smaller than the noisy frame" in table
    assert "| ratio 4K / 1080p, default settings (AO grid 4 at 4K, 3 at 1080p) | 3.30 |" in table
    assert "| ratio 4K / 1080p at the same work per pixel (target 3.6-4.4) | 3.90 |" in table
    assert "`--ao-grid 3`" in table
    assert ("| 1.60 | median of 3 rounds (per round 1.50-1.80x); the machine in the same rounds: a "
            "compute-only loop gained 1.62-1.95x from its 2nd core |") in table
    fastest = perf.perf_markdown(dict(_fake_result(), speedup_2_cores_4k_fastest=1.8,
                                      frame_4k_fastest_s=2.5, frame_4k_1thread_fastest_s=4.5,
                                      frame_4k_threads=2))
    assert ("(per round 1.50-1.80x); fastest rounds 4.500 s on 1 thread, 2.500 s on 2: 1.80x; "
            "the machine") in fastest
    busy = perf.perf_markdown(dict(_fake_result(), frame_4k=dict(_fake_result()["frame_4k"], cpu=1.8)))
    assert "| 1.000 s | 1.80 cores busy, CPU 1.80 s |" in busy
    for target in ("<= 2", "3.6-4.4", ">= 1.7", "<= 0.3 s", "<= 1.5 s", "<= 15 s", "<= 1 GiB"):
        assert f"target {target}" in table


def test_fastest_ratio_takes_each_side_from_its_own_fastest_round():
    one_thread = [{"total": 10.0}, {"total": 7.0}, {"total": 9.0}]
    two_threads = [{"total": 4.0}, {"total": 5.0}, {"total": 3.5}]
    # per round: 2.5, 1.4, 2.57; the fastest rounds are the second and the third
    assert perf.fastest_ratio(one_thread, two_threads, lambda t: t["total"]) == 7.0 / 3.5


def test_reference_loop_matches_python_on_any_thread_count():
    import math

    from ssaopost._kernels._jit import threads
    from ssaopost._kernels.calibrate import spin_rows

    want = np.empty(9)
    for y in range(9):
        x = 0.0
        for k in range(50):
            x = x * 0.999999 + math.sin(k * 1e-3 + y)
        want[y] = x
    for n in (1, 2):
        got = np.empty(9)
        with threads(n):
            spin_rows(got, 50)
        np.testing.assert_allclose(got, want, rtol=1e-9)


def _record_replaces(monkeypatch):
    """Patch the EXR writer's final rename to record (destination name, whether it existed)."""
    import os

    from ssaopost.io import exr

    seen = []
    real = os.replace

    def replace(src, dst):
        seen.append((os.path.basename(dst), os.path.exists(dst)))
        return real(src, dst)
    monkeypatch.setattr(exr.os, "replace", replace)
    return seen


def test_timed_writes_create_their_files_unless_asked_to_overwrite(frame_file, tmp_path,
                                                                  monkeypatch):
    from ssaopost.settings import Settings

    seen = _record_replaces(monkeypatch)
    fresh_io = perf.io_runner(frame_file, tmp_path)
    over_io = perf.io_runner(frame_file, tmp_path, fresh=False)
    fresh_batch = perf.batch_runner(frame_file, tmp_path, Settings(), 2, 1)
    over_batch = perf.batch_runner(frame_file, tmp_path, Settings(), 2, 1, fresh=False)
    del seen[:]                       # the warm-ups
    for run in (fresh_io, over_io, fresh_batch, over_batch):
        run()
    existed = {}
    for name, was in seen:
        existed.setdefault(name, []).append(was)
    assert existed["io_floor.exr"] == [False]
    assert existed["io_floor_over.exr"] == [True]
    assert len(seen) == 2 + 2 + 2
    batch_calls = seen[2:]
    assert [was for _name, was in batch_calls] == [False] * 2 + [True] * 2   # every frame


def test_run_perf_takes_each_ratio_within_its_round(tmp_path, monkeypatch):
    # Fake runners whose timings double every round (the machine drifting): a ratio of two
    # figures of the same round stays constant, so any mix-up of rounds (or of numerator and
    # denominator) shows.
    speed = [1.0]
    real_rounds = perf._rounds

    def rounds(measures, n):
        first = next(iter(measures))
        fn = measures[first]

        def slower():
            speed[0] *= 2.0          # each round starts with its first measurement
            return fn()
        return real_rounds(dict(measures, **{first: slower}), n)

    def growing(value, make=lambda t: t):
        return lambda: make(value * speed[0])

    def frame(path, out_dir, settings, threads=None):
        base = {"1080p": 1.0, "4k": 4.0 if threads is None else 7.0}[Path(path).stem]
        if settings.ao.grid is not None:
            base *= 1.1
        return growing(base, lambda t: {"total": t, "read": t / 4, "ao": t / 4, "dof": t / 4,
                                        "write": t / 4, "cpu": 1.8 * t})

    def batch(path, out_dir, settings, n_frames, jobs_n, threads=None, *, fresh=True):
        per = {"1080p": 0.8 if fresh else 0.9, "1080p_flat": 0.6, "360p": 0.1}[Path(path).stem]
        return growing(per, lambda t: {"per_frame_s": t, "frames_per_s": 1 / t, "jobs": 2,
                                       "threads_per_job": 1, "cores_used": 1.9})

    def io(path, out_dir, *, fresh=True):
        return growing({"1080p": 0.4 if fresh else 0.5, "1080p_flat": 0.3}[Path(path).stem])

    def frames(folder, with_8k=False):
        Path(folder).mkdir(parents=True, exist_ok=True)
        paths = {k: Path(folder) / f"{k}.exr" for k in ("1080p", "1080p_flat", "4k", "360p", "64px")}
        for p in paths.values():
            p.write_bytes(b"x")     # only their sizes are read
        return paths
    monkeypatch.setattr(perf, "make_frames", frames)
    monkeypatch.setattr(perf, "_rounds", rounds)
    monkeypatch.setattr(perf, "frame_runner", frame)
    monkeypatch.setattr(perf, "batch_runner", batch)
    monkeypatch.setattr(perf, "io_runner", io)
    monkeypatch.setattr(perf, "cpu_runner",
                        lambda threads=None: growing(0.3 if threads == 1 else 0.16))
    monkeypatch.setattr(perf, "startup", lambda paths, folder, repeats: {})
    monkeypatch.setattr(perf, "peak_memory", lambda path, folder: {})
    res = perf.run_perf(tmp_path, repeats=3)
    expect = {"ratio_frame_over_io_rounds": 1.0 / 0.4,
              "ratio_batch_frame_over_io_rounds": 0.8 / 0.4,
              "ratio_batch_frame_over_io_over_rounds": 0.9 / 0.5,
              "ratio_4k_over_1080p_rounds": 4.0,
              "ratio_4k_over_1080p_same_grid_rounds": 4.4 / 1.0,
              "speedup_2_cores_4k_rounds": 7.0 / 4.0,
              "speedup_cpu_loop": 0.3 / 0.16}
    for key, value in expect.items():
        assert len(res[key]) == perf.SCALING_ROUNDS
        np.testing.assert_allclose(res[key], value, rtol=1e-12, err_msg=key)
    # the fastest rounds are the first ones (every timing doubles each round): the median
    # round's timing is 2^(rounds // 2) times the fastest
    assert res["speedup_2_cores_4k_fastest"] == pytest.approx(7.0 / 4.0)
    median_over_fastest = 2.0 ** (perf.SCALING_ROUNDS // 2)
    assert res["frame_4k_fastest_s"] * median_over_fastest == pytest.approx(res["frame_4k"]["total"])
    assert (res["frame_4k_1thread_fastest_s"] * median_over_fastest
            == pytest.approx(res["frame_4k_1thread"]["total"]))
    assert res["ratio_batch_frame_over_io_flat"] == pytest.approx(0.6 / 0.3)
    assert res["ratio_batch_frame_over_io"] == pytest.approx(2.0)
