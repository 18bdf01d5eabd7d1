"""The default GTAO on the generated scenes seen from other cameras, one setting against another.

    python benchmarks/ao_camera_variants.py [--set NAME=VALUE] [--size 320x180] [--rays 100]

Renders each scene of ``ssaopost.measure.scenes.SCENES`` (ray-cast AO truth) from its own
camera and from two moved ones (raised 0.8 m and shifted 0.3 m; lowered to half height,
shifted and turned), and the lens scenes, then scores the default AO with the module constant
``ssaopost.ao.gtao.NAME`` as it is and set to VALUE (for example
``--set BOUNDING_PLANE_MIN_FRACTION=0.1``). Plain PSNR over the scored pixels of the whole
frame and of the interior (scoring as ``ssaopost bench``); no reference noise is subtracted,
so both columns carry the same truth noise. Scenes the constant was not chosen on, for the
maintainers' "scenes we do not have".
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import ssaopost.ao.gtao as gtao  # noqa: E402
from ssaopost.measure import scenes  # noqa: E402
from ssaopost.measure.bench import ao_score_mask, error_stats, interior_mask  # noqa: E402
from ssaopost.settings import AOSettings  # noqa: E402


def variants():
    for name, spec in scenes.SCENES.items():
        eye = np.asarray(spec.eye, float)
        target = np.asarray(spec.target, float)
        yield name, spec
        yield name + "_high", dataclasses.replace(spec, eye=tuple(eye + (0.3, 0.0, 0.8)))
        yield name + "_low", dataclasses.replace(
            spec, eye=tuple(eye * (1.0, 1.0, 0.5) + (-0.4, 0.2, 0.0)),
            target=tuple(target + (0.3, 0.0, 0.0)))
    yield from scenes.LENS_SCENES.items()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", required=True, help="NAME=VALUE, a constant of ssaopost.ao.gtao")
    ap.add_argument("--size", default="320x180")
    ap.add_argument("--rays", type=int, default=100, help="AO rays per pixel of the truth")
    args = ap.parse_args(argv)
    name, value = args.set.split("=", 1)
    now = getattr(gtao, name)
    other = type(now)(value)
    w, h = (int(v) for v in args.size.split("x"))
    print(f"| scene | {name} = {other}: whole / interior PSNR dB | = {now} (now) | change |")
    print("|---|---|---|---|")
    worst = 0.0
    for label, spec in variants():
        r = scenes.render_scene(spec, w, h, ao_rays=args.rays, dof_rays=1, aa_rays=1,
                                measure_noise=False)
        mask = ao_score_mask(r.depth_view)
        got = []
        for v in (other, now):
            setattr(gtao, name, v)
            ao = gtao.compute_gtao(r.depth_view, r.normal_view, r.camera,
                                   AOSettings(radius=spec.ao_distance_m), spec.ao_distance_m).ao
            got.append((error_stats(ao, r.ao, 0.0, mask)["psnr"],
                        error_stats(ao, r.ao, 0.0, interior_mask(mask))["psnr"]))
        d = (got[1][0] - got[0][0], got[1][1] - got[0][1])
        worst = min(worst, *d)
        print(f"| {label} | {got[0][0]:.2f} / {got[0][1]:.2f} | {got[1][0]:.2f} / "
              f"{got[1][1]:.2f} | {d[0]:+.2f} / {d[1]:+.2f} |", flush=True)
    print(f"\nlargest loss of the present value: {worst:+.2f} dB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
