"""Axial colour (``--axial-ca``): cost and error of the half-resolution difference.

Per scene (the nine Cycles refscenes when ../shared/refscenes is there, and the generated
``axial_edges``): one-thread CPU time (``time.process_time``, interleaved rounds, the fastest
of each) of the round lens DOF, of ``--axial-ca`` and of the exact per-channel run (three lens
DOFs), over the lens DOF's; tone-mapped PSNR (x / (1 + x) on both) of ``--axial-ca`` and of the
plain lens DOF against the exact per-channel run. On ``axial_edges`` also the PSNR of all three
against the ray-cast truth with a focus per channel (``ssaopost.measure.scenes.render_axial_truth``;
rendered once into --cache (in the temporary folder), 256 rays per pixel: a few minutes on two cores).

    python benchmarks/axial_ca.py [--refscenes ../shared/refscenes] [--shift 0.1 0.2]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
import time
from pathlib import Path

from ssaopost._kernels._jit import threads
from ssaopost.dof.axial_ca import axial_lens_dof, exact_axial_lens_dof
from ssaopost.dof.lens import apply_lens_dof
from ssaopost.dof.optics import LensConstants, coc_px
from ssaopost.measure import bench
from ssaopost.settings import DOFSettings


def psnr_tm(a, b) -> float:
    return bench.error_stats(bench.tone_map(a[..., :3]), bench.tone_map(b[..., :3]), 0.0)["psnr"]


def measure(color, depth, coc, settings, cinf, rounds):
    plain = dataclasses.replace(settings, axial_ca=0.0)
    runs = {"plain": lambda: apply_lens_dof(color, depth, coc, plain),
            "axial": lambda: axial_lens_dof(color, depth, coc, settings, cinf),
            "exact": lambda: exact_axial_lens_dof(color, depth, coc, settings, cinf)}
    outs = {k: f() for k, f in runs.items()}
    best = {k: math.inf for k in runs}
    for _ in range(rounds):
        for k, f in runs.items():
            t = time.process_time()
            f()
            best[k] = min(best[k], time.process_time() - t)
    return outs, best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = Path(__file__).resolve().parent.parent
    ap.add_argument("--refscenes", default=str(here.parent / "shared" / "refscenes"))
    ap.add_argument("--shift", type=float, nargs="+", default=[0.1, 0.2])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--rays", type=int, default=bench.AXIAL_BENCH_RAYS)
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "ssaopost-axial-cache"))
    args = ap.parse_args()
    print("| scene | SHIFT | channel offset px | axial / lens DOF | exact / lens DOF "
          "| PSNR axial vs exact | PSNR plain vs exact |")
    print("|---|---|---|---|---|---|---|")
    rows = []
    with threads(1):
        folder = Path(args.refscenes)
        names = bench.find_scenes(folder) if folder.is_dir() else []
        for name in names:
            sc = bench.load_scene(folder, name)
            lens = bench._lens(sc)
            coc = coc_px(sc.depth_view, lens)
            for shift in args.shift:
                s = DOFSettings(fstop=sc.fstop, focus_distance=sc.focus_distance,
                                max_coc_px=bench._bench_max_coc(sc), blades=sc.blades,
                                blade_rotation_deg=sc.blade_rotation_deg, axial_ca=shift)
                outs, best = measure(sc.color, sc.depth_view, coc, s, lens.coc_at_infinity_px,
                                     args.rounds)
                print(f"| {name} | {shift:g} | {0.5 * shift * lens.coc_at_infinity_px:.2f} "
                      f"| {best['axial'] / best['plain']:.2f}x | {best['exact'] / best['plain']:.2f}x "
                      f"| {psnr_tm(outs['axial'], outs['exact']):.2f} "
                      f"| {psnr_tm(outs['plain'], outs['exact']):.2f} |", flush=True)
        for shift in args.shift:
            d = bench.axial_truth(args.cache, shift=shift, dof_rays=args.rays)
            lens = LensConstants(float(d["aperture"]), float(d["f_px"]), float(d["focus"]), 64.0)
            coc = coc_px(d["depth"], lens)
            s = DOFSettings(focus_distance=float(d["focus"]), max_coc_px=64.0, axial_ca=shift)
            outs, best = measure(d["pinhole"], d["depth"], coc, s, lens.coc_at_infinity_px,
                                 args.rounds)
            print(f"| axial_edges | {shift:g} | {0.5 * shift * lens.coc_at_infinity_px:.2f} "
                  f"| {best['axial'] / best['plain']:.2f}x | {best['exact'] / best['plain']:.2f}x "
                  f"| {psnr_tm(outs['axial'], outs['exact']):.2f} "
                  f"| {psnr_tm(outs['plain'], outs['exact']):.2f} |", flush=True)
            rows.append((shift, {k: psnr_tm(o, d["truth"]) for k, o in outs.items()}))
    print()
    print("| axial_edges against the ray-cast truth | SHIFT | plain lens DOF | --axial-ca "
          "| exact per channel |")
    print("|---|---|---|---|---|")
    for shift, p in rows:
        print(f"| PSNR tone-mapped (dB) | {shift:g} | {p['plain']:.2f} | {p['axial']:.2f} "
              f"| {p['exact']:.2f} |")


if __name__ == "__main__":
    main()
