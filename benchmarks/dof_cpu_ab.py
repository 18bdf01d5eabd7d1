"""CPU time of the lens DOF per frame, this checkout against another one (A/B).

    python benchmarks/dof_cpu_ab.py --other ../ssaopost-base [--rounds 3] [SCENE_DIR]

Each round runs one worker process per checkout, alternately (A, B, A, B ...); a worker reads
every scene of SCENE_DIR (default ../shared/refscenes) with ``ssaopost.measure.bench.load_scene``, runs
the lens DOF at its defaults with the scene's lens (f-stop, focus and the JSON's blades and
rotation, as the bench runs it) once to warm up, then
times ``repeats`` runs with ``time.process_time`` (CPU time of all threads, less sensitive to a
shared machine than wall time). Per scene and checkout the fastest run of all rounds is kept.
Workers run on one kernel thread by default (``--threads``): the CPU time is then the work
alone, without the pool's waits, the steadiest figure on a shared machine. Prints a markdown
table: CPU ms per frame, A / B. Only the library is timed (no I/O).
"""

from __future__ import annotations

import sys

from _common import ab_fastest, ab_parser, parse_ab, print_ab_table

WORKER = r"""
import json, sys, time
from ssaopost.measure import bench
from ssaopost.dof.optics import coc_px
from ssaopost.dof.lens import apply_lens_dof
from ssaopost.settings import DOFSettings
folder, repeats = sys.argv[1], int(sys.argv[2])
out = {}
for name in bench.find_scenes(folder):
    sc = bench.load_scene(folder, name)
    coc = coc_px(sc.depth_view, bench._lens(sc))
    lens = json.load(open(f"{folder}/{name}.json")).get("dof", {})
    blades = int(lens.get("aperture_blades") or 0)
    s = DOFSettings(method="lens", fstop=sc.fstop, focus_distance=sc.focus_distance,
                    max_coc_px=bench._bench_max_coc(sc), blades=blades if blades >= 3 else 0,
                    blade_rotation_deg=float(lens.get("aperture_rotation_deg") or 0.0))
    apply_lens_dof(sc.color, sc.depth_view, coc, s)
    best = float("inf")
    for _ in range(repeats):
        t = time.process_time()
        apply_lens_dof(sc.color, sc.depth_view, coc, s)
        best = min(best, time.process_time() - t)
    out[name] = best
print(json.dumps(out))
"""


def main(argv=None) -> int:
    args = parse_ab(ab_parser(__doc__), argv)
    sides, best = ab_fastest(WORKER, args.other, args.rounds, (args.scene_dir, args.repeats),
                             args.threads)
    print(f"A = {sides['A']}, B = {sides['B']}; fastest of {args.rounds} rounds x "
          f"{args.repeats} runs, CPU time per frame, {args.threads} kernel thread(s)\n")
    print_ab_table(best, "scene", total="all scenes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
