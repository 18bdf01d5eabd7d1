"""Why the lens DOF scores below the pinhole on a frame whose largest CoC is under 2 px.

On a Cycles scene (default `interior`, largest CoC 1.7 px) it prints, per CoC band, the share of
the frame, the PSNR excess of our DOF over the pinhole, and the Laplacian energy (the highest
frequencies: mostly the render's sample noise) of the thin-lens truth and of our output relative
to the pinhole, with the correlation of the truth's and the pinhole's Laplacians. It also
prints the PSNR of the pinhole blended with our output at a few weights.

    python benchmarks/dof_interior_noise.py REFSCENES_DIR [--scene interior]
    python benchmarks/dof_interior_noise.py --generated

``--generated`` is the control: the generated ``depth_range`` scene (ray-cast thin-lens truth
whose noise is independent of the pinhole's) stopped down to f/16 and f/8 (largest CoC 1.1
and 2.3 px), scored for our DOF at the true aperture and at half of it, and the pinhole.

Reads REFSCENES_DIR/<scene>_pinhole.exr, _dof.exr and .json (see ssaopost bench).
"""

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ssaopost.dof.optics import coc_px
from ssaopost.measure import bench


def laplacian(a):
    return (4 * a[1:-1, 1:-1] - a[:-2, 1:-1] - a[2:, 1:-1] - a[1:-1, :-2] - a[1:-1, 2:]).sum(-1)


def generated():
    import dataclasses

    from ssaopost.dof.lens import apply_lens_dof
    from ssaopost.dof.optics import LensConstants
    from ssaopost.measure import scenes
    from ssaopost.settings import DOFSettings

    base = scenes.SCENES["depth_range"]
    for fstop in (16.0, 8.0):
        scenes.SCENES["depth_range"] = dataclasses.replace(base, fstop=fstop)
        try:
            r = scenes.render_scene("depth_range", 320, 180, ao_rays=4, dof_rays=256, aa_rays=4,
                                    measure_noise=False)
        finally:
            scenes.SCENES["depth_range"] = base
        truth = r.colour_dof[..., :3].astype(np.float64)

        def psnr(a):
            return 10 * np.log10(1.0 / np.mean((a[..., :3] - truth) ** 2))

        lens = LensConstants(2 * r.aperture_radius, r.camera.f_px, r.focus_distance, 40.0)
        row = [f"depth_range f/{fstop:g}: largest CoC "
               f"{float(np.abs(coc_px(r.depth_view, lens)).max()):.2f} px"]
        for k in (1.0, 0.5):
            lk = dataclasses.replace(lens, aperture_world=lens.aperture_world * k)
            out = apply_lens_dof(r.colour_pinhole, r.depth_view, coc_px(r.depth_view, lk),
                                 DOFSettings(max_coc_px=40.0))
            row.append(f"ours at {k:g}x the aperture {psnr(out):.2f} dB")
        row.append(f"pinhole {psnr(r.colour_pinhole):.2f} dB")
        print(", ".join(row))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("refscenes", nargs="?")
    ap.add_argument("--scene", default="interior")
    ap.add_argument("--generated", action="store_true")
    args = ap.parse_args()
    if args.generated:
        generated()
        return
    if args.refscenes is None:
        ap.error("give REFSCENES_DIR or --generated")
    sc = bench.load_scene(args.refscenes, args.scene)
    lens_point = {p.quality: p for p in bench.method_points()
                  if p.effect == "dof" and p.method == "lens"}["base4"]   # the default
    ours = bench.dof_output(lens_point, sc)[..., :3].astype(np.float64)
    pin = sc.color[..., :3].astype(np.float64)
    truth = sc.dof_truth[..., :3].astype(np.float64)

    def psnr(a):
        return 10 * np.log10(1.0 / np.mean((a - truth) ** 2))

    print(f"{args.scene}: PSNR against the thin-lens render: ours {psnr(ours):.2f} dB, "
          f"pinhole {psnr(pin):.2f} dB")
    for w in (0.25, 0.5, 1.0):
        print(f"  pinhole + {w:g} x (ours - pinhole): {psnr(pin + w * (ours - pin)):.2f} dB")
    coc = np.abs(coc_px(sc.depth_view, bench._lens(sc)))
    excess = ((ours - truth) ** 2 - (pin - truth) ** 2).sum(-1)
    lp, lt, lo = laplacian(pin), laplacian(truth), laplacian(ours)
    cc = coc[1:-1, 1:-1]
    print("| CoC px | share | squared-error excess of ours | Laplacian energy truth/pinhole "
          "| ours/pinhole | corr(truth, pinhole) |")
    print("|---|---|---|---|---|---|")
    for lo_, hi in ((0, 0.5), (0.5, 1), (1, 1.5), (1.5, 2)):
        m = (coc >= lo_) & (coc < hi)
        mm = (cc >= lo_) & (cc < hi)
        if not mm.any():
            continue
        print(f"| {lo_:g}-{hi:g} | {m.mean():.2f} | {excess[m].sum():.3f} "
              f"| {np.mean(lt[mm] ** 2) / np.mean(lp[mm] ** 2):.3f} "
              f"| {np.mean(lo[mm] ** 2) / np.mean(lp[mm] ** 2):.3f} "
              f"| {np.corrcoef(lt[mm], lp[mm])[0, 1]:.3f} |")


if __name__ == "__main__":
    main()
