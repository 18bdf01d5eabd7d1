"""Light of a lone highlight at the frame's edges through the lens DOF with the default levels
(a frame whose sides are not multiples of the coarse levels' pixels, 2^L), this checkout and
optionally another one side by side.

    python benchmarks/lens_edge_energy.py [--other DIR] [--cocs 24 48]

Per frame size, CoC, aperture and place (3 px from an edge or corner, or the centre): the
output's total light over the input's for one 3x3 px highlight (value 50, 40, 30) on a black
background, all at the CoC, behind the focus (+c) and in front of it (-c); the table gives the
smallest and largest ratio over both signs. At full resolution (``lens_base_coc_px`` above the
CoC) every place keeps its light exactly (tests/test_lens_dof_edges.py).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import ROOT, run_worker  # noqa: E402

SIZES = ((90, 100), (101, 97), (83, 115), (1080 // 4, 1920 // 4 + 1))
APERTURES = (("round", {}), ("ratio 2", {"aperture_ratio": 2.0}),
             ("6 blades, ratio 0.5", {"blades": 6, "blade_rotation_deg": 15.0,
                                      "aperture_ratio": 0.5}),
             ("star", {"aperture_image": "star"}))

WORKER = r"""
import json, sys, tempfile
import numpy as np
from ssaopost.dof.lens import apply_lens_dof
from ssaopost.settings import DOFSettings
from ssaopost.measure import lens_bench

sizes, apertures, cocs = (json.loads(a) for a in sys.argv[1:4])
rows = []
with tempfile.TemporaryDirectory() as tmp:
    for h, w in sizes:
        places = {"centre": (h // 2, w // 2), "left": (h // 2, 3), "right": (h // 2, w - 4),
                  "top": (3, w // 2), "bottom": (h - 4, w // 2), "bottom right": (h - 4, w - 4)}
        for label, fields in apertures:
            s = DOFSettings(**lens_bench._with_files({"method": "lens", **fields}, tmp))
            for c in cocs:
                for name, (y, x) in places.items():
                    e = []
                    for sign in (1.0, -1.0):
                        color = np.zeros((h, w, 3), np.float32)
                        coc = np.full((h, w), c, np.float32)
                        color[y - 1:y + 2, x - 1:x + 2] = (50.0, 40.0, 30.0)
                        coc[y - 1:y + 2, x - 1:x + 2] = sign * c
                        out = apply_lens_dof(color, np.ones((h, w), np.float32), coc, s)
                        e.append(float(out.astype(np.float64).sum() / color.astype(np.float64).sum()))
                    rows.append({"size": f"{h}x{w}", "aperture": label, "coc": c, "place": name,
                                 "min": min(e), "max": max(e)})
print(json.dumps(rows))
"""


def measure(checkout: Path, cocs) -> list[dict]:
    return run_worker(checkout, WORKER, [json.dumps(SIZES), json.dumps(APERTURES),
                                         json.dumps(cocs)], threads=1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--other", type=Path, help="another checkout, measured side by side")
    ap.add_argument("--cocs", type=float, nargs="+", default=[24.0, 48.0])
    a = ap.parse_args(argv)
    mine = measure(ROOT, a.cocs)
    other = measure(a.other.resolve(), a.cocs) if a.other else None
    head = "| size | aperture | CoC px | place | this: min..max |"
    if other:
        head += f" {a.other.name}: min..max |"
    print(head)
    print("|---" * (head.count("|") - 1) + "|")
    worst = [0.0, 0.0]
    for i, r in enumerate(mine):
        line = (f"| {r['size']} | {r['aperture']} | {r['coc']:g} | {r['place']} | "
                f"{r['min']:.4f}..{r['max']:.4f} |")
        worst[0] = max(worst[0], abs(r["min"] - 1), abs(r["max"] - 1))
        if other:
            o = other[i]
            line += f" {o['min']:.4f}..{o['max']:.4f} |"
            worst[1] = max(worst[1], abs(o["min"] - 1), abs(o["max"] - 1))
        print(line)
    print(f"\nlargest |ratio - 1|: this {worst[0]:.4f}" +
          (f", {a.other.name} {worst[1]:.4f}" if other else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
