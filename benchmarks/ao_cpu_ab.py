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

import sys

from _common import ab_fastest, ab_parser, parse_ab, print_ab_table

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
    args = parse_ab(ab_parser(__doc__, rounds=5), argv)
    sides, best = ab_fastest(WORKER, args.other, args.rounds, (args.scene_dir, args.repeats),
                             args.threads)
    print(f"A = {sides['A']}, B = {sides['B']}; default AO, fastest of {args.rounds} rounds x "
          f"{args.repeats} runs, CPU ms per scene, {args.threads} kernel thread(s)\n")
    print_ab_table(best, "scene", total="all scenes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
