"""Cold start of ``apply`` against the README's Python API, in interleaved pairs, each with a
fresh ``NUMBA_CACHE_DIR``: wall and CPU seconds, whether the DOF compile helper started, when
the main process reached the DOF and how long it waited there for the helper.

Run from the checkout after ``pip install .`` into a fresh virtual environment, with that
environment's interpreter (``apply`` then uses the installed copy, the API the checkout's
copy, as for a user in the checkout)::

    /tmp/v/bin/python benchmarks/cold_start.py --pairs 2
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# Runs one entry point in this interpreter and reports the helper's timeline on stdout.
_PROBE = r"""
import json, sys, time
t = time.perf_counter()
mode, root, out = sys.argv[1:4]
if mode == "api":
    sys.path.insert(0, root)         # python started in the checkout imports its copy
from ssaopost.frames import warmup
import ssaopost
seen = {"package": ssaopost.__file__}
start, before = warmup.start_background_compile, warmup.before_dof
def started():
    h = start()
    seen["helper"] = h is not None
    return h
def at_dof(h):
    t0 = time.perf_counter()
    seen["at_dof_s"] = t0 - t
    before(h)
    seen["waited_s"] = time.perf_counter() - t0
warmup.start_background_compile, warmup.before_dof = started, at_dof
sample = f"{root}/samples/fence.exr"
if mode == "api":
    from ssaopost.frames.pipeline import process_file
    from ssaopost.settings import OutputSettings, Settings
    process_file(sample, out, Settings(output=OutputSettings(overwrite=True)))
else:
    from ssaopost_cli.main import cli
    cli.main(["-q", "apply", sample, "-o", out, "--overwrite"], standalone_mode=False)
print(json.dumps(seen))
"""


def run(python: str, mode: str, work: Path, k: int) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(work / f"cache-{mode}-{k}"))
    env.pop("NUMBA_DISABLE_JIT", None)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    # cwd outside the checkout: the probe picks the copy itself
    proc = subprocess.run([python, "-c", _PROBE, mode, str(ROOT), str(work / "out.exr")],
                          cwd=work, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(proc.stderr[-2000:])
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    seen.update(wall_s=wall, cpu_s=(after.ru_utime - before.ru_utime)
                + (after.ru_stime - before.ru_stime))
    return seen


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--python", default=sys.executable)
    ap.add_argument("--pairs", type=int, default=2)
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="ssaopost-cold-"))
    print("| pair | entry point | copy | wall s | CPU s | helper | at DOF s | waited s |")
    print("|---|---|---|---|---|---|---|---|")
    for k in range(args.pairs):
        for mode in ("apply", "api"):
            r = run(args.python, mode, work, k)
            copy = "checkout" if Path(r["package"]).is_relative_to(ROOT) else "installed"
            print(f"| {k + 1} | {mode} | {copy} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | "
                  f"{r.get('helper')} | {r.get('at_dof_s', float('nan')):.1f} | "
                  f"{r.get('waited_s', float('nan')):.1f} |", flush=True)


if __name__ == "__main__":
    main()
