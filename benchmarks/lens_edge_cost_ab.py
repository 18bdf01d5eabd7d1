"""CPU time of the lens DOF on frames whose sides are not multiples of the coarse levels'
pixels, this checkout against another one (A/B; the coarse levels' margin past the right and
bottom edges, docs/lens-character.md "Energy at the frame's edges").

    python benchmarks/lens_edge_cost_ab.py --other DIR [--rounds 3] [--crop 3] [SCENE_DIR]

Each refscene (640x360) cropped by ``--crop`` px at its right and bottom (637x357: no side a
multiple of 2), its CoC scaled so that the largest is 16 and 64 px (levels up to 2^1 and
2^4), the scene's blades; as ``dof_cpu_ab.py``: one worker per checkout and round,
alternately, one kernel thread, ``time.process_time``, the fastest run of all rounds.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from _common import default_refscenes, run_worker

WORKER = r"""
import json, sys, time
import numpy as np
from ssaopost.measure import bench
from ssaopost.dof.optics import coc_px
from ssaopost.dof.lens import apply_lens_dof
from ssaopost.settings import DOFSettings
folder, repeats, crop = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
out = {}
for name in bench.find_scenes(folder):
    sc = bench.load_scene(folder, name)
    h, w = sc.depth_view.shape
    col = np.ascontiguousarray(sc.color[:h - crop, :w - crop])
    depth = np.ascontiguousarray(sc.depth_view[:h - crop, :w - crop])
    coc0 = coc_px(depth, bench._lens(sc))
    for top in (16.0, 64.0):
        coc = (coc0 * np.float32(top / float(np.abs(coc0).max()))).astype(np.float32)
        s = DOFSettings(method="lens", max_coc_px=top, blades=sc.blades,
                        blade_rotation_deg=sc.blade_rotation_deg)
        apply_lens_dof(col, depth, coc, s)
        best = float("inf")
        for _ in range(repeats):
            t = time.process_time()
            apply_lens_dof(col, depth, coc, s)
            best = min(best, time.process_time() - t)
        out[f"{name} {top:g} px"] = best
print(json.dumps(out))
"""


def main(argv=None) -> int:
    here = Path(__file__).resolve().parent.parent
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene_dir", nargs="?", default=str(default_refscenes()))
    ap.add_argument("--other", required=True, help="the other checkout (B)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--crop", type=int, default=3)
    args = ap.parse_args(argv)
    if not Path(args.scene_dir).is_dir():
        ap.error(f"no scene folder {args.scene_dir}: give SCENE_DIR")
    sides = {"A": here, "B": Path(args.other).resolve()}
    best: dict[str, dict[str, float]] = {"A": {}, "B": {}}
    for _ in range(args.rounds):
        for side, path in sides.items():
            res = run_worker(path, WORKER, (args.scene_dir, args.repeats, args.crop), 1)
            for name, t in res.items():
                best[side][name] = min(best[side].get(name, float("inf")), t)
    print(f"A = {sides['A']}, B = {sides['B']}; fastest of {args.rounds} rounds x "
          f"{args.repeats} runs, CPU time per frame, 1 kernel thread\n")
    print("| scene, largest CoC | A ms | B ms | A / B |\n|---|---|---|---|")
    for name in best["A"]:
        a, b = best["A"][name] * 1e3, best["B"].get(name, float("nan")) * 1e3
        print(f"| {name} | {a:.1f} | {b:.1f} | {a / b:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
