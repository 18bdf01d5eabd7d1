"""Performance figures for ``ssaopost bench --perf`` (issue 9): a 1080p frame against the
I/O floor, start-up, scaling with resolution and cores, peak memory. Returns plain dicts; the
CLI prints them.

Frames: the ``fence`` reference scene (:mod:`ssaopost.measure.scenes`) rendered at 1920x1080 with few
rays (colour quality is irrelevant here, geometry is exact), written as a ZIP EXR with 10 float
channels (R,G,B,A, Z, N.X/Y/Z and two pass-through channels); 4K is the same scene rendered at
3840x2160 (a 1080p frame pixel-repeated 2x compresses better than a real 4K render: its depth
and normals come in 2x2 blocks), 8K (optional, for the memory figure only) is the 4K frame
pixel-repeated 2x. The colour carries a path tracer's sample noise (:func:`render_noise`,
added per pixel at each size): the renderer's flat shading alone gives a frame that compresses
to 0.095 of its raw size, where the Cycles renders of ``../shared/refscenes`` compress to
0.30-0.35 and the noisy frame to 0.34, so its I/O floor would be one no real render has (the
flat frame is kept beside it, and its floor reported too). Timings in a batch share the
start-up, so "per frame" is measured warm, in process, median of interleaved rounds (at least
``SCALING_ROUNDS`` for the 1080p and 4K comparisons, whose ratios are taken within each round
and then the median; ``repeats`` for the rest; beside the second core's median, the ratio
of its two configurations' fastest rounds, :func:`fastest_ratio`). Every timed write creates its
output file (the previous round's is deleted first, untimed), as a batch over a sequence does.
Start-up and memory are measured in fresh subprocesses.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ..io.exr import read_exr, write_channels, write_exr

PERF_SCENE = "fence"

#: Relative standard deviation of the sample noise put on the perf frames' colour (a
#: moderately sampled, undenoised path-traced frame).
RENDER_NOISE = 0.03

#: Rounds of the 1080p and 4K sections at least: their figures are ratios of two timings on a
#: VM whose speed drifts by tens of percent, and a median of 3 moved them by 0.1-0.2. With 5,
#: seven runs (2026-12-13) still gave medians of 1.62-1.95 for the second core's speed-up: the
#: rounds fell into quiet ones (1.86-1.88 in one run) and disturbed ones (1.48, 1.59), up to
#: two of five disturbed. The median of 9 holds until five rounds are disturbed.
SCALING_ROUNDS = 9

#: Version of the perf frames; a frames folder made by another version is made again.
FRAMES_VERSION = 3


def render_noise(values: np.ndarray, seed: int) -> np.ndarray:
    """``values`` times (1 + RENDER_NOISE * n), n standard normal per element, from a fixed seed
    (float32)."""
    n = np.random.default_rng(seed).standard_normal(values.shape, dtype=np.float32)
    return (values * (1.0 + np.float32(RENDER_NOISE) * n)).astype(np.float32)


def make_frames(folder, *, with_8k: bool = False) -> dict:
    """Write the perf frames into ``folder`` (reused when present and of this version);
    {name: path}. "1080p_flat" is the 1080p frame without the sample noise."""
    from . import scenes

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"1080p": folder / "perf_1080p.exr", "4k": folder / "perf_4k.exr",
             "64px": folder / "perf_64px.exr", "360p": folder / "perf_360p.exr",
             "1080p_flat": folder / "perf_1080p_flat.exr"}
    if with_8k:
        paths["8k"] = folder / "perf_8k.exr"
    stamp = folder / "frames.json"
    try:
        same = json.loads(stamp.read_text()).get("version") == FRAMES_VERSION
    except (OSError, ValueError, AttributeError):
        same = False
    if same and all(p.exists() for p in paths.values()):
        return paths
    def render(w, h):
        r = scenes.render_scene(PERF_SCENE, w, h, ao_rays=1, dof_rays=1, aa_rays=1,
                                measure_noise=False)
        depth = np.where(np.isfinite(r.depth_view), r.depth_view, scenes.SKY_DEPTH_VALUE)
        channels = {"R": r.colour_pinhole[..., 0], "G": r.colour_pinhole[..., 1],
                    "B": r.colour_pinhole[..., 2], "A": np.ones_like(depth), "Z": depth,
                    "N.X": r.normal_view[..., 0], "N.Y": r.normal_view[..., 1],
                    "N.Z": r.normal_view[..., 2], "mask.R": r.ao, "mask.G": r.ao * 0.5}
        cam = r.camera
        attrs = {"pinholeFocalLength": float(cam.focal_length_mm),
                 "sensorOverallDimensions": (float(cam.sensor_width_mm),
                                             float(cam.sensor_width_mm * h / w)),
                 "aperture": float(r.spec.fstop), "focus": float(r.focus_distance)}
        return channels, attrs

    def write(path, channels, attrs, seed, factor=1, noise=True):
        ch = {k: (np.repeat(np.repeat(v, factor, 0), factor, 1) if factor > 1 else v)
              for k, v in channels.items()}
        if noise:
            for i, k in enumerate("RGB"):
                ch[k] = render_noise(ch[k], 10 * seed + i)
        write_channels(path, ch, attributes=attrs, overwrite=True)
        return ch

    base, attrs = render(1920, 1080)
    noisy = write(paths["1080p"], base, attrs, 1)
    write(paths["1080p_flat"], base, attrs, 1, noise=False)
    base_4k, attrs_4k = render(3840, 2160)
    write(paths["4k"], base_4k, attrs_4k, 2)
    if with_8k:
        write(paths["8k"], base_4k, attrs_4k, 4, factor=2)
    del base_4k
    # a 64x64 crop around the image centre for the start-up figures
    crop = {k: v[508:572, 928:992] for k, v in noisy.items()}
    write_channels(paths["64px"], crop, attributes=attrs, overwrite=True)
    # every third pixel: a 640x360 frame for the small-frame batch figure
    small = {k: np.ascontiguousarray(v[1::3, 1::3]) for k, v in noisy.items()}
    write_channels(paths["360p"], small, attributes=attrs, overwrite=True)
    stamp.write_text(json.dumps({"version": FRAMES_VERSION}))
    return paths


def _rounds(measures: dict, rounds: int) -> dict:
    """Call every measurement once per round, in turn, so that the figures compared with each
    other share the machine's state (this VM's speed drifts by tens of percent within
    minutes); returns each measurement's list of results."""
    out = {k: [] for k in measures}
    for _ in range(max(1, rounds)):
        for k, fn in measures.items():
            out[k].append(fn())
    return out


def fastest_ratio(num: list, den: list, key) -> float:
    """The fastest of ``num`` over the fastest of ``den`` (by ``key``), whichever rounds they
    fell in: the one ratio of the perf section not taken within a round."""
    return min(key(x) for x in num) / min(key(x) for x in den)


def _median_by(results: list, key):
    return sorted(results, key=key)[len(results) // 2]


def io_runner(path, out_dir, *, fresh: bool = True):
    """A callable timing one OpenImageIO read + write of ``path`` (all parts, same channels
    and compression); warmed up once. ``fresh``: the write creates its file (else it replaces
    the previous call's)."""
    out = Path(out_dir) / ("io_floor.exr" if fresh else "io_floor_over.exr")

    def run():
        if fresh:
            _remove(out)
        t = time.perf_counter()
        image = read_exr(path)
        write_exr(out, image.parts, overwrite=True)
        return time.perf_counter() - t
    run()
    return run


def frame_runner(path, out_dir, settings, threads=None):
    """A callable returning the timings of one warm ``process_file`` of ``path`` (start-up
    shared, as in a batch); warmed up once (JIT cache load, first touch).

    ``threads``: run the kernels and OpenImageIO's EXR coding on that many threads (the
    "one core" figure limits both)."""
    from .._kernels._jit import threads as use_threads
    from ..frames.batch import machine_cores
    from ..frames.pipeline import process_file
    from ..io.exr import get_io_threads, set_io_threads

    out = Path(out_dir) / ("frame_" + Path(path).name)
    settings = _overwriting(settings)

    def run():
        io_before = get_io_threads()
        if threads is not None:
            set_io_threads(threads)
        try:
            _remove(out)
            with use_threads(threads):
                before = os.times()
                timings = process_file(path, out, settings).timings
                after = os.times()
            res = {k: float(v) for k, v in timings.items()}
            # CPU seconds of the whole process (kernel, OpenEXR and Python threads)
            res["cpu"] = (after.user - before.user) + (after.system - before.system)
            return res
        finally:
            if threads is not None:
                set_io_threads(io_before if io_before > 0 else machine_cores())
    run()
    return run


#: Rows and sines per row of the compute-bound reference loop (about 0.3 s on one thread here).
SPIN_ROWS, SPIN_ITER = 64, 500_000


def cpu_runner(threads=None):
    """A callable timing :func:`ssaopost._kernels.calibrate.spin_rows` (compute only, no
    memory traffic) on ``threads`` kernel threads; warmed up once (compiles on first use)."""
    from .._kernels._jit import threads as use_threads
    from .._kernels.calibrate import spin_rows

    out = np.empty(SPIN_ROWS)

    def run():
        with use_threads(threads):
            t = time.perf_counter()
            spin_rows(out, SPIN_ITER)
            return time.perf_counter() - t
    spin_rows(out, 10)
    return run


def _remove(path) -> None:
    """Delete a previous round's output before the timed run: every timed write creates its
    file, as a batch over a sequence does. (A rename over an existing output makes ext4 write
    the new file back at once, in the renaming thread: 0.06-0.11 s for a 3840x2160 frame.)"""
    with contextlib.suppress(FileNotFoundError):
        os.unlink(path)


def _overwriting(settings):
    import dataclasses

    return dataclasses.replace(settings, output=dataclasses.replace(settings.output, overwrite=True))


def _cli() -> list:
    exe = shutil.which("ssaopost")
    return [exe] if exe else [sys.executable, "-m", "ssaopost_cli.main"]


def _run_timed(args, env=None) -> tuple[float, subprocess.CompletedProcess]:
    t = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True, env=env)
    return time.perf_counter() - t, proc


#: The start-up runs focus nearer than the 64x64 crop (centre autofocus would leave it sharp,
#: and the DOF kernels would not even be loaded), so they load or compile every kernel.
STARTUP_FOCUS = "1.0"


def startup(paths, out_dir, repeats=3) -> dict:
    """``--help``, a warm run on 64x64, and a cold run with an empty numba cache (seconds);
    both runs use AO and a visible DOF."""
    out = str(Path(out_dir) / "startup_out.exr")
    help_t = statistics.median(_run_timed(_cli() + ["--help"])[0] for _ in range(repeats))
    apply = _cli() + ["apply", str(paths["64px"]), "-o", out, "--overwrite", "--focus-distance",
                      STARTUP_FOCUS]
    _run_timed(apply)  # make sure the normal cache is warm
    warm = []
    for _ in range(repeats):
        _remove(out)
        t, proc = _run_timed(apply)
        if proc.returncode != 0:
            raise RuntimeError(f"bug: warm run failed: {proc.stderr.strip()}")
        warm.append(t)
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        _remove(out)
        cold, proc = _run_timed(apply, env)
        if proc.returncode != 0:
            raise RuntimeError(f"bug: cold run failed: {proc.stderr.strip()}")
        said = "compiling numba kernels" in proc.stderr
    return {"help_s": help_t, "warm_64px_s": statistics.median(warm), "cold_64px_s": cold,
            "cold_run_says_compiling": said}


# The peak is read from /proc/self/status (VmHWM: this process's own address space). Linux's
# ru_maxrss is not usable here: exec records the forking parent's resident size into it, so a
# child of the bench (which holds the 4K frames) reported ~1.7 GiB for a 0.56 GiB run.
_PEAK_SCRIPT = r"""
import json, resource, sys
from ..frames.pipeline import process_file
from ..settings import Settings, OutputSettings
r = process_file(sys.argv[1], sys.argv[2], Settings(output=OutputSettings(overwrite=True)))
peak_kb = None
try:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmHWM:"):
                peak_kb = int(line.split()[1])
except OSError:
    pass
if peak_kb is None:   # not Linux: ru_maxrss (kB on Linux, bytes on macOS)
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    if sys.platform == "darwin":
        peak_kb //= 1024
print(json.dumps({"maxrss_kb": peak_kb, "total_s": r.timings["total"]}))
"""


def peak_memory(path, out_dir) -> dict:
    """Peak resident memory (GiB) of a fresh process running ``process_file`` on ``path``."""
    out = str(Path(out_dir) / ("peak_" + Path(path).name))
    _remove(out)
    proc = subprocess.run([sys.executable, "-c", _PEAK_SCRIPT, str(path), out],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"bug: peak-memory run failed: {proc.stderr.strip()[-500:]}")
    data = json.loads(proc.stdout.strip().splitlines()[-1])
    return {"peak_gib": data["maxrss_kb"] / 2**20, "total_s": data["total_s"]}


def batch_runner(path, out_dir, settings, n_frames: int, jobs_n: int,
                 threads: int | None = None, *, fresh: bool = True):
    """A callable timing ``n_frames`` copies of ``path`` through
    :func:`ssaopost.frames.batch.process_frames` with ``jobs_n`` parallel frames (kernel threads shared
    as ``ssaopost batch`` shares them, or ``threads`` per frame as ``--threads``); warmed up
    once (kernels loaded, pages touched). Each call returns per-frame and per-second figures
    and ``cores_used``: CPU time over wall time (the frame workers are threads of this
    process, so the process CPU time counts them all). ``fresh``: each call's frames create
    their outputs (else they replace the previous call's, as a re-run with --overwrite)."""
    from ..frames.batch import FrameJob, plan_workers, process_frames

    folder = Path(out_dir) / f"batch_{Path(path).stem}{'' if fresh else '_over'}"
    folder.mkdir(parents=True, exist_ok=True)
    settings = _overwriting(settings)
    jobs = [FrameJob(str(path), str(folder / f"f{k:03d}.exr"), k) for k in range(n_frames)]
    n, per_job = plan_workers(n_frames, jobs_n, threads)

    def run():
        for job in jobs if fresh else ():
            _remove(job.output)
        t = time.perf_counter()
        cpu = time.process_time()
        results = list(process_frames(jobs, settings, jobs_n=n, threads_per_job=per_job))
        dt = time.perf_counter() - t
        cpu = time.process_time() - cpu
        failed = [r for r in results if r.error is not None]
        if failed:
            raise RuntimeError(f"bug: batch perf frame failed: {failed[0].error}")
        return {"per_frame_s": dt / n_frames, "frames_per_s": n_frames / dt, "jobs": n,
                "threads_per_job": per_job, "cores_used": cpu / dt}
    # warm-up: kernels loaded, pages touched; writing over outputs needs them all there first
    list(process_frames(jobs[:1] if fresh else jobs, settings))
    return run


def run_perf(folder, *, repeats: int = 3, with_8k: bool = False, progress=None) -> dict:
    """Every figure of the perf section, measured side by side in one run."""
    import dataclasses

    from ..ao.gtao import grid_divisor
    from ..settings import Settings

    def step(text):
        if progress:
            progress(text)

    folder = Path(folder)
    paths = make_frames(folder / "frames", with_8k=with_8k)
    step("frames")
    settings = Settings()
    res = {"frames": {k: str(v) for k, v in paths.items()}}
    from ..frames.batch import machine_cores

    def total(t):
        return t["total"]

    def fps(b):
        return b["frames_per_s"]

    def batch(path, n_frames, jobs_n, threads=None, fresh=True):
        return batch_runner(path, folder, settings, n_frames, jobs_n, threads, fresh=fresh)

    def per_frame(b):
        return b["per_frame_s"]

    def ratios(r, num, den, key_num=total, key_den=total):
        # taken within each round (the two timings seconds apart); callers take the median
        return sorted(key_num(a) / key_den(b) for a, b in zip(r[num], r[den]))

    # each comparison is measured in interleaved rounds (see _rounds)
    frame_1080p = frame_runner(paths["1080p"], folder, settings)
    cores = machine_cores()
    r = _rounds({"io": io_runner(paths["1080p"], folder), "frame": frame_1080p,
                 "batch": batch(paths["1080p"], 4, cores),
                 "io_over": io_runner(paths["1080p"], folder, fresh=False),
                 "batch_over": batch(paths["1080p"], 4, cores, fresh=False),
                 "io_flat": io_runner(paths["1080p_flat"], folder),
                 "batch_flat": batch(paths["1080p_flat"], 4, cores)},
                max(repeats, SCALING_ROUNDS))
    res["io_1080p_s"] = statistics.median(r["io"])
    res["frame_1080p"] = _median_by(r["frame"], total)
    res["ratio_frame_over_io_rounds"] = ratios(r, "frame", "io", key_den=float)
    res["ratio_frame_over_io"] = statistics.median(res["ratio_frame_over_io_rounds"])
    res["batch_1080p"] = _median_by(r["batch"], per_frame)
    res["ratio_batch_frame_over_io_rounds"] = ratios(r, "batch", "io", per_frame, float)
    res["ratio_batch_frame_over_io"] = statistics.median(res["ratio_batch_frame_over_io_rounds"])
    res["io_1080p_over_s"] = statistics.median(r["io_over"])
    res["batch_1080p_over"] = _median_by(r["batch_over"], per_frame)
    res["ratio_batch_frame_over_io_over_rounds"] = ratios(r, "batch_over", "io_over",
                                                          per_frame, float)
    res["ratio_batch_frame_over_io_over"] = statistics.median(
        res["ratio_batch_frame_over_io_over_rounds"])
    res["io_1080p_flat_s"] = statistics.median(r["io_flat"])
    res["batch_1080p_flat"] = _median_by(r["batch_flat"], per_frame)
    res["ratio_batch_frame_over_io_flat"] = statistics.median(
        ratios(r, "batch_flat", "io_flat", per_frame, float))
    res["file_mb"] = {k: os.path.getsize(paths[k]) / 1e6 for k in ("1080p", "1080p_flat")}
    step("1080p frame and batch against the I/O floor")
    r = _rounds({"1": batch(paths["360p"], 8, 1), "n": batch(paths["360p"], 8, machine_cores()),
                 "1x1": batch(paths["360p"], 8, 1, threads=1)}, repeats)
    res["batch_360p_1"] = _median_by(r["1"], fps)
    res["batch_360p_n"] = _median_by(r["n"], fps)
    res["batch_360p_1x1"] = _median_by(r["1x1"], fps)
    res["batch_360p_speedup"] = (res["batch_360p_n"]["frames_per_s"]
                                 / res["batch_360p_1"]["frames_per_s"])
    res["batch_360p_speedup_1x1"] = (res["batch_360p_n"]["frames_per_s"]
                                     / res["batch_360p_1x1"]["frames_per_s"])
    step("small-frame batch")
    # GTAO's grid is coarser at 4K than at 1080p by default (less AO work per pixel, see
    # gtao.UHD_GRID_MIN_PIXELS); the same-work ratio holds the 4K frame to the 1080p grid
    grid_1080p = grid_divisor(settings.ao.quality, 1080, 1920)
    same_grid = dataclasses.replace(settings, ao=dataclasses.replace(settings.ao, grid=grid_1080p))
    r = _rounds({"1080p": frame_1080p,
                 "4k": frame_runner(paths["4k"], folder, settings),
                 "4k_1": frame_runner(paths["4k"], folder, settings, threads=1),
                 "4k_grid": frame_runner(paths["4k"], folder, same_grid),
                 "cpu_1": cpu_runner(1), "cpu": cpu_runner()},
                max(repeats, SCALING_ROUNDS))
    res["frame_1080p_scaling"] = _median_by(r["1080p"], total)
    res["frame_4k"] = _median_by(r["4k"], total)
    res["frame_4k_1thread"] = _median_by(r["4k_1"], total)
    res["frame_4k_same_grid"] = _median_by(r["4k_grid"], total)
    res["ao_grid"] = {"1080p": grid_1080p, "4k": grid_divisor(settings.ao.quality, 2160, 3840)}
    res["ratio_4k_over_1080p_rounds"] = ratios(r, "4k", "1080p")
    res["ratio_4k_over_1080p"] = statistics.median(res["ratio_4k_over_1080p_rounds"])
    res["ratio_4k_over_1080p_same_grid_rounds"] = ratios(r, "4k_grid", "1080p")
    res["ratio_4k_over_1080p_same_grid"] = statistics.median(res["ratio_4k_over_1080p_same_grid_rounds"])
    res["speedup_2_cores_4k_rounds"] = ratios(r, "4k_1", "4k")
    res["speedup_2_cores_4k"] = statistics.median(res["speedup_2_cores_4k_rounds"])
    # the fastest round of each (interference only ever adds time): what the second core gives
    # when neither timing was disturbed; reported beside the median, not instead of it
    res["frame_4k_fastest_s"] = min(total(x) for x in r["4k"])
    res["frame_4k_1thread_fastest_s"] = min(total(x) for x in r["4k_1"])
    res["speedup_2_cores_4k_fastest"] = fastest_ratio(r["4k_1"], r["4k"], total)
    res["frame_4k_threads"] = cores
    # the machine itself, in the same rounds: the compute-only loop on one and all threads
    res["speedup_cpu_loop"] = ratios(r, "cpu_1", "cpu", float, float)
    step("4K frame on 1 and all threads, 1080p beside it")
    res["startup"] = startup(paths, folder, repeats)
    step("start-up")
    res["peak_1080p"] = peak_memory(paths["1080p"], folder)
    if with_8k:
        res["peak_8k"] = peak_memory(paths["8k"], folder)
    step("memory")
    return res


def _busy(t: dict) -> str:
    if "cpu" not in t:
        return ""
    return f"{t['cpu'] / t['total']:.2f} cores busy, CPU {t['cpu']:.2f} s"


def _rounds_text(values) -> str:
    return f"median of {len(values)} rounds (per round {_span(values)})" if values else ""


def _fastest_text(res: dict) -> str:
    if "speedup_2_cores_4k_fastest" not in res:
        return ""
    return (f"; fastest rounds {res['frame_4k_1thread_fastest_s']:.3f} s on 1 thread, "
            f"{res['frame_4k_fastest_s']:.3f} s on {res.get('frame_4k_threads', 2)}: "
            f"{res['speedup_2_cores_4k_fastest']:.2f}x")


def _span(values) -> str:
    if not values:
        return "(not measured)"
    lo, hi = min(values), max(values)
    return f"{lo:.2f}x" if round(lo, 2) == round(hi, 2) else f"{lo:.2f}-{hi:.2f}x"


def perf_markdown(res: dict) -> str:
    f = res["frame_1080p"]
    b = res["batch_1080p"]
    bn = res["batch_360p_n"]
    s1 = res["batch_360p_1"]
    g = res["ao_grid"]
    rows = [
        ("1080p frame through apply (default AO + DOF), warm, per frame", f"{f['total']:.3f} s",
         f"read {f.get('read', 0):.3f} / AO {f.get('ao', 0):.3f} / DOF {f.get('dof', 0):.3f} / write {f.get('write', 0):.3f} s"),
        ("OpenImageIO read + write of the same file", f"{res['io_1080p_s']:.3f} s", ""),
        ("ratio frame / I/O, one frame at a time", f"{res['ratio_frame_over_io']:.2f}",
         _rounds_text(res.get("ratio_frame_over_io_rounds"))),
        ("1080p frame in a batch of 4 (default jobs), per frame", f"{b['per_frame_s']:.3f} s",
         f"{b['jobs']} jobs x {b['threads_per_job']} kernel threads"),
        ("ratio batch frame / I/O (target <= 2)", f"{res['ratio_batch_frame_over_io']:.2f}",
         f"frame with sample noise, {res['file_mb']['1080p']:.1f} MB; "
         + _rounds_text(res.get("ratio_batch_frame_over_io_rounds"))),
        ("the same, each write replacing the last round's file (a re-run with `--overwrite`): "
         "I/O, batch frame",
         f"{res['io_1080p_over_s']:.3f} s, {res['batch_1080p_over']['per_frame_s']:.3f} s",
         f"ratio {res['ratio_batch_frame_over_io_over']:.2f}; "
         + _rounds_text(res.get("ratio_batch_frame_over_io_over_rounds"))),
        ("the same without the sample noise (flat shading): I/O, batch frame",
         f"{res['io_1080p_flat_s']:.3f} s, {res['batch_1080p_flat']['per_frame_s']:.3f} s",
         f"ratio {res['ratio_batch_frame_over_io_flat']:.2f}; {res['file_mb']['1080p_flat']:.1f} MB, "
         f"{res['file_mb']['1080p'] / res['file_mb']['1080p_flat']:.1f}x smaller than the noisy frame"),
        ("8 frames of 640x360, 1 job", f"{res['batch_360p_1']['frames_per_s']:.2f} frames/s",
         f"{res['batch_360p_1']['jobs']} job x {res['batch_360p_1']['threads_per_job']} kernel threads"),
        (f"8 frames of 640x360, {bn['jobs']} jobs", f"{bn['frames_per_s']:.2f} frames/s",
         f"{bn['jobs']} jobs x {bn['threads_per_job']} kernel threads"),
        ("batch speed-up of parallel frames (target >= 1.7)", f"{res['batch_360p_speedup']:.2f}",
         f"1 job keeps {s1['cores_used']:.2f} cores busy, {bn['jobs']} jobs {bn['cores_used']:.2f}; "
         f"CPU per frame {s1['cores_used'] * s1['per_frame_s']:.3f} s and "
         f"{bn['cores_used'] * bn['per_frame_s']:.3f} s"),
        ("8 frames of 640x360, 1 job on 1 thread (`ssaopost --threads 1 batch -j 1`)",
         f"{res['batch_360p_1x1']['frames_per_s']:.2f} frames/s", ""),
        (f"speed-up of {bn['jobs']} parallel frames over 1 one-thread job",
         f"{res['batch_360p_speedup_1x1']:.2f}", ""),
        ("4K frame (the scene rendered at 3840x2160), warm", f"{res['frame_4k']['total']:.3f} s",
         _busy(res["frame_4k"])),
        (f"ratio 4K / 1080p, default settings (AO grid {g['4k']} at 4K, {g['1080p']} at 1080p)",
         f"{res['ratio_4k_over_1080p']:.2f}",
         f"1080p in the same rounds: {res['frame_1080p_scaling']['total']:.3f} s; "
         + _rounds_text(res.get("ratio_4k_over_1080p_rounds"))),
        (f"4K frame with the 1080p AO grid (`--ao-grid {g['1080p']}`), warm",
         f"{res['frame_4k_same_grid']['total']:.3f} s", ""),
        ("ratio 4K / 1080p at the same work per pixel (target 3.6-4.4)",
         f"{res['ratio_4k_over_1080p_same_grid']:.2f}",
         _rounds_text(res.get("ratio_4k_over_1080p_same_grid_rounds"))),
        ("4K frame on 1 thread (kernels and EXR coding)", f"{res['frame_4k_1thread']['total']:.3f} s",
         _busy(res["frame_4k_1thread"])),
        ("speed-up of the 2nd core on 4K (target >= 1.7)", f"{res['speedup_2_cores_4k']:.2f}",
         _rounds_text(res.get("speedup_2_cores_4k_rounds")) + _fastest_text(res)
         + "; the machine in the same rounds: a compute-only loop gained "
         + _span(res.get("speedup_cpu_loop")) + " from its 2nd core"),
        ("`ssaopost --help` (target <= 0.3 s)", f"{res['startup']['help_s']:.3f} s", ""),
        ("warm run, 64x64, AO + DOF (target <= 1.5 s)", f"{res['startup']['warm_64px_s']:.3f} s", ""),
        ("cold run, 64x64, AO + DOF, empty numba cache (target <= 15 s)", f"{res['startup']['cold_64px_s']:.2f} s",
         "says it is compiling: " + ("yes" if res["startup"]["cold_run_says_compiling"] else "no")),
        ("peak memory, 1080p (target <= 1 GiB)", f"{res['peak_1080p']['peak_gib']:.2f} GiB", ""),
    ]
    if "peak_8k" in res:
        rows.append(("peak memory, 8K 7680x4320 (target <= 4 GiB)",
                     f"{res['peak_8k']['peak_gib']:.2f} GiB",
                     f"the 4K frame pixel-repeated 2x; frame {res['peak_8k']['total_s']:.1f} s"))
    lines = ["| figure | value | detail |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    return "\n".join(lines)
