"""Regenerate the shipped sample(s) in samples/ with ssaopost's own ray caster.

    python tools/make_sample.py            # writes samples/fence.exr

The sample is a flat single-part EXR as a renderer would write it: R,G,B,A (half), Z (planar
depth, 1e10 for sky), N.X/N.Y/N.Z (camera-space normals), ZIP compressed, with the camera in
OpenEXR's standard attributes (pinholeFocalLength, sensorOverallDimensions, aperture, focus),
so ``ssaopost apply samples/fence.exr -o out.exr`` needs no camera flags.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ssaopost.io.exr import write_channels  # noqa: E402
from ssaopost.measure import scenes  # noqa: E402


def main(name: str = "fence", width: int = 640, height: int = 360) -> Path:
    r = scenes.render_scene(name, width, height, ao_rays=16, dof_rays=16, aa_rays=64,
                            measure_noise=False)
    depth = np.where(np.isfinite(r.depth_view), r.depth_view, scenes.SKY_DEPTH_VALUE)
    ch = {"R": r.colour_pinhole[..., 0], "G": r.colour_pinhole[..., 1],
          "B": r.colour_pinhole[..., 2], "A": np.ones_like(depth),
          "Z": depth, "N.X": r.normal_view[..., 0], "N.Y": r.normal_view[..., 1],
          "N.Z": r.normal_view[..., 2]}
    fmt = {c: "half" for c in "RGBA"}
    cam = r.camera
    attrs = {"pinholeFocalLength": float(cam.focal_length_mm),
             "sensorOverallDimensions": (float(cam.sensor_width_mm),
                                         float(cam.sensor_width_mm * height / width)),
             "aperture": float(r.spec.fstop),
             "focus": float(r.focus_distance),
             "ssaopost:sample": f"{name} scene from ssaopost.measure.scenes, regenerate: python tools/make_sample.py"}
    out = ROOT / "samples" / f"{name}.exr"
    write_channels(out, ch, formats=fmt, attributes=attrs, overwrite=True)
    return out


if __name__ == "__main__":
    print(main(*sys.argv[1:2]))
