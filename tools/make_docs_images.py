"""Regenerate the README pictures in docs/ (run from the repository root):

    python tools/make_docs_images.py [REFSCENES_DIR] [GENERATED_SCENES_DIR]

docs/before_after.png   samples/fence.exr: pinhole | ssaopost apply (defaults) | thin-lens truth
docs/dof_fence.png      fence scene, DOF only: pinhole | Blender Defocus | ssaopost lens | truth
                        (needs <scene>_blender_defocus.exr in GENERATED_SCENES_DIR, made with
                        tools/blender_defocus.py)
docs/ao_cornell.png     Cycles cornell: Cycles AO pass | ssaopost gtao | the paper's hemisphere
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ssaopost.io import exr  # noqa: E402
from ssaopost.measure import bench
from ssaopost.settings import AOSettings, DOFSettings  # noqa: E402


def rgb(path):
    p = exr.read_exr(path).parts[0]
    return np.stack([p.channel(c) for c in "RGB"], axis=-1)


def srgb(img):
    return exr.linear_to_srgb(np.clip(img, 0, 1))


def row(images, gap=4):
    h = images[0].shape[0]
    sep = np.ones((h, gap, 3), np.float32)
    out = []
    for k, im in enumerate(images):
        out += [im] + ([sep] if k < len(images) - 1 else [])
    return np.concatenate(out, axis=1)


def main(refscenes="../shared/refscenes", generated="bench-scenes"):
    docs = ROOT / "docs"
    docs.mkdir(exist_ok=True)
    from ssaopost.frames.pipeline import process_file
    from ssaopost.settings import OutputSettings, Settings

    tmp = docs / "_tmp_out.exr"
    process_file(ROOT / "samples" / "fence.exr", tmp, Settings(output=OutputSettings(overwrite=True)))
    gen = Path(generated)
    truth = rgb(gen / "fence_dof.exr") if (gen / "fence_dof.exr").exists() else None
    panels = [srgb(rgb(ROOT / "samples" / "fence.exr")), srgb(rgb(tmp))]
    if truth is not None:
        panels.append(srgb(truth))
    exr.write_png(docs / "before_after.png", row(panels))
    tmp.unlink()
    if (gen / "fence_blender_defocus.exr").exists():
        sc = bench.load_scene(gen, "fence")
        lens = bench.run_point(bench.Point("dof", "lens", "base6", DOFSettings(method="lens")), sc)
        exr.write_png(docs / "dof_fence.png", row([srgb(sc.color[..., :3]), srgb(sc.blender_defocus),
                                                   srgb(lens), srgb(sc.dof_truth)]))
    ref = Path(refscenes)
    if (ref / "cornell.json").exists():
        sc = bench.load_scene(ref, "cornell")
        gtao = bench.run_point(bench.Point("ao", "gtao", "high", AOSettings(method="gtao")), sc)
        hemi = bench.run_point(bench.Point("ao", "hemisphere", "64", AOSettings(method="hemisphere")), sc)
        grey = lambda a: np.repeat(np.clip(a, 0, 1)[..., None], 3, axis=2).astype(np.float32)  # noqa: E731
        exr.write_png(docs / "ao_cornell.png", row([grey(sc.ao_truth), grey(gtao), grey(hemi)]))


if __name__ == "__main__":
    main(*sys.argv[1:3])
