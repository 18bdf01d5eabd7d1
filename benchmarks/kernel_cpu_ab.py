"""CPU time of the largest kernels per frame, this checkout against another one (A/B).

    python benchmarks/kernel_cpu_ab.py --other ../ssaopost-base [--rounds 3] [SCENE_DIR]

Kernels: GTAO's sample pass (``ssaopost._kernels.gtao.gtao_main``, the default AO, without and
with the confidence) and the lens DOF's ``downsample_level`` (all levels of a frame) and
``composite_full``. Each round runs one worker process per checkout, alternately (A, B, A,
B ...); a worker reads every scene of SCENE_DIR (default ``../shared/refscenes``) with
``bench.load_scene``, wraps those kernel launchers to add up their CPU time
(``time.process_time``), runs the default AO (``compute_gtao``) and the lens DOF with the
scene's lens (as ``ssaopost bench`` runs them) once to warm up, then ``repeats`` times. Per
scene, kernel and checkout the fastest run of all rounds is kept. Workers run on one kernel
thread by default (``--threads``): the CPU time is then the work alone. Prints a markdown
table: CPU ms per frame, A / B.
"""

from __future__ import annotations

import sys

from _common import ab_fastest, ab_parser, parse_ab

WORKER = r"""
import json, sys, time
try:                              # the subpackage layout, else the flat one before it
    from ssaopost.measure import bench
    from ssaopost.ao.gtao import compute_gtao
except ImportError:
    from ssaopost import bench
    from ssaopost.gtao import compute_gtao
import ssaopost._kernels.gtao as kg
import ssaopost._kernels.dof_lens as kd
from ssaopost.settings import AOSettings
folder, repeats = sys.argv[1], int(sys.argv[2])
spent = {}
def timed(mod, name, key_of):
    fn = getattr(mod, name)
    def run(*args, **kw):
        t = time.process_time()
        fn(*args, **kw)
        key = key_of(args, kw)
        spent[key] = spent.get(key, 0.0) + time.process_time() - t
    setattr(mod, name, run)
state = {"conf": False}
def gtao_key(args, kw):
    return "gtao_main" + ("+conf" if state["conf"] else "")
timed(kg, "gtao_main", gtao_key)
timed(kd, "downsample_level", lambda a, k: "downsample_level")
timed(kd, "composite_full", lambda a, k: "composite_full")
out = {}
for name in bench.find_scenes(folder):
    sc = bench.load_scene(folder, name)
    ao = AOSettings(radius=sc.ao_radius)
    lens = [p for p in bench.method_points() if p.method == "lens" and p.quality == "base6"][0]
    def frame():
        state["conf"] = False
        compute_gtao(sc.depth_view, sc.normal_view, sc.camera, ao, sc.ao_radius)
        state["conf"] = True
        compute_gtao(sc.depth_view, sc.normal_view, sc.camera, ao, sc.ao_radius, confidence=True)
        bench.dof_output(lens, sc)
    frame()
    best = {}
    for _ in range(repeats):
        spent.clear()
        frame()
        for k, v in spent.items():
            best[k] = min(best.get(k, float("inf")), v)
    out[name] = best
print(json.dumps(out))
"""


def main(argv=None) -> int:
    args = parse_ab(ab_parser(__doc__, repeats=2), argv)
    sides, best = ab_fastest(WORKER, args.other, args.rounds, (args.scene_dir, args.repeats),
                             args.threads)
    kernels = sorted({k for per in best["A"].values() for k in per})
    print(f"A = {sides['A']}, B = {sides['B']}; fastest of {args.rounds} rounds x "
          f"{args.repeats} runs, CPU ms per frame, {args.threads} kernel thread(s)\n")
    print("| scene | " + " | ".join(f"{k} A | B | A/B" for k in kernels) + " |")
    print("|---|" + "---|---|---|" * len(kernels))
    totals = {k: [0.0, 0.0] for k in kernels}
    for name in best["A"]:
        cells = []
        for k in kernels:
            a = best["A"][name].get(k, float("nan")) * 1e3
            b = best["B"].get(name, {}).get(k, float("nan")) * 1e3
            totals[k][0] += a
            totals[k][1] += b
            cells.append(f"{a:.1f} | {b:.1f} | {a / b:.3f}")
        print(f"| {name} | " + " | ".join(cells) + " |")
    print("| all scenes | " + " | ".join(f"{a:.1f} | {b:.1f} | {a / b:.3f}"
                                         for a, b in totals.values()) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
