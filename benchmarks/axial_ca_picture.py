"""docs/axial_ca.png: the generated axial_edges scene through the lens DOF without axial colour,
with ``--axial-ca``, with ``--axial-ca-exact`` and the ray-cast truth with a focus per channel
(256 rays per pixel), side by side, with crops
of an edge before the focus (the near board) and behind it (the wall).

    python benchmarks/axial_ca_picture.py [--shift 0.2] [-o docs/axial_ca.png]

Reuses benchmarks/axial_ca.py's cached truth (--cache, in the temporary folder) or renders it (256 rays
per pixel, a few minutes on two cores). Needs matplotlib (pip install 'ssaopost[plot]').
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from ssaopost.dof.axial_ca import axial_lens_dof, exact_axial_lens_dof
from ssaopost.dof.lens import apply_lens_dof
from ssaopost.dof.optics import LensConstants, coc_px
from ssaopost.measure import bench
from ssaopost.settings import DOFSettings

#: Crops (y0, x0, size) at 640x360: a checker edge of the near board (before the focus) and
#: the checker wall right of the focus board (behind it).
CROPS = ((90, 40, 48), (150, 524, 48))


def display(x):
    return np.clip(np.maximum(x, 0.0) ** (1.0 / 2.2), 0.0, 1.0)


def main():
    here = Path(__file__).resolve().parent.parent
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shift", type=float, default=0.2)
    ap.add_argument("--rays", type=int, default=bench.AXIAL_BENCH_RAYS)
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "ssaopost-axial-cache"))
    ap.add_argument("-o", "--output", default=str(here / "docs" / "axial_ca.png"))
    args = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = bench.axial_truth(args.cache, shift=args.shift, dof_rays=args.rays)
    lens = LensConstants(float(d["aperture"]), float(d["f_px"]), float(d["focus"]), 64.0)
    coc = coc_px(d["depth"], lens)
    s = DOFSettings(focus_distance=float(d["focus"]), max_coc_px=64.0, axial_ca=args.shift)
    images = {
        "lens DOF, no axial colour": apply_lens_dof(d["pinhole"], d["depth"], coc,
                                                    dataclasses.replace(s, axial_ca=0.0)),
        f"--axial-ca {args.shift:g}": axial_lens_dof(d["pinhole"], d["depth"], coc, s,
                                                    lens.coc_at_infinity_px),
        f"--axial-ca {args.shift:g} --axial-ca-exact": exact_axial_lens_dof(
            d["pinhole"], d["depth"], coc, s, lens.coc_at_infinity_px),
        "ray-cast truth (focus per channel)": d["truth"],
    }
    fig, axes = plt.subplots(3, 4, figsize=(16, 9.6),
                             gridspec_kw={"height_ratios": [0.5625, 1, 1]})
    for col, (title, img) in enumerate(images.items()):
        psnr = bench.error_stats(bench.tone_map(img[..., :3]), bench.tone_map(d["truth"]), 0.0)["psnr"]
        axes[0, col].imshow(display(img[..., :3]))
        axes[0, col].set_title(title + ("" if col == 3 else f"\nPSNR {psnr:.1f} dB (tone-mapped)"),
                               fontsize=9)
        for row, (y, x, n) in enumerate(CROPS, start=1):
            axes[0, col].add_patch(plt.Rectangle((x, y), n, n, fill=False, ec="yellow", lw=0.8))
            axes[row, col].imshow(display(img[y:y + n, x:x + n, :3]), interpolation="nearest")
        for ax in axes[:, col]:
            ax.set_xticks([])
            ax.set_yticks([])
    axes[1, 0].set_ylabel("before the focus (near board)", fontsize=9)
    axes[2, 0].set_ylabel("behind the focus (wall)", fontsize=9)
    fig.tight_layout()
    fig.savefig(args.output, dpi=80)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
