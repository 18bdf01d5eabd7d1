"""The "lens character" figures of ``ssaopost bench``: aperture shapes against their truth.

* **Anamorphic** (``--aperture-ratio``): on every reference scene whose JSON lens has an
  aperture ratio other than 1 (refscene ``bokeh_anamorphic``: Cycles, ratio 2), the lens DOF
  with the scene's ratio, the same with a round aperture (what a tool without the ratio gives)
  and Blender's Defocus, scored by tone-mapped PSNR (x / (1 + x) on both images) against the
  path-traced render.
* **Aperture image, cat's eye**: on the ray caster's lamp scenes (``ssaopost.measure.scenes.
  LENS_SCENES``: the lamps of bokeh_lights through a star-shaped aperture, or clipped by a
  barrel stop), the lens DOF with the same model and with a round aperture against the ray
  caster's thin lens, tone-mapped PSNR.
* **Energy**: a frame of isolated highlights (in front of and behind the focus) through every
  aperture; a highlight's light is unchanged by any aperture, so the output's total over the
  input's should be 1 (the issue's bound: within 0.5 %). The cat's eye's barrel does take
  light from far highlights, in the thin lens too (its pixels average the rays that pass): its
  rows also give that lens's own figure (:func:`vignetted_frame_energy`).

Library only (no printing); ``cli/bench.py`` writes the tables.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..settings import DOFSettings

#: Apertures of the energy table: (label, DOFSettings fields); "star" stands for the built-in
#: aperture picture of that name (ssaopost.measure.scenes.aperture_shape), written to a temporary EXR.
ENERGY_APERTURES = (
    ("round", {}),
    ("ratio 2", {"aperture_ratio": 2.0}),
    ("ratio 0.5", {"aperture_ratio": 0.5}),
    ("6 blades 15 deg, ratio 2", {"blades": 6, "blade_rotation_deg": 15.0, "aperture_ratio": 2.0}),
    ("aperture image star", {"aperture_image": "star"}),
    ("cat's eye 0.5", {"cats_eye": 0.5}),
    ("cat's eye 1", {"cats_eye": 1.0}),
)

#: The generated scenes of the table (ssaopost.measure.scenes.LENS_SCENES) and the lens DOF fields
#: that model their lens; rendered at GENERATED_SIZE with GENERATED_DOF_RAYS aperture samples.
GENERATED = (("bokeh_lamps_star", {"aperture_image": "star"}),
             ("bokeh_lamps_cats_eye", {"cats_eye": 1.0}))
GENERATED_SIZE = (320, 180)
GENERATED_DOF_RAYS = 64


def _with_files(fields: dict, folder) -> dict:
    """``fields`` with a built-in aperture picture's name replaced by an EXR of it in folder."""
    if fields.get("aperture_image") is None:
        return fields
    import os

    from ..io import exr
    from . import scenes

    path = os.path.join(folder, f"aperture_{fields['aperture_image']}.exr")
    if not os.path.exists(path):
        exr.write_channels(path, {"Y": scenes.aperture_shape(fields["aperture_image"])})
    return {**fields, "aperture_image": path}


def generated_rows(size=None, dof_rays: int | None = None) -> list[dict]:
    """Per generated lens scene: tone-mapped PSNR of the lens DOF with the scene's lens model
    and with the round aperture against the ray caster's thin lens with that model (default
    GENERATED_SIZE and GENERATED_DOF_RAYS)."""
    import tempfile

    from . import bench, scenes

    size = size or GENERATED_SIZE
    dof_rays = dof_rays or GENERATED_DOF_RAYS

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, fields in GENERATED:
            r = scenes.render_scene(name, size[0], size[1], ao_rays=1, dof_rays=dof_rays,
                                    aa_rays=16, measure_noise=False)
            coc = r.coc_px()
            truth = bench.tone_map(r.colour_dof)
            base = DOFSettings(method="lens", max_coc_px=float(np.abs(coc).max()) + 1.0)
            row = {"scene": name, "model": ", ".join(f"{k} {v}" for k, v in fields.items())}
            for key, f in (("psnr_tm_model", _with_files(fields, tmp)), ("psnr_tm_round", {})):
                from ..dof.lens import apply_lens_dof

                out = apply_lens_dof(r.colour_pinhole, r.depth_view, coc,
                                     dataclasses.replace(base, **f))
                row[key] = bench.psnr_from_mse(float(np.mean((bench.tone_map(out) - truth) ** 2)))
            rows.append(row)
    return rows


#: CoC (px) of the energy frame's highlights, and the lens base that scatters them at full
#: resolution (a frame whose CoCs are under 2 base has no coarse level).
ENERGY_COC_PX = 16.0
ENERGY_FULL_BASE = 16.0


def highlight_frame(height: int = 180, width: int = 320, coc: float = ENERGY_COC_PX):
    """A black background behind the focus (CoC +coc) with 3x3 px highlights (value 50) on a
    grid, alternately on the background and in front of the focus (-coc): (color RGB float32,
    depth, coc). (A far highlight amid in-focus pixels would be hidden by them: they are nearer.)
    The highlights stay a CoC inside the frame: a bokeh that crosses the edge is mirrored
    back, which keeps the light of symmetric shapes only (an asymmetric one, such as the star,
    is flipped there while the background's coverage is not full)."""
    color = np.zeros((height, width, 3), np.float32)
    cocs = np.full((height, width), coc, np.float32)
    step = int(2 * coc)
    n = 0
    for y in range(step // 2, height - int(coc) + 1, step):
        for x in range(step // 2, width - int(coc) + 1, step):
            color[y - 1:y + 2, x - 1:x + 2] = (50.0, 40.0, 30.0)
            cocs[y - 1:y + 2, x - 1:x + 2] = coc if n % 2 == 0 else -coc
            n += 1
    depth = np.ones((height, width), np.float32)
    return color, depth, cocs


def vignetted_thin_lens_energy(qx, qy, r, amount, r_corner, step=0.05) -> float:
    """Slow reference (tests/test_lens_character.py, benchmarks/lens_energy.py): the light of
    a far point at (qx, qy) px from the frame centre (CoC 2 r)
    through the thin lens with the cat's eye's barrel whose pixels average the rays that pass
    (the ray caster's model): pixel p sees the point through aperture point u = (p - q) / r
    (unit disc) if u also passes the barrel, the unit disc displaced by -amount p / r_corner
    (p's own barrel), and p divides by its passing area (the lens of two unit discs)."""
    g = np.arange(-r - 1.0, r + 1.0 + 1e-9, step)
    px, py = np.meshgrid(qx + g, qy + g)
    ux, uy = (px - qx) / r, (py - qy) / r
    bx, by = -amount * px / r_corner, -amount * py / r_corner
    seen = (ux * ux + uy * uy <= 1.0) & ((ux - bx) ** 2 + (uy - by) ** 2 <= 1.0)
    d = np.minimum(np.hypot(bx, by), 2.0)
    area = 2.0 * np.arccos(d / 2.0) - d / 2.0 * np.sqrt(4.0 - d * d)
    return float((seen / (r * r * area)).sum() * step * step)


def energy_rows(apertures=ENERGY_APERTURES, base: DOFSettings | None = None) -> list[dict]:
    """Per aperture: the output's total light over the input's (mean of R, G, B) on
    :func:`highlight_frame`, at full resolution (base ENERGY_FULL_BASE) and with the default
    levels."""
    import tempfile

    from ..dof.lens import apply_lens_dof

    color, depth, coc = highlight_frame(coc=ENERGY_COC_PX)
    total = color.astype(np.float64).sum(axis=(0, 1))
    base = base or DOFSettings(method="lens")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, fields in apertures:
            row = {"aperture": label}
            for key, lens_base in (("energy_levels", base.lens_base_coc_px),
                                   ("energy_full", ENERGY_FULL_BASE)):
                s = dataclasses.replace(base, lens_base_coc_px=float(lens_base),
                                        **_with_files(fields, tmp))
                out = apply_lens_dof(color, depth, coc, s)
                row[key] = float((out.astype(np.float64).sum(axis=(0, 1)) / total).mean())
            if set(fields) == {"cats_eye"}:
                row["energy_reference"] = vignetted_frame_energy(color, coc, fields["cats_eye"])
            rows.append(row)
    return rows


def vignetted_frame_energy(color, coc, amount: float) -> float:
    """The light of :func:`highlight_frame` through the round thin lens with the cat's eye's
    barrel, over its input (the ray caster's model): each far highlight (CoC > 0) carries
    :func:`vignetted_thin_lens_energy` of its centre, each near one its own light."""
    h, w = coc.shape
    lit = color[..., 0] > 0
    inner = np.zeros_like(lit)
    inner[1:-1, 1:-1] = (lit[1:-1, 1:-1] & lit[:-2, 1:-1] & lit[2:, 1:-1] & lit[1:-1, :-2]
                         & lit[1:-1, 2:])
    r_corner = float(np.hypot(w / 2, h / 2))
    kept = [vignetted_thin_lens_energy(x + 0.5 - w / 2, y + 0.5 - h / 2, abs(coc[y, x]) / 2,
                                       amount, r_corner, step=0.1) if coc[y, x] > 0 else 1.0
            for y, x in zip(*np.nonzero(inner))]
    return float(np.mean(kept))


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


def lens_character_table(anamorphic: list[dict], energy: list[dict],
                         generated: list[dict] | None = None) -> str:
    """Markdown: the anamorphic scores, the generated scenes' scores, the energy per aperture."""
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
    if generated:
        lines += ["", "| generated scene (ray-caster truth) | lens model | lens DOF, model "
                  "(tone-mapped dB) | lens DOF, round | gain dB |", "|---|---|---|---|---|"]
        for r in generated:
            lines.append(f"| {r['scene']} | {r['model']} | {_fmt(r['psnr_tm_model'])} | "
                         f"{_fmt(r['psnr_tm_round'])} | "
                         f"{_fmt(r['psnr_tm_model'] - r['psnr_tm_round'])} |")
    lines += ["", "| aperture | energy out / in, default levels | full resolution "
              f"(base {ENERGY_FULL_BASE:g}) | the lens's own (thin lens with that aperture) |",
              "|---|---|---|---|"]
    for r in energy:
        lines.append(f"| {r['aperture']} | {r['energy_levels']:.4f} | {r['energy_full']:.4f} | "
                     f"{r.get('energy_reference', 1.0):.4f} |")
    return "\n".join(lines)
