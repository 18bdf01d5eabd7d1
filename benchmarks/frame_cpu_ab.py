"""CPU time of whole frames through ``process_file`` (read, AO, DOF, write), this checkout
against another one (A/B), in interleaved rounds.

    python benchmarks/frame_cpu_ab.py --other ../ssaopost-base [--rounds 5] [EXR...]

Default frames: every ``*_pinhole.exr`` of ../shared/refscenes (when present) and
``samples/*.exr``. Each round runs one worker process per checkout, alternately (A, B, A, B
...); a worker imports that checkout's ``ssaopost`` (either package layout), processes every
frame once to warm up, then ``--repeats`` times with the default settings (GTAO + lens DOF,
``--overwrite`` into a temporary folder), timing each with ``time.process_time`` (CPU time of
all its threads: the steadiest figure on a shared machine). Per frame and checkout the fastest
run over all rounds is kept. Prints a markdown table of CPU ms per frame and the ratio A / B.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WORKER = r"""
import json, os, sys, tempfile, time
root, repeats, threads, files = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4:]
sys.path.insert(0, root)
import ssaopost
try:
    process_file = ssaopost.process_file
except AttributeError:   # the flat layout before the subpackages
    from ssaopost.pipeline import process_file
from ssaopost.settings import OutputSettings, Settings
try:
    from ssaopost._kernels._jit import threads as kernel_threads
except ImportError:
    kernel_threads = None
settings = Settings(output=OutputSettings(overwrite=True))
out = {}
with tempfile.TemporaryDirectory() as tmp:
    ctx = kernel_threads(threads) if kernel_threads else None
    if ctx is not None:
        ctx.__enter__()
    for f in files:
        dst = os.path.join(tmp, os.path.basename(f))
        process_file(f, dst, settings)          # warm up: compile or load the kernels
        best = float("inf")
        for _ in range(repeats):
            t = time.process_time()
            process_file(f, dst, settings)
            best = min(best, time.process_time() - t)
        out[os.path.basename(f)] = best
print(json.dumps(out))
"""


def run_worker(root: Path, repeats: int, threads: int, files) -> dict:
    env = dict(os.environ)
    env.pop("PYTHONPATH", None)
    r = subprocess.run([sys.executable, "-c", WORKER, str(root), str(repeats), str(threads),
                        *files], capture_output=True, text=True, cwd=str(root), env=env)
    if r.returncode != 0:
        raise SystemExit(f"worker in {root} failed:\n{r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def default_files() -> list[str]:
    files = []
    for up in (ROOT.parent, ROOT.parent.parent):
        ref = up / "shared" / "refscenes"
        if ref.is_dir():
            files = sorted(glob.glob(str(ref / "*_pinhole.exr")))
            break
    return files + sorted(glob.glob(str(ROOT / "samples" / "*.exr")))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*")
    ap.add_argument("--other", required=True, help="the other checkout (B)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1,
                    help="kernel threads per worker (1: the work alone, without pool waits)")
    args = ap.parse_args(argv)
    files = [os.path.abspath(f) for f in (args.files or default_files())]
    a_root, b_root = ROOT, Path(args.other).resolve()
    best = {"A": {}, "B": {}}
    for _ in range(args.rounds):
        for name, root in (("A", a_root), ("B", b_root)):
            for f, t in run_worker(root, args.repeats, args.threads, files).items():
                best[name][f] = min(best[name].get(f, float("inf")), t)
    print(f"A = {a_root}, B = {b_root}; {args.rounds} interleaved rounds x {args.repeats} "
          f"repeats, {args.threads} kernel thread(s); fastest CPU time per frame")
    print()
    print("| frame | A ms | B ms | A / B |")
    print("|---|---|---|---|")
    ta = tb = 0.0
    for f in sorted(best["A"]):
        a, b = best["A"][f], best["B"][f]
        ta, tb = ta + a, tb + b
        print(f"| {f} | {a * 1e3:.0f} | {b * 1e3:.0f} | {a / b:.3f} |")
    print(f"| all | {ta * 1e3:.0f} | {tb * 1e3:.0f} | {ta / tb:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
