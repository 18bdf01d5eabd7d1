"""The bokeh_lights crop for docs/: pinhole, Cycles' thin lens, the lens DOF before and after
a change, Blender's Defocus node, side by side (tone-mapped x / (1 + x), gamma 2.2).

    python benchmarks/dof_bokeh_crop.py [--before ../other-checkout] [-o docs/dof_bokeh_lights.png]

"after" is this checkout's lens DOF at its defaults with the scene's lens (6 blades rotated
15 degrees, from the scene's JSON, as ``ssaopost bench`` runs it); "before" is the same call on
the checkout given with --before (left out without it). Needs the refscenes at
../shared/refscenes (or --scene-dir) and matplotlib. Each panel's title gives the frame's PSNR
against Cycles, linear and tone-mapped.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

CROP = (slice(8, 136), slice(24, 264))      # rows, columns: four lamps, one behind the subject

RUN = r"""
import dataclasses, sys
import numpy as np
from ssaopost.measure import bench
from ssaopost.dof.optics import coc_px
from ssaopost.dof.lens import apply_lens_dof
from ssaopost.settings import DOFSettings
folder, out = sys.argv[1], sys.argv[2]
sc = bench.load_scene(folder, "bokeh_lights")
import json
lens = json.load(open(f"{folder}/bokeh_lights.json"))["dof"]
s = DOFSettings(method="lens", fstop=sc.fstop, focus_distance=sc.focus_distance,
                max_coc_px=bench._bench_max_coc(sc), blades=int(lens["aperture_blades"]),
                blade_rotation_deg=float(lens["aperture_rotation_deg"]))
np.save(out, apply_lens_dof(sc.color, sc.depth_view, coc_px(sc.depth_view, bench._lens(sc)), s)[..., :3])
"""


def lens_dof(checkout: Path, folder: str) -> np.ndarray:
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "out.npy")
        subprocess.run([sys.executable, "-c", RUN, folder, path], cwd=checkout, check=True,
                       env=dict(os.environ, PYTHONPATH=str(checkout)))
        return np.load(path)


def psnr(a, b) -> float:
    return float(10 * np.log10(1.0 / np.mean((np.asarray(a, np.float64) - b) ** 2)))


def tone(x):
    x = np.maximum(np.asarray(x, np.float64), 0.0)
    return x / (1.0 + x)


def main(argv=None) -> int:
    here = Path(__file__).resolve().parent.parent
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene-dir", default=str(here.parent / "shared" / "refscenes"))
    ap.add_argument("--before", help="checkout whose lens DOF is 'before'")
    ap.add_argument("-o", "--output", default=str(here / "docs" / "dof_bokeh_lights.png"))
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sys.path.insert(0, str(here))
    from ssaopost.measure import bench

    sc = bench.load_scene(args.scene_dir, "bokeh_lights")
    panels = [("pinhole", sc.color[..., :3]), ("Cycles thin lens (truth)", sc.dof_truth)]
    if args.before:
        panels.append(("lens DOF before", lens_dof(Path(args.before).resolve(), args.scene_dir)))
    panels.append(("lens DOF after", lens_dof(here, args.scene_dir)))
    panels.append(("Blender Defocus", sc.blender_defocus))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.2 * len(panels), 2.2))
    for ax, (title, img) in zip(axes, panels):
        if img is not sc.dof_truth:
            title += (f"\n{psnr(img, sc.dof_truth):.1f} dB, tone-mapped "
                      f"{psnr(tone(img), tone(sc.dof_truth)):.1f} dB")
        ax.imshow(np.clip(tone(img[CROP]) ** (1 / 2.2), 0, 1), interpolation="nearest")
        ax.set_title(title, fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(args.output, dpi=150)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
