"""CPU time of the default AO (``compute_gtao``, default settings) per scene, this checkout
against another one (A/B), each in worker processes of its own.

    python benchmarks/ao_cpu_ab.py --other ../ssaopost-base [--rounds 5] [--threads 1] [SCENE_DIR]

Each round runs one worker process per checkout, alternately (A, B, B, A, A, B ...); a worker
imports that checkout's ``ssaopost`` (either package layout), reads every scene of SCENE_DIR
(default ``../shared/refscenes``) with ``bench.load_scene``, runs the default AO once per scene
to warm up, then ``--repeats`` times, timing each with ``time.process_time`` (CPU time of all
its threads). Per scene and checkout the fastest run over all rounds is kept. Workers run on
one kernel thread by default: the CPU time is then the work alone (two packages timed in one
process, as ``ao_accuracy.py --base`` does, read up to 1.2x apart on two threads for identical
code on a shared 2-core machine). Prints a markdown table: CPU ms per scene, A / B, and the
ratio of the totals.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from _common import default_refscenes, run_worker

WORKER = r"""
import json, sys, time
try:                              # the subpackage layout, else the flat one before it
    from ssaopost.measure import bench
    from ssaopost.ao.gtao import compute_gtao
except ImportError:
    from ssaopost import bench
    from ssaopost.gtao import compute_gtao
from ssaopost.settings import AOSettings
folder, repeats = sys.argv[1], int(sys.argv[2])
scenes = [bench.load_scene(folder, n) for n in bench.find_scenes(folder)]
def run(sc):
    compute_gtao(sc.depth_view, sc.normal_view, sc.camera, AOSettings(radius=sc.ao_radius),
                 sc.ao_radius)
out = {}
for sc in scenes:
    run(sc)
for _ in range(repeats):
    for sc in scenes:
        t = time.process_time()
        run(sc)
        out[sc.name] = min(out.get(sc.name, float("inf")), time.process_time() - t)
print(json.dumps(out))
"""


def main(argv=None) -> int:
    here = Path(__file__).resolve().parent.parent
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene_dir", nargs="?", default=str(default_refscenes()))
    ap.add_argument("--other", required=True, help="the other checkout (B)")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1,
                    help="kernel threads of the workers (1: the CPU time is the work alone)")
    args = ap.parse_args(argv)
    if not Path(args.scene_dir).is_dir():
        ap.error(f"no scene folder {args.scene_dir}: give SCENE_DIR")
    sides = {"A": here, "B": Path(args.other).resolve()}
    best: dict[str, dict] = {"A": {}, "B": {}}
    for r in range(args.rounds):
        for side in (("A", "B") if r % 2 == 0 else ("B", "A")):
            got = run_worker(sides[side], WORKER, (args.scene_dir, args.repeats), args.threads)
            for name, t in got.items():
                best[side][name] = min(best[side].get(name, float("inf")), t)
    print(f"A = {sides['A']}, B = {sides['B']}; default AO, fastest of {args.rounds} rounds x "
          f"{args.repeats} runs, CPU ms per scene, {args.threads} kernel thread(s)\n")
    print("| scene | A ms | B ms | A / B |")
    print("|---|---|---|---|")
    ta = tb = 0.0
    for name in best["A"]:
        a = best["A"][name] * 1e3
        b = best["B"].get(name, float("nan")) * 1e3
        ta += a
        tb += b
        print(f"| {name} | {a:.1f} | {b:.1f} | {a / b:.3f} |")
    print(f"| all scenes | {ta:.1f} | {tb:.1f} | {ta / tb:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
