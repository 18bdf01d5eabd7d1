"""Lens character (issue 25): the aperture shapes against physical truth, their cost, and the
docs picture.

    python benchmarks/lens_character.py shape  [--scene-dir DIR] [--dof-rays 256]
    python benchmarks/lens_character.py score  [--scene-dir DIR]
    python benchmarks/lens_character.py cost   [--scene-dir DIR] [--rounds 5]
    python benchmarks/lens_character.py figure [--scene-dir DIR] [-o docs/lens_anamorphic.png]
    python benchmarks/lens_character.py figures [--size 480 270] [--dof-rays 144]

shape: the ray caster's thin lens with Cycles' aperture ratio 2 (ssaopost.measure.scenes'
``bokeh_lamps_anamorphic``: the lamps of refscene bokeh_lights, 85 mm f/1.4 focused at 2.45 m,
lamps 12.45 m away, 30 px bokeh) against Cycles' own render of that lens (refscene
bokeh_anamorphic): the second moments of every isolated lamp's bokeh (the pinhole lamp's own
moments, over the same window, subtracted), their ratio and their extent, beside the thin
lens's analytic values (a uniform disc of diameter c: c^2 / 16 per axis; the ratio divides x).

score: the "lens character" table of ``ssaopost bench`` (anamorphic against Cycles, round and
Blender's Defocus; energy of isolated highlights per aperture).

cost: CPU time (``time.process_time``, one kernel thread) of the lens DOF per frame on the
refscenes bokeh_anamorphic and bokeh_lights with each aperture, in interleaved rounds (fastest
kept), over the round aperture.

figure: crops of bokeh_anamorphic: pinhole, lens DOF round, lens DOF ratio 2, Cycles (truth),
Blender's Defocus; tone-mapped x / (1 + x), gamma 2.2; each title has the frame's tone-mapped
PSNR against Cycles.

figures: the same for the ray caster's star-aperture and cat's-eye lamp scenes (docs/lens_star.png,
docs/lens_cats_eye.png, beside --output): pinhole, lens DOF round, lens DOF with the model, the
ray caster's thin lens with the model (truth).

Needs the refscenes at ../shared/refscenes (or --scene-dir); figure needs matplotlib.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(HERE))

#: Bokeh window half-size (px) around a lamp: the 30 px bokeh and a margin.
WINDOW = 24


def _components(mask):
    lab = np.zeros(mask.shape, np.int64)
    n = 0
    h, w = mask.shape
    for y, x in zip(*np.nonzero(mask)):
        if lab[y, x]:
            continue
        n += 1
        stack = [(y, x)]
        lab[y, x] = n
        while stack:
            a, b = stack.pop()
            for u in range(max(a - 1, 0), min(a + 2, h)):
                for v in range(max(b - 1, 0), min(b + 2, w)):
                    if mask[u, v] and not lab[u, v]:
                        lab[u, v] = n
                        stack.append((u, v))
    return lab, n


def _window_moments(img, cy, cx, r):
    win = img[cy - r:cy + r + 1, cx - r:cx + r + 1].astype(np.float64)
    ring = np.concatenate([win[0], win[-1], win[:, 0], win[:, -1]])
    e = win - np.median(ring)          # unclipped: the noise averages out
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    s = e.sum()
    my, mx = (e * yy).sum() / s, (e * xx).sum() / s
    py, px = e.sum(axis=1), e.sum(axis=0)
    return {"vy": (e * (yy - my) ** 2).sum() / s, "vx": (e * (xx - mx) ** 2).sum() / s,
            "cxy": (e * (yy - my) * (xx - mx)).sum() / s,
            "h": int((py > 0.25 * py.max()).sum()), "w": int((px > 0.25 * px.max()).sum())}


def bokeh_moments(pinhole, dof, depth, far=10.0, r=WINDOW):
    """Per isolated far lamp (brightness > 5, depth > ``far``, nothing else within ``r`` px):
    (var_y, var_x, cov_xy, height, width) of its bokeh, the lamp's own moments subtracted."""
    lum = pinhole.max(axis=-1)
    lab, n = _components((lum > 5) & (depth > far))
    rows = []
    for k in range(1, n + 1):
        ys, xs = np.nonzero(lab == k)
        cy, cx = int(round(ys.mean())), int(round(xs.mean()))
        if cy < r or cx < r or cy + r >= depth.shape[0] or cx + r >= depth.shape[1]:
            continue
        box = (slice(cy - r, cy + r + 1), slice(cx - r, cx + r + 1))
        if (depth[box] < far).any() or len(np.unique(lab[box])) > 2:
            continue
        lamp = _window_moments(lum, cy, cx, r)
        b = _window_moments(dof.max(axis=-1), cy, cx, r)
        rows.append((b["vy"] - lamp["vy"], b["vx"] - lamp["vx"], b["cxy"], b["h"], b["w"]))
    return np.asarray(rows)


def cmd_shape(args):
    from ssaopost.measure import bench, scenes

    t0 = time.perf_counter()
    r = scenes.render_scene("bokeh_lamps_anamorphic", 640, 360, ao_rays=1,
                            dof_rays=args.dof_rays, aa_rays=16, measure_noise=False)
    ours = bokeh_moments(r.colour_pinhole, r.colour_dof, r.depth_view)
    coc = float(np.abs(r.coc_px()[r.depth_view > 10]).mean())
    sc = bench.load_scene(args.scene_dir, "bokeh_anamorphic")
    cyc = bokeh_moments(sc.color[..., :3], sc.dof_truth, sc.depth_view)
    ratio = scenes.LENS_SCENES["bokeh_lamps_anamorphic"].aperture_ratio
    print(f"ray caster render {time.perf_counter() - t0:.0f} s; lamp CoC {coc:.2f} px, ratio {ratio:g}")
    print("| bokeh of isolated lamps | lamps | var y px^2 | var x px^2 | sigma_y / sigma_x | "
          "cov xy | height px | width px |")
    print("|---|---|---|---|---|---|---|---|")
    print(f"| thin lens, analytic | - | {coc ** 2 / 16:.2f} | {coc ** 2 / 16 / ratio ** 2:.2f} | "
          f"{ratio:.3f} | 0 | - | - |")
    for name, m in (("ray caster (ssaopost.measure.scenes)", ours), ("Cycles (refscene)", cyc)):
        print(f"| {name} | {len(m)} | {m[:, 0].mean():.2f} +- {m[:, 0].std():.2f} | "
              f"{m[:, 1].mean():.2f} +- {m[:, 1].std():.2f} | "
              f"{np.sqrt(m[:, 0].mean() / m[:, 1].mean()):.3f} | {m[:, 2].mean():.2f} | "
              f"{m[:, 3].mean():.1f} | {m[:, 4].mean():.1f} |")


def cmd_score(args):
    from ssaopost.measure import lens_bench

    print(lens_bench.lens_character_table(lens_bench.anamorphic_rows([args.scene_dir]),
                                          lens_bench.energy_rows()))


APERTURES = (("round", {}), ("ratio 2", {"aperture_ratio": 2.0}),
             ("ratio 0.5", {"aperture_ratio": 0.5}), ("aperture image star", {"aperture_image": "star"}),
             ("cat's eye 1", {"cats_eye": 1.0}))


def cmd_cost(args):
    import tempfile

    from ssaopost._kernels._jit import threads
    from ssaopost.dof.lens import apply_lens_dof
    from ssaopost.dof.optics import coc_px
    from ssaopost.measure import bench, lens_bench
    from ssaopost.settings import DOFSettings

    tmp = tempfile.mkdtemp()
    print("| scene | aperture | CPU ms per frame (fastest of rounds) | over round |")
    print("|---|---|---|---|")
    with threads(1):
        for name in ("bokeh_anamorphic", "bokeh_lights"):
            sc = bench.load_scene(args.scene_dir, name)
            coc = coc_px(sc.depth_view, bench._lens(sc))
            base = DOFSettings(method="lens", fstop=sc.fstop, focus_distance=sc.focus_distance,
                               max_coc_px=bench._bench_max_coc(sc), blades=sc.blades,
                               blade_rotation_deg=sc.blade_rotation_deg)
            runs = [(label, dataclasses.replace(base, **lens_bench._with_files(f, tmp)))
                    for label, f in APERTURES]
            best = {label: float("inf") for label, _ in runs}
            for rnd in range(args.rounds + 1):
                for label, s in runs:
                    t = time.process_time()
                    apply_lens_dof(sc.color, sc.depth_view, coc, s)
                    if rnd:
                        best[label] = min(best[label], time.process_time() - t)
            for label, _ in runs:
                print(f"| {name} | {label} | {1e3 * best[label]:.1f} | "
                      f"{best[label] / best['round']:.2f} |")


def cmd_figure(args):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ssaopost.measure import bench
    from ssaopost.settings import DOFSettings

    sc = bench.load_scene(args.scene_dir, "bokeh_anamorphic")
    point = bench.Point("dof", "lens", bench.DEFAULT_LENS_QUALITY, DOFSettings(method="lens"))
    panels = [("pinhole", sc.color[..., :3]),
              ("lens DOF, round", bench.dof_output(point, dataclasses.replace(sc, aperture_ratio=1.0))),
              (f"lens DOF, ratio {sc.aperture_ratio:g}", bench.dof_output(point, sc)),
              ("Cycles, ratio 2 (truth)", sc.dof_truth),
              ("Blender Defocus", sc.blender_defocus)]
    crop = (slice(8, 136), slice(24, 264))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.2 * len(panels), 2.5))
    for ax, (title, img) in zip(axes, panels):
        tm = bench.tone_map(img[..., :3])
        if title not in ("pinhole", "Cycles, ratio 2 (truth)"):
            p = bench.psnr_from_mse(float(np.mean((tm - bench.tone_map(sc.dof_truth)) ** 2)))
            title += f"\n{p:.1f} dB tone-mapped"
        ax.imshow(np.clip(tm[crop], 0, 1) ** (1 / 2.2))
        ax.set_title(title, fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(args.output, dpi=110)
    print(f"wrote {args.output}")


def cmd_figures(args):
    """One picture per generated lens scene: pinhole, lens DOF round, lens DOF with the model,
    the ray caster's thin lens with the model (truth)."""
    import tempfile

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ssaopost.dof.lens import apply_lens_dof
    from ssaopost.measure import bench, lens_bench, scenes
    from ssaopost.settings import DOFSettings

    w, h = args.size
    with tempfile.TemporaryDirectory() as tmp:
        for (name, fields), png in zip(lens_bench.GENERATED, ("lens_star.png", "lens_cats_eye.png")):
            r = scenes.render_scene(name, w, h, ao_rays=1, dof_rays=args.dof_rays, aa_rays=16,
                                    measure_noise=False)
            coc = r.coc_px()
            base = DOFSettings(method="lens", max_coc_px=float(np.abs(coc).max()) + 1.0)
            truth = bench.tone_map(r.colour_dof)
            panels = [("pinhole", r.colour_pinhole)]
            for title, f in (("lens DOF, round", {}),
                             ("lens DOF, " + ", ".join(f"{k} {v}" for k, v in fields.items()),
                              lens_bench._with_files(fields, tmp))):
                out = apply_lens_dof(r.colour_pinhole, r.depth_view, coc,
                                     dataclasses.replace(base, **f))
                p = bench.psnr_from_mse(float(np.mean((bench.tone_map(out) - truth) ** 2)))
                panels.append((f"{title}\n{p:.1f} dB tone-mapped", out))
            panels.append(("ray caster, same lens (truth)", r.colour_dof))
            fig, axes = plt.subplots(1, len(panels), figsize=(3.4 * len(panels), 2.6))
            for ax, (title, img) in zip(axes, panels):
                ax.imshow(np.clip(bench.tone_map(img), 0, 1) ** (1 / 2.2))
                ax.set_title(title, fontsize=8)
                ax.axis("off")
            fig.tight_layout()
            path = Path(args.output).parent / png
            fig.savefig(path, dpi=100)
            plt.close(fig)
            print(f"wrote {path} ({w}x{h}, {args.dof_rays} aperture samples)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("shape", "score", "cost", "figure", "figures"))
    ap.add_argument("--scene-dir", default=str(HERE.parent / "shared" / "refscenes"))
    ap.add_argument("--dof-rays", type=int, default=256)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--size", type=int, nargs=2, default=(480, 270), metavar=("W", "H"),
                    help="figures: resolution of the generated scenes")
    ap.add_argument("-o", "--output", default=str(HERE / "docs" / "lens_anamorphic.png"))
    args = ap.parse_args(argv)
    {"shape": cmd_shape, "score": cmd_score, "cost": cmd_cost, "figure": cmd_figure,
     "figures": cmd_figures}[args.what](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
