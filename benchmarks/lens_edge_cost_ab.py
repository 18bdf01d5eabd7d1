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

import sys

from _common import ab_fastest, ab_parser, parse_ab, print_ab_table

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
    ap = ab_parser(__doc__, threads=False)
    ap.add_argument("--crop", type=int, default=3)
    args = parse_ab(ap, argv)
    sides, best = ab_fastest(WORKER, args.other, args.rounds,
                             (args.scene_dir, args.repeats, args.crop), 1)
    print(f"A = {sides['A']}, B = {sides['B']}; fastest of {args.rounds} rounds x "
          f"{args.repeats} runs, CPU time per frame, 1 kernel thread\n")
    print_ab_table(best, "scene, largest CoC", total="all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
