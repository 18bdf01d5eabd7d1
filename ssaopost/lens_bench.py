"""The "lens character" figures of ``ssaopost bench``: aperture shapes against their truth.

* **Anamorphic** (``--aperture-ratio``): on every reference scene whose JSON lens has an
  aperture ratio other than 1 (refscene ``bokeh_anamorphic``: Cycles, ratio 2), the lens DOF
  with the scene's ratio, the same with a round aperture (what a tool without the ratio gives)
  and Blender's Defocus, scored by tone-mapped PSNR (x / (1 + x) on both images) against the
  path-traced render.
* **Energy**: a frame of isolated highlights (in front of and behind the focus) through every
  aperture; a highlight's light is unchanged by any aperture, so the output's total over the
  input's should be 1 (the issue's bound: within 0.5 %).

Library only (no printing); ``cli/bench.py`` writes the tables.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .settings import DOFSettings

#: Apertures of the energy table: (label, DOFSettings fields).
ENERGY_APERTURES = (
    ("round", {}),
    ("ratio 2", {"aperture_ratio": 2.0}),
    ("ratio 0.5", {"aperture_ratio": 0.5}),
    ("6 blades 15 deg, ratio 2", {"blades": 6, "blade_rotation_deg": 15.0, "aperture_ratio": 2.0}),
)


def highlight_frame(height: int = 180, width: int = 320, coc: float = 24.0):
    """A black background behind the focus (CoC +coc) with 3x3 px highlights (value 50) on a
    grid, alternately on the background and in front of the focus (-coc): (color RGB float32,
    depth, coc). (A far highlight amid in-focus pixels would be hidden by them: they are nearer.)"""
    color = np.zeros((height, width, 3), np.float32)
    cocs = np.full((height, width), coc, np.float32)
    step = int(2 * coc)
    n = 0
    for y in range(step // 2, height - 2, step):
        for x in range(step // 2, width - 2, step):
            color[y - 1:y + 2, x - 1:x + 2] = (50.0, 40.0, 30.0)
            cocs[y - 1:y + 2, x - 1:x + 2] = coc if n % 2 == 0 else -coc
            n += 1
    depth = np.ones((height, width), np.float32)
    return color, depth, cocs


def energy_rows(apertures=ENERGY_APERTURES, base: DOFSettings | None = None) -> list[dict]:
    """Per aperture: the output's total light over the input's (mean of R, G, B) on
    :func:`highlight_frame`, at full resolution (base 64) and with the default levels."""
    from .dof_lens import apply_lens_dof

    color, depth, coc = highlight_frame()
    total = color.astype(np.float64).sum(axis=(0, 1))
    base = base or DOFSettings(method="lens")
    rows = []
    for label, fields in apertures:
        row = {"aperture": label}
        for key, lens_base in (("energy_levels", base.lens_base_coc_px), ("energy_full", 64.0)):
            s = dataclasses.replace(base, lens_base_coc_px=float(lens_base), **fields)
            out = apply_lens_dof(color, depth, coc, s)
            row[key] = float((out.astype(np.float64).sum(axis=(0, 1)) / total).mean())
        rows.append(row)
    return rows


def anamorphic_rows(scene_dirs) -> list[dict]:
    """Per reference scene with an aperture ratio other than 1: tone-mapped PSNR of the lens DOF
    (default quality) with that ratio, with a round aperture, and of Blender's Defocus."""
    import json
    from pathlib import Path

    from . import bench

    rows = []
    point = bench.Point("dof", "lens", bench.DEFAULT_LENS_QUALITY, DOFSettings(method="lens"))
    for folder in scene_dirs:
        for name in bench.find_scenes(folder):
            lens = json.loads((Path(folder) / f"{name}.json").read_text()).get("dof") or {}
            if float(lens.get("aperture_ratio") or 1.0) == 1.0:
                continue
            scene = bench.load_scene(folder, name)
            if scene.dof_truth is None:
                continue
            row = {"scene": name, "ratio": scene.aperture_ratio}
            row["psnr_tm_ratio"] = bench.dof_stats(bench.dof_output(point, scene), scene)["psnr_tm"]
            round_scene = dataclasses.replace(scene, aperture_ratio=1.0)
            row["psnr_tm_round"] = bench.dof_stats(bench.dof_output(point, round_scene),
                                                   scene)["psnr_tm"]
            row["psnr_tm_blender"] = (bench.dof_stats(scene.blender_defocus, scene)["psnr_tm"]
                                      if scene.blender_defocus is not None else None)
            rows.append(row)
    return rows


def _fmt(v, nd=2):
    return "-" if v is None else f"{v:.{nd}f}"


def lens_character_table(anamorphic: list[dict], energy: list[dict]) -> str:
    """Markdown: the anamorphic scores, then the energy per aperture."""
    lines = ["| scene | aperture ratio | lens, scene's ratio (tone-mapped dB) | lens, round | "
             "Blender Defocus | gain over round / Blender dB |", "|---|---|---|---|---|---|"]
    for r in anamorphic:
        gain_r = r["psnr_tm_ratio"] - r["psnr_tm_round"]
        gain_b = (r["psnr_tm_ratio"] - r["psnr_tm_blender"]
                  if r["psnr_tm_blender"] is not None else None)
        lines.append(f"| {r['scene']} | {r['ratio']:g} | {_fmt(r['psnr_tm_ratio'])} | "
                     f"{_fmt(r['psnr_tm_round'])} | {_fmt(r['psnr_tm_blender'])} | "
                     f"{_fmt(gain_r)} / {_fmt(gain_b)} |")
    if not anamorphic:
        lines.append("| (no scene with an aperture ratio other than 1) | | | | | |")
    lines += ["", "| aperture | energy out / in, default levels | full resolution (base 64) |",
              "|---|---|---|"]
    for r in energy:
        lines.append(f"| {r['aperture']} | {r['energy_levels']:.4f} | {r['energy_full']:.4f} |")
    return "\n".join(lines)
