"""Cold and warm runs of every entry point on the shipped sample (issue: one compile for every
entry point).

For each entry point E (``apply``, ``batch``, ``batch --isolate``, the README's Python API)
a fresh, empty ``NUMBA_CACHE_DIR``; E runs cold, then every entry point runs once more
(warm). Run it as a new user would, from the checkout after ``pip install .`` into a fresh
virtual environment, with that environment's interpreter::

    python -m venv /tmp/v && /tmp/v/bin/pip install . && /tmp/v/bin/python benchmarks/entry_points.py

The commands run in the checkout, so ``ssaopost`` (the installed copy) and ``python -c``
(which imports the checkout's copy) are the two copies a user has there. ``batch`` runs the
sample; ``batch --isolate`` runs two copies of it with ``-j 2`` (with one frame it starts no
worker process and is ``batch``), so its time is two frames in two fresh worker interpreters. ``--rounds`` repeats the whole set, interleaved; each cell is the fastest round.
Wall and CPU seconds (user + system of the command and every process it waited for: the
DOF helper, the batch workers), and whether the run wrote new kernels to the cache.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "samples" / "fence.exr"

API = ("from ssaopost.frames.pipeline import process_file; from ssaopost.settings import Settings, "
       "OutputSettings; process_file({src!r}, {out!r}, Settings(output=OutputSettings("
       "overwrite=True)))")


def commands(python: str, work: Path) -> dict[str, list[str]]:
    exe = str(Path(python).parent / "ssaopost")
    frames = work / "frames"
    return {
        "apply": [exe, "apply", str(SAMPLE), "-o", str(work / "apply.exr"), "--overwrite"],
        "batch": [exe, "-q", "batch", str(SAMPLE), "-o", str(work / "batch"), "--overwrite",
                  "-q"],
        "batch --isolate": [exe, "-q", "batch", str(frames), "-o", str(work / "isolate"),
                            "-j", "2", "--isolate", "--overwrite", "-q"],
        "API": [python, "-c", API.format(src=str(SAMPLE), out=str(work / "api.exr"))],
    }


def n_entries(cache: Path) -> int:
    return sum(f.endswith(".nbc") for _d, _s, files in os.walk(cache) for f in files)


def timed(cmd: list[str], env: dict) -> tuple[float, float, int]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"failed ({proc.returncode}): {' '.join(cmd)}\n{proc.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc.returncode


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--python", default=sys.executable,
                    help="interpreter of the environment ssaopost is installed in")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--only", nargs="*", help="first entry points to run (default: all)")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="ssaopost-entry-"))
    (work / "frames").mkdir()
    for k in (1, 2):
        shutil.copy(SAMPLE, work / "frames" / f"fence.{k:04d}.exr")
    cmds = commands(args.python, work)
    firsts = args.only or list(cmds)
    best: dict = {}
    try:
        for rnd in range(args.rounds):
            for first in firsts:
                cache = work / f"cache-{rnd}-{first.replace(' ', '')}"
                env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
                env.pop("NUMBA_DISABLE_JIT", None)
                for name in [first] + list(cmds):
                    n0 = n_entries(cache)
                    wall, cpu, _ = timed(cmds[name], env)
                    new = n_entries(cache) - n0
                    key = (first, name, "cold" if name == first and n0 == 0 else "warm")
                    prev = best.get(key)
                    if prev is None or wall < prev[0]:
                        best[key] = (wall, cpu, new)
                    print(f"round {rnd + 1} cache after {first:16s} {key[2]} {name:16s} "
                          f"{wall:6.2f} s wall {cpu:6.2f} s CPU {new:3d} new kernels",
                          file=sys.stderr, flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    warm = [v for (f, n, k), v in best.items() if n == "apply" and k == "warm"]
    warm_wall, warm_cpu = min(v[0] for v in warm), min(v[1] for v in warm)
    cold_wall, cold_cpu = best.get(("apply", "apply", "cold"), (float("nan"),) * 2)[:2]
    print(f"\npython: {args.python}; fastest of {args.rounds} rounds; warm apply "
          f"{warm_wall:.2f} s wall / {warm_cpu:.2f} s CPU, cold apply {cold_wall:.1f} s wall / "
          f"{cold_cpu:.1f} s CPU; ratios: wall, CPU against those\n")
    print("| first run (cold cache) | cold: wall / CPU (ratios), new kernels | then warm: "
          + " | ".join(cmds) + " |")
    print("|---|---|" + "---|" * len(cmds))
    for first in firsts:
        w, c, n = best[(first, first, "cold")]
        cells = []
        for name in cmds:
            ww, cc, nn = best[(first, name, "warm")]
            cells.append(f"{ww:.2f} / {cc:.2f} s ({ww / warm_wall:.2f}x, {cc / warm_cpu:.2f}x), "
                         f"{nn} new")
        print(f"| {first} | {w:.1f} / {c:.1f} s ({w / cold_wall:.2f}x, {c / cold_cpu:.2f}x), "
              f"{n} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
