"""Lens DOF CPU time at 4 and 64 px of blur per refscene (the bench's blur sweep, timed with
``time.process_time`` on one kernel thread instead of wall time, which a shared machine makes
noisy): the aperture opened until the frame's largest CoC is 64 px, then clamped to 4 px.

    NUMBA_NUM_THREADS=1 python benchmarks/dof_blur_cost_cpu.py [SCENE_DIR] [--rounds 5]

Prints per scene the fastest of the interleaved rounds at each blur and their ratio.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    here = Path(__file__).resolve().parent.parent
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene_dir", nargs="?", default=str(here.parent / "shared" / "refscenes"))
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(here))
    from ssaopost.dof.lens import apply_lens_dof
    from ssaopost.dof.optics import coc_px
    from ssaopost.measure import bench
    from ssaopost.settings import DOFSettings

    print("| scene | 4 px ms | 64 px ms | 64 / 4 |\n|---|---|---|---|")
    for name in bench.find_scenes(args.scene_dir):
        sc = bench.load_scene(args.scene_dir, name)
        coc0 = coc_px(sc.depth_view, bench._lens(sc))
        coc0 = (coc0 * np.float32(64.0 / float(np.abs(coc0).max()))).astype(np.float32)
        runs = {t: (np.clip(coc0, -t, t), DOFSettings(method="lens", max_coc_px=float(t),
                                                       blades=sc.blades,
                                                       blade_rotation_deg=sc.blade_rotation_deg))
                for t in (4, 64)}
        best = {t: float("inf") for t in runs}
        for rnd in range(args.rounds + 1):
            for t, (coc, s) in runs.items():
                t0 = time.process_time()
                apply_lens_dof(sc.color, sc.depth_view, coc, s)
                if rnd:
                    best[t] = min(best[t], time.process_time() - t0)
        print(f"| {name} | {best[4] * 1e3:.1f} | {best[64] * 1e3:.1f} | {best[64] / best[4]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
