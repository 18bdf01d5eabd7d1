"""Energy of isolated highlights through every aperture (issue 25: "over a frame of isolated
highlights, every aperture keeps the total light within 0.5 %"), with the default levels.

    python benchmarks/lens_energy.py [--cocs 8 16 24 48] [--other DIR] [--base-coc 6]

A frame per CoC c (at least 320x180, 30 c x 16.9 c for the larger ones): a black background
behind the focus (CoC +c) with 3x3 px highlights (value 50, 40, 30) on a grid of step 3c,
alternately on the background and in front of the focus (-c), the grid shifted by a few
offsets (the highlights' positions against the coarse levels' pixels and the cat's eye's
position bins). Per aperture and CoC: the frame's output light over its input light (mean of
R, G, B), and the smallest and largest ratio of one highlight (the light in a window of
+-1.5 c around it; the windows do not overlap, also for an aperture ratio 0.5: 2 c wide). With ``--other DIR`` the same for the checkout DIR
(imported by PYTHONPATH in a fresh interpreter), side by side. For the round cat's eye, the
far highlights' light against the vignetted thin lens whose pixels average the rays that pass
the barrel (the ray caster's model): the light that the cat's eye keeps.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _common import ROOT, run_worker  # noqa: E402

sys.path.insert(0, str(ROOT))
from ssaopost.measure import lens_bench  # noqa: E402

#: (label, DOFSettings fields); "star": the built-in aperture picture of that name.
APERTURES = (
    ("round", {}),
    ("ratio 2", {"aperture_ratio": 2.0}),
    ("ratio 0.5", {"aperture_ratio": 0.5}),
    ("6 blades 15 deg", {"blades": 6, "blade_rotation_deg": 15.0}),
    ("6 blades 15 deg, ratio 2", {"blades": 6, "blade_rotation_deg": 15.0, "aperture_ratio": 2.0}),
    ("5 blades, ratio 0.5", {"blades": 5, "aperture_ratio": 0.5}),
    ("star", {"aperture_image": "star"}),
    ("star, ratio 2", {"aperture_image": "star", "aperture_ratio": 2.0}),
    ("cat's eye 0.5", {"cats_eye": 0.5}),
    ("cat's eye 1", {"cats_eye": 1.0}),
    ("cat's eye 1, ratio 2", {"cats_eye": 1.0, "aperture_ratio": 2.0}),
    ("cat's eye 1, 6 blades", {"cats_eye": 1.0, "blades": 6, "blade_rotation_deg": 15.0}),
)

#: Grid offsets (y, x) in px.
OFFSETS = ((0, 0), (1, 3), (6, 5))

WORKER = r"""
import dataclasses, json, sys, tempfile, os
import numpy as np
from ssaopost.dof.lens import apply_lens_dof
from ssaopost.settings import DOFSettings
from ssaopost.io import exr
from ssaopost.measure import scenes

apertures = json.loads(sys.argv[1])
cocs = json.loads(sys.argv[2])
offsets = json.loads(sys.argv[3])
base_coc = float(sys.argv[4])


def frame(c, off):
    w = max(320, int(30 * c))
    h = max(180, int(16.875 * c))
    color = np.zeros((h, w, 3), np.float32)
    cocs = np.full((h, w), c, np.float32)
    step = int(3 * c)
    centres = []
    n = 0
    for y in range(step // 2 + off[0], h - 2 - int(1.5 * c), step):
        for x in range(step // 2 + off[1], w - 2 - int(1.5 * c), step):
            color[y - 1:y + 2, x - 1:x + 2] = (50.0, 40.0, 30.0)
            cocs[y - 1:y + 2, x - 1:x + 2] = c if n % 2 == 0 else -c
            centres.append((y, x))
            n += 1
    return color, np.ones((h, w), np.float32), cocs, centres


rows = []
with tempfile.TemporaryDirectory() as tmp:
    star = os.path.join(tmp, "star.exr")
    exr.write_channels(star, {"Y": scenes.aperture_shape("star")})
    for label, fields in apertures:
        if fields.get("aperture_image"):
            fields = {**fields, "aperture_image": star}
        s = dataclasses.replace(DOFSettings(method="lens", lens_base_coc_px=base_coc), **fields)
        for c in cocs:
            tot_in = tot_out = 0.0
            lo, hi = 1e9, -1e9
            far = []            # (x, y from the frame centre, frame half-diagonal, energy)
            for off in offsets:
                color, depth, coc, centres = frame(float(c), off)
                out = apply_lens_dof(color, depth, coc, s).astype(np.float64).mean(axis=2)
                src = color.astype(np.float64).mean(axis=2)
                tot_in += src.sum()
                tot_out += out.sum()
                r = int(1.5 * c)
                h, w = coc.shape
                for (y, x) in centres:
                    win = (slice(max(y - r, 0), y + r + 1), slice(max(x - r, 0), x + r + 1))
                    e = out[win].sum() / src[win].sum()
                    lo, hi = min(lo, e), max(hi, e)
                    if coc[y, x] > 0:
                        far.append((x + 0.5 - w / 2, y + 0.5 - h / 2, float(np.hypot(w, h) / 2), e))
            rows.append({"aperture": label, "coc": c, "frame": tot_out / tot_in,
                         "min": lo, "max": hi, "far": far})
print(json.dumps(rows))
"""


def cats_eye_against_reference(rows) -> list[str]:
    """Per round cat's-eye row: its far highlights' light against the vignetted thin lens's."""
    lines = ["| aperture | CoC px | far highlights | thin lens (reference) min..max | "
             "lens DOF - reference min..max |", "|---|---|---|---|---|"]
    for label, fields in APERTURES:
        if set(fields) != {"cats_eye"}:
            continue
        for r in rows:
            if r["aperture"] != label:
                continue
            ref = [lens_bench.vignetted_thin_lens_energy(x, y, r["coc"] / 2,
                                                          fields["cats_eye"], rc, step=0.1)
                   for x, y, rc, _e in r["far"]]
            diff = [e - t for (_x, _y, _rc, e), t in zip(r["far"], ref)]
            lines.append(f"| {label} | {r['coc']:g} | {len(ref)} | {min(ref):.4f}..{max(ref):.4f}"
                         f" | {min(diff):+.4f}..{max(diff):+.4f} |")
    return lines


def measure(checkout: Path, cocs, base_coc: float) -> list[dict]:
    return run_worker(checkout, WORKER, [json.dumps(APERTURES), json.dumps(cocs),
                                         json.dumps(OFFSETS), base_coc], threads=1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cocs", type=float, nargs="+", default=[8.0, 16.0, 24.0, 48.0])
    ap.add_argument("--other", type=Path, help="another checkout, measured beside this one")
    ap.add_argument("--base-coc", type=float, default=6.0, help="lens_base_coc_px (default 6)")
    args = ap.parse_args(argv)
    ours = measure(ROOT, args.cocs, args.base_coc)
    other = measure(args.other, args.cocs, args.base_coc) if args.other else None
    head = "| aperture | CoC px | this: frame | min | max |"
    sep = "|---|---|---|---|---|"
    if other:
        head += " other: frame | min | max |"
        sep += "---|---|---|"
    print(head)
    print(sep)
    for i, r in enumerate(ours):
        line = (f"| {r['aperture']} | {r['coc']:g} | {r['frame']:.4f} | {r['min']:.4f} | "
                f"{r['max']:.4f} |")
        if other:
            o = other[i]
            line += f" {o['frame']:.4f} | {o['min']:.4f} | {o['max']:.4f} |"
        print(line)
    worst = max(abs(r[k] - 1.0) for r in ours for k in ("frame", "min", "max")
                if not r["aperture"].startswith("cat's eye"))
    print(f"\nlargest deviation from 1 without the cat's eye (this checkout): {worst:.4f}")
    for name, rows in (("this checkout", ours), ("other", other)):
        if rows:
            print(f"\nCat's eye, {name}: far highlights against the vignetted thin lens\n")
            print("\n".join(cats_eye_against_reference(rows)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
