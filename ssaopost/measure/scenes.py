"""Procedural reference scenes with exact ground truth for AO and DOF.

A small ray caster (:mod:`ssaopost._kernels.raycast`) renders analytic scenes (planes, spheres,
rotated boxes) through a pinhole camera: anti-aliased colour with procedural textures, planar
depth, camera-space normals and positions from the pixel-centre ray, the ground-truth AO at the
pixel-centre surface point (cosine-weighted hemisphere, hard cut-off at the AO distance: the
semantics of a path tracer's AO pass), and the same scene through a thin lens (the DOF ground
truth, with real partial occlusion).

Files are written in the layout of the Cycles reference scenes (``/work/shared/refscenes``):
``<scene>_pinhole.exr``, ``<scene>_dof.exr`` and ``<scene>.json`` with the same channel names,
header attributes and JSON keys, so one reader serves both.

Units are metres. World space is right-handed with +Z up (as in Blender); camera space is
right-handed, +X right, +Y up, looking down -Z.

Differences from the Cycles files, by design: AO, normals and position are *not* averaged over
the pixel (they come from the pixel-centre point, the same point the depth describes), so there
is no silhouette band to leave out when scoring; the pixel filter is a 1 px box, not
Blackman-Harris; the beauty is direct light only (sun with hard shadows + a hemispherical
ambient term), which keeps it view-independent so the thin-lens image is exactly the defocus of
the pinhole one.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from .._kernels import raycast as rk
from ..errors import OutputError, SettingsError
from ..geometry.camera import Camera
from ..io import exr

#: Depth written for "no geometry", as in the Cycles reference files.
SKY_DEPTH_VALUE = 1.0e10

# Default sample counts (each a perfect square: k x k strata). Measured at 640x360 (two seeds,
# sigma = RMS difference / sqrt 2): 576 AO rays give AO sigma 0.0007-0.0031 over the catalogue,
# below the Cycles references' 0.005-0.007; 256 aperture samples give DOF colour sigma
# 0.0007-0.0042 (Cycles: 0.008-0.012). One scene renders in 15-60 s on 2 shared cores.
DEFAULT_AO_RAYS = 576
DEFAULT_DOF_RAYS = 256
DEFAULT_AA_RAYS = 64

_TEXTURES = {"solid": rk.TEX_SOLID, "checker": rk.TEX_CHECKER, "bricks": rk.TEX_BRICKS,
             "tiles": rk.TEX_TILES, "noise": rk.TEX_NOISE}


# ----------------------------------------------------------------------------- scene data

@dataclass(frozen=True)
class Material:
    """Diffuse material. ``texture``: solid | checker | bricks | tiles | noise.

    checker: 3-D checker of cell ``scale`` alternating albedo/albedo2. bricks: bricks ``scale``
    wide and 0.4 ``scale`` high, mortar (albedo2) fraction ``param``, per-brick brightness
    variation. tiles: square tiles of ``scale`` with grout fraction ``param``. noise: two-octave
    value noise of feature size ``scale`` between albedo and albedo2, contrast ``param``.
    """

    albedo: tuple
    albedo2: tuple = (0.0, 0.0, 0.0)
    texture: str = "solid"
    scale: float = 1.0
    param: float = 0.0


@dataclass(frozen=True)
class Plane:
    point: tuple
    normal: tuple
    material: str


@dataclass(frozen=True)
class Sphere:
    centre: tuple
    radius: float
    material: str


@dataclass(frozen=True)
class Box:
    """Box of ``half_extents`` about ``centre``, rotated by XYZ Euler angles (degrees):
    world = Rz @ Ry @ Rx @ local (Blender's default order)."""

    centre: tuple
    half_extents: tuple
    material: str
    rotation_deg: tuple = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Lighting:
    sun_elevation_deg: float = 45.0
    sun_azimuth_deg: float = 30.0          # from +X towards +Y
    sun_rgb: tuple = (2.2, 2.0, 1.75)
    ambient_above: tuple = (0.30, 0.36, 0.45)
    ambient_below: tuple = (0.12, 0.11, 0.10)
    sky_zenith: tuple = (0.22, 0.40, 0.85)
    sky_horizon: tuple = (0.75, 0.82, 0.95)
    below_horizon: tuple = (0.25, 0.24, 0.22)


@dataclass(frozen=True)
class SceneSpec:
    """One catalogue entry: geometry, camera (look-at), lens and AO distance."""

    name: str
    description: str
    exercises: str
    materials: dict
    primitives: tuple
    eye: tuple
    target: tuple
    focal_length_mm: float
    fstop: float
    focus_point: tuple                      # world point whose planar depth is the focus distance
    ao_distance_m: float
    sensor_width_mm: float = 36.0
    lighting: Lighting = field(default_factory=Lighting)
    up: tuple = (0.0, 0.0, 1.0)
    aperture_ratio: float = 1.0             # Cycles' anamorphic ratio of the thin lens
    aperture_image: str | None = None       # a name of APERTURE_SHAPES: the aperture's picture
    cats_eye: float = 0.0                   # barrel stop (lens DOF --cats-eye's meaning)


def _fence_bars():
    bars = []
    for k in range(-6, 7):
        bars.append(Box((0.1 * k + 0.03, 1.0, 0.9), (0.008, 0.008, 0.9), "fence"))
    bars.append(Box((0.0, 1.0, 1.52), (0.75, 0.01, 0.012), "fence"))   # a thin horizontal rail
    return tuple(bars)


def _poles_and_wires():
    # poles 1-1.6 cm thick 0.9-1.8 m from the camera and wires 2-4 mm thick 0.8-1.6 m away,
    # some slanted: far thinner than their 12-25 px blur discs (most of a wire's pixels are
    # anti-aliased, part wire, part wall)
    out = []
    for x, y, half in ((-0.3, 0.9, 0.006), (-0.05, 1.15, 0.005), (0.3, 1.45, 0.008),
                       (0.62, 1.8, 0.006)):
        out.append(Box((x, y, 1.0), (half, half, 1.0), "pole"))
    for y, z, tilt, half, mat in ((0.8, 1.25, 3.0, 0.001, "wire"), (1.0, 1.42, 0.0, 0.0015, "wire"),
                                  (1.1, 0.95, -6.0, 0.001, "wire_light"),
                                  (1.3, 1.1, 8.0, 0.0015, "wire"),
                                  (1.6, 0.78, -14.0, 0.002, "wire_light")):
        out.append(Box((0.0, y, z), (1.2, half, half), mat, (0.0, tilt, 0.0)))
    return tuple(out)


def _receding_pillars():
    pillars = []
    for n, y in enumerate((1.5, 3.0, 6.0, 12.0, 24.0, 48.0, 96.0, 150.0)):
        half = 0.06 * y ** 0.75
        side = -1.0 if n % 2 == 0 else 1.0
        x = side * (0.25 + 0.22 * y)
        height = 0.4 * y ** 0.8
        pillars.append(Box((x, y, height), (half, half, height), "pillar", (0.0, 0.0, 15.0 * n)))
    return tuple(pillars)


def _column_rows():
    # two rows of square columns (0.5 m, 3.2 m tall) 2.5 m apart along +Y, the rows 2.15 m
    # apart; the first column's front face is 0.5 m from the eye
    cols = []
    for k in range(8):
        y = 0.75 + 2.5 * k
        cols.append(Box((-0.45, y, 1.6), (0.25, 0.25, 1.6), "column"))
        cols.append(Box((1.7, y + 1.25, 1.6), (0.25, 0.25, 1.6), "column"))
    return tuple(cols)


SCENES: dict = {
    "corner_contact": SceneSpec(
        name="corner_contact",
        description="A cube pushed into the corner of two walls, a rotated box, a sphere and a "
                    "small ball resting on a tiled floor; a small cube sits on the corner cube.",
        exercises="crevices and contact: wall-wall-floor corner, box-floor and box-wall creases, "
                  "sphere-plane contact, a rotated box",
        materials={
            "floor": Material((0.55, 0.52, 0.48), (0.20, 0.19, 0.18), "tiles", 0.25, 0.04),
            "wall_x": Material((0.70, 0.62, 0.52), (0.45, 0.40, 0.35), "noise", 0.15, 1.6),
            "wall_y": Material((0.62, 0.30, 0.22), (0.75, 0.72, 0.68), "bricks", 0.22, 0.08),
            "box": Material((0.30, 0.45, 0.70), (0.80, 0.80, 0.80), "checker", 0.1),
            "rbox": Material((0.75, 0.60, 0.25)),
            "sphere": Material((0.80, 0.25, 0.20), (0.95, 0.90, 0.85), "checker", 0.06),
            "ball": Material((0.85, 0.85, 0.80)),
        },
        primitives=(
            Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "floor"),
            Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), "wall_x"),
            Plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), "wall_y"),
            Box((0.2, 0.2, 0.2), (0.2, 0.2, 0.2), "box"),
            Box((0.2, 0.2, 0.47), (0.07, 0.07, 0.07), "rbox", (0.0, 0.0, 25.0)),
            Box((0.95, 0.40, 0.15), (0.15, 0.15, 0.15), "rbox", (0.0, 0.0, 30.0)),
            Sphere((0.65, 1.00, 0.18), 0.18, "sphere"),
            Sphere((0.47, 0.16, 0.06), 0.06, "ball"),
        ),
        eye=(1.75, 1.95, 0.95), target=(0.45, 0.45, 0.2),
        focal_length_mm=50.0, fstop=1.4, focus_point=(0.65, 1.0, 0.18), ao_distance_m=0.25,
        lighting=Lighting(sun_elevation_deg=50.0, sun_azimuth_deg=70.0),
    ),
    "grazing_floor": SceneSpec(
        name="grazing_floor",
        description="An open tiled floor seen from 0.3 m above at a grazing angle, a low curb "
                    "along it, a rotated box and a sphere in the distance, sky above the horizon.",
        exercises="flat floor at grazing incidence (AO must stay 1 on the open plane), a long "
                  "shallow crease (curb), horizon and sky",
        materials={
            "floor": Material((0.60, 0.58, 0.55), (0.18, 0.17, 0.16), "tiles", 0.5, 0.03),
            "curb": Material((0.45, 0.45, 0.48), (0.30, 0.30, 0.32), "noise", 0.05, 1.2),
            "box": Material((0.70, 0.35, 0.20), (0.90, 0.85, 0.75), "checker", 0.2),
            "sphere": Material((0.25, 0.55, 0.35)),
        },
        primitives=(
            Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "floor"),
            Box((-0.8, 15.0, 0.05), (0.12, 13.0, 0.05), "curb"),
            Box((1.4, 8.0, 0.4), (0.4, 0.4, 0.4), "box", (0.0, 0.0, 25.0)),
            Sphere((-2.2, 14.0, 0.7), 0.7, "sphere"),
        ),
        eye=(0.0, 0.0, 0.3), target=(0.0, 10.0, 0.12),
        focal_length_mm=35.0, fstop=2.8, focus_point=(1.4, 8.0, 0.4), ao_distance_m=0.5,
        lighting=Lighting(sun_elevation_deg=35.0, sun_azimuth_deg=120.0),
    ),
    "fence": SceneSpec(
        name="fence",
        description="A fence of thin vertical bars 1.2 m from the camera in front of a brick "
                    "wall 6.2 m away; the wall is in focus, the fence far out of focus.",
        exercises="thin out-of-focus foreground occluder over an in-focus textured background "
                  "(partial occlusion; the weakness of gather-based defocus)",
        materials={
            "floor": Material((0.35, 0.33, 0.30), (0.55, 0.52, 0.48), "noise", 0.3, 1.5),
            "wall": Material((0.65, 0.32, 0.22), (0.80, 0.78, 0.74), "bricks", 0.24, 0.08),
            "fence": Material((0.9, 0.9, 0.88)),
            "box": Material((0.25, 0.40, 0.70), (0.85, 0.85, 0.85), "checker", 0.15),
            "sphere": Material((0.80, 0.70, 0.20)),
        },
        primitives=(
            Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "floor"),
            Plane((0.0, 6.0, 0.0), (0.0, -1.0, 0.0), "wall"),
            Box((0.6, 5.6, 0.3), (0.3, 0.3, 0.3), "box", (0.0, 0.0, 20.0)),
            Sphere((-0.7, 3.5, 0.35), 0.35, "sphere"),
        ) + _fence_bars(),
        eye=(0.0, -0.2, 1.0), target=(0.0, 6.0, 0.95),
        focal_length_mm=50.0, fstop=1.4, focus_point=(0.0, 6.0, 1.0), ao_distance_m=0.3,
        lighting=Lighting(sun_elevation_deg=55.0, sun_azimuth_deg=-120.0),
    ),
    "poles": SceneSpec(
        name="poles",
        description="Thin poles (1-1.6 cm) and wires (2-4 mm, some slanted) 0.8-1.8 m from "
                    "the camera before a brick wall 6.2 m away; the wall is in focus, poles "
                    "and wires far out of focus (blur discs 12-25 px, many times their width).",
        exercises="thin blurred foreground over an in-focus textured background: the near "
                  "field's partial coverage and what it hides (the fence's bars are thicker)",
        materials={
            "floor": Material((0.35, 0.33, 0.30), (0.55, 0.52, 0.48), "noise", 0.3, 1.5),
            "wall": Material((0.65, 0.32, 0.22), (0.80, 0.78, 0.74), "bricks", 0.24, 0.08),
            "pole": Material((0.12, 0.12, 0.13)),
            "wire": Material((0.04, 0.04, 0.04)),
            "wire_light": Material((0.85, 0.85, 0.82)),
            "box": Material((0.25, 0.40, 0.70), (0.85, 0.85, 0.85), "checker", 0.15),
        },
        primitives=(
            Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "floor"),
            Plane((0.0, 6.0, 0.0), (0.0, -1.0, 0.0), "wall"),
            Box((-0.8, 5.6, 0.3), (0.3, 0.3, 0.3), "box", (0.0, 0.0, 20.0)),
        ) + _poles_and_wires(),
        eye=(0.0, -0.2, 1.05), target=(0.0, 6.0, 1.0),
        focal_length_mm=50.0, fstop=1.4, focus_point=(0.0, 6.0, 1.0), ao_distance_m=0.3,
        lighting=Lighting(sun_elevation_deg=50.0, sun_azimuth_deg=-110.0),
    ),
    "depth_range": SceneSpec(
        name="depth_range",
        description="A box 0.5 m in front of the camera, pillars receding from 1.5 m to 150 m "
                    "along a tiled plain, closed by a brick wall 200 m away.",
        exercises="large depth range (0.5 to 200 m): precision, depth-scaled radii, strong "
                  "near-field blur next to a far background",
        materials={
            "floor": Material((0.50, 0.48, 0.44), (0.22, 0.21, 0.20), "tiles", 1.0, 0.03),
            "wall": Material((0.60, 0.35, 0.25), (0.75, 0.72, 0.68), "bricks", 3.0, 0.06),
            "pillar": Material((0.70, 0.70, 0.72), (0.35, 0.40, 0.55), "checker", 0.5),
            "near": Material((0.80, 0.55, 0.20), (0.25, 0.20, 0.15), "checker", 0.05),
            "sphere": Material((0.30, 0.60, 0.80)),
        },
        primitives=(
            Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "floor"),
            Plane((0.0, 200.0, 0.0), (0.0, -1.0, 0.0), "wall"),
            Box((-0.12, 0.65, 0.39), (0.09, 0.15, 0.09), "near", (0.0, 0.0, 0.0)),
            Box((-0.12, 0.65, 0.15), (0.03, 0.03, 0.15), "near"),
            Sphere((3.0, 40.0, 2.5), 2.5, "sphere"),
        ) + _receding_pillars(),
        eye=(0.0, 0.0, 0.6), target=(0.0, 10.0, 0.45),
        focal_length_mm=35.0, fstop=2.0, focus_point=(0.25 + 0.22 * 3.0, 3.0, 0.6),
        ao_distance_m=1.0,
        lighting=Lighting(sun_elevation_deg=30.0, sun_azimuth_deg=150.0),
    ),
    "sky_objects": SceneSpec(
        name="sky_objects",
        description="A pedestal with a rotated cube (in focus, 4 m), a floating sphere at 1.8 m, "
                    "a tumbling box at 8.5 m and a thin bar, all against open sky (no ground).",
        exercises="sky pixels with no geometry (about two thirds of the frame), silhouettes "
                  "against the sky, rotated boxes, contact of the cube on the pedestal",
        materials={
            "pedestal": Material((0.60, 0.58, 0.55), (0.35, 0.33, 0.30), "noise", 0.1, 1.5),
            "cube": Material((0.80, 0.30, 0.20), (0.90, 0.85, 0.80), "checker", 0.1),
            "sphere": Material((0.25, 0.50, 0.80), (0.85, 0.85, 0.85), "checker", 0.05),
            "tumbler": Material((0.85, 0.70, 0.25)),
            "bar": Material((0.3, 0.3, 0.32)),
        },
        primitives=(
            Box((0.0, 0.0, 0.5), (0.35, 0.35, 0.5), "pedestal"),
            Box((0.0, 0.0, 1.2), (0.2, 0.2, 0.2), "cube", (0.0, 0.0, 35.0)),
            Sphere((-0.4, -2.2, 1.0), 0.15, "sphere"),
            Box((2.2, 4.0, 2.7), (0.4, 0.25, 0.5), "tumbler", (30.0, 20.0, 40.0)),
            Box((0.3, -1.2, 2.0), (0.9, 0.012, 0.012), "bar", (0.0, 0.0, 10.0)),
        ),
        eye=(0.0, -4.0, 0.8), target=(0.0, 0.0, 1.5),
        focal_length_mm=50.0, fstop=1.4, focus_point=(0.0, 0.0, 1.2), ao_distance_m=0.5,
        lighting=Lighting(sun_elevation_deg=40.0, sun_azimuth_deg=-60.0),
    ),
    "column_rows": SceneSpec(
        name="column_rows",
        description="Two rows of square columns on a tiled ground, seen from eye height (1.6 m) "
                    "along the rows; the nearest column, 0.5 m away, fills the left edge of "
                    "the frame.",
        exercises="vertical surfaces standing on a ground plane (the ground within R occludes "
                  "a column's lower half), a near surface leaving the frame whose visible part "
                  "is open (AO 1), sky behind the rows",
        materials={
            "ground": Material((0.50, 0.48, 0.44), (0.22, 0.21, 0.20), "tiles", 0.5, 0.03),
            "column": Material((0.72, 0.70, 0.66), (0.55, 0.52, 0.48), "noise", 0.2, 1.2),
        },
        primitives=(Plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "ground"),) + _column_rows(),
        eye=(0.0, 0.0, 1.6), target=(0.0, 10.0, 0.6),
        focal_length_mm=35.0, fstop=2.8, focus_point=(-0.45, 5.75, 1.0), ao_distance_m=1.0,
        lighting=Lighting(sun_elevation_deg=40.0, sun_azimuth_deg=160.0),
    ),
}


def _lamp_grid(depth_y: float, eye_z: float):
    # small square lamps facing the camera just before the wall, spread over the whole frame
    # (85 mm at 640 px: the frame is 2 x 2.64 m by 2 x 1.48 m at 12.45 m)
    out = []
    for row, z in enumerate((eye_z + 1.05, eye_z + 0.35, eye_z - 0.35, eye_z - 1.05)):
        for col in range(5):
            x = -2.2 + 1.1 * col + (0.25 if row % 2 else 0.0)
            out.append(Box((x, depth_y - 0.03, z), (0.025, 0.01, 0.025), "lamp"))
    return tuple(out)


#: Scenes for the lens-character figures (bench's "lens character" table and
#: benchmarks/lens_character.py), not part of the default bench catalogue: the lamps of
#: refscene bokeh_lights (emission 40 before a dark wall 12.45 m away, 85 mm f/1.4 focused at
#: 2.45 m: 30 px bokeh) as bright boxes lit by a uniform ambient term, rendered through a thin
#: lens of Cycles' aperture ratio 2 (refscene bokeh_anamorphic's lens).
LENS_SCENES: dict = {
    "bokeh_lamps_anamorphic": SceneSpec(
        name="bokeh_lamps_anamorphic",
        description="Small bright lamps spread over a dark wall 12.45 m away, a grey ball in "
                    "focus at 2.45 m; thin lens of aperture ratio 2 (oval bokeh).",
        exercises="isolated HDR highlights across the frame: bokeh shape (anamorphic ratio)",
        materials={
            "wall": Material((0.02, 0.018, 0.016)),
            "lamp": Material((40.0, 36.0, 30.0)),
            "ball": Material((0.5, 0.5, 0.5), (0.2, 0.2, 0.2), "checker", 0.05),
        },
        primitives=(Plane((0.0, 11.85, 0.0), (0.0, -1.0, 0.0), "wall"),
                    Sphere((0.0, 1.85, 1.2), 0.12, "ball")) + _lamp_grid(11.85, 1.25),
        eye=(0.0, -0.6, 1.25), target=(0.0, 11.85, 1.25),
        focal_length_mm=85.0, fstop=1.4, focus_point=(0.0, 1.85, 1.25), ao_distance_m=0.3,
        lighting=Lighting(sun_rgb=(0.0, 0.0, 0.0), ambient_above=(1.0, 1.0, 1.0),
                          ambient_below=(1.0, 1.0, 1.0)),
        aperture_ratio=2.0,
    ),
}


LENS_SCENES["bokeh_lamps_star"] = dataclasses.replace(
    LENS_SCENES["bokeh_lamps_anamorphic"], name="bokeh_lamps_star", aperture_ratio=1.0,
    aperture_image="star",
    description="The lamps of bokeh_lamps_anamorphic through a star-shaped aperture (the "
                "built-in aperture picture 'star', importance-sampled).",
    exercises="isolated HDR highlights: a custom aperture picture (--aperture-image)")
LENS_SCENES["bokeh_lamps_cats_eye"] = dataclasses.replace(
    LENS_SCENES["bokeh_lamps_anamorphic"], name="bokeh_lamps_cats_eye", aperture_ratio=1.0,
    cats_eye=1.0,
    description="The lamps of bokeh_lamps_anamorphic, round aperture, clipped by a barrel "
                "stop (cat's eye 1: a disc displaced one radius at the corners).",
    exercises="isolated HDR highlights across the frame: optical vignetting (--cats-eye)")


# ----------------------------------------------------------------------------- flattening

def _rotation_xyz(deg):
    rx, ry, rz = (math.radians(float(a)) for a in deg)
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    mx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    my = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    mz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return mz @ my @ mx


def scene_arrays(spec: SceneSpec):
    """Flatten a scene to the kernels' tables: (prims, materials, env), float64."""
    names = list(spec.materials)
    mats = np.zeros((len(names), rk.MAT_STRIDE), np.float64)
    for r, name in enumerate(names):
        m = spec.materials[name]
        if m.texture not in _TEXTURES:
            raise SettingsError(f"scene {spec.name}: material {name}", m.texture,
                                "texture must be one of " + ", ".join(_TEXTURES))
        mats[r, 0:3] = m.albedo
        mats[r, 3:6] = m.albedo2
        mats[r, 6] = _TEXTURES[m.texture]
        mats[r, 7] = m.scale
        mats[r, 8] = m.param
    prims = np.zeros((len(spec.primitives), rk.PRIM_STRIDE), np.float64)
    for r, p in enumerate(spec.primitives):
        prims[r, 1] = names.index(p.material)
        if isinstance(p, Plane):
            n = np.asarray(p.normal, np.float64)
            prims[r, 0] = rk.PLANE
            prims[r, 2:5] = p.point
            prims[r, 5:8] = n / np.linalg.norm(n)
            prims[r, 17] = np.inf
        elif isinstance(p, Sphere):
            prims[r, 0] = rk.SPHERE
            prims[r, 2:5] = p.centre
            prims[r, 5] = p.radius
            prims[r, 17] = p.radius * (1.0 + 1e-9)
        elif isinstance(p, Box):
            prims[r, 0] = rk.BOX
            prims[r, 2:5] = p.centre
            prims[r, 5:8] = p.half_extents
            prims[r, 8:17] = _rotation_xyz(p.rotation_deg).ravel()
            prims[r, 17] = float(np.linalg.norm(p.half_extents)) * (1.0 + 1e-9)
        else:
            raise TypeError(f"unknown primitive {p!r}")
    lt = spec.lighting
    el, az = math.radians(lt.sun_elevation_deg), math.radians(lt.sun_azimuth_deg)
    env = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el),
                    *lt.sun_rgb, *lt.ambient_above, *lt.ambient_below, *lt.sky_zenith,
                    *lt.sky_horizon, *lt.below_horizon], np.float64)
    assert env.shape == (rk.ENV_SIZE,)
    return prims, mats, env


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-to-world 4x4 (column vectors, p_world = M @ p_cam) of a camera at ``eye``
    looking at ``target``: camera +X right, +Y up, -Z forward."""
    eye = np.asarray(eye, np.float64)
    fwd = np.asarray(target, np.float64) - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, np.asarray(up, np.float64))
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, fwd)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, cam_up, -fwd, eye
    return m


def _strata(option, n):
    k = math.isqrt(int(n)) if isinstance(n, int) and not isinstance(n, bool) and n > 0 else 0
    if k < 1 or k * k != n:
        raise SettingsError(option, n, "must be a positive perfect square (k x k strata), "
                            "e.g. 64, 256, 576, 1024")
    return k


# ----------------------------------------------------------------------------- rendering

@dataclass
class RenderedScene:
    """Everything one scene render produced (arrays float32, camera space where it applies)."""

    spec: SceneSpec
    camera: Camera
    cam_to_world: np.ndarray          # (4, 4) float64
    colour_pinhole: np.ndarray        # (H, W, 3)
    colour_dof: np.ndarray            # (H, W, 3)
    depth_view: np.ndarray            # (H, W) planar, +inf = sky
    normal_view: np.ndarray           # (H, W, 3) unit, 0 for sky
    position_view: np.ndarray         # (H, W, 3) 0 for sky
    ao: np.ndarray                    # (H, W) ground truth, 0 for sky
    focus_distance: float             # planar, metres
    aperture_radius: float            # metres: f / (2 N)
    samples: dict                     # ao_rays, dof_rays, aa_rays, seed
    timings: dict                     # seconds per pass
    noise: dict = field(default_factory=dict)   # two-seed statistics (empty if not measured)

    @property
    def sky(self) -> np.ndarray:
        return ~np.isfinite(self.depth_view)

    def coc_px(self) -> np.ndarray:
        """Blur-disc diameter in pixels of the thin lens (aperture diameter f/N), sky at inf."""
        a = 2.0 * self.aperture_radius
        with np.errstate(divide="ignore"):
            inv = np.where(self.sky, 0.0, 1.0 / self.depth_view.astype(np.float64))
        return (a * self.camera.f_px * np.abs(1.0 / self.focus_distance - inv)).astype(np.float32)


def render_scene(name, width: int = 640, height: int = 360, *, ao_rays: int = DEFAULT_AO_RAYS,
                 dof_rays: int = DEFAULT_DOF_RAYS, aa_rays: int = DEFAULT_AA_RAYS, seed: int = 0,
                 measure_noise: bool = True) -> RenderedScene:
    """Render one catalogue scene (a name from :data:`SCENES` or a :class:`SceneSpec`).

    ``ao_rays``/``dof_rays``/``aa_rays`` are perfect squares: AO rays per pixel, thin-lens
    samples per pixel, pinhole anti-aliasing samples per pixel. ``measure_noise`` renders AO,
    pinhole and DOF colour a second time with ``seed + 1`` and fills :attr:`RenderedScene.noise`
    (sigma of one render = RMS difference / sqrt 2), roughly doubling the time.
    """
    if isinstance(name, str) and name not in SCENES and name not in LENS_SCENES:
        raise SettingsError("scene", name, "must be one of " + ", ".join(SCENES))
    spec = (SCENES.get(name) or LENS_SCENES[name]) if isinstance(name, str) else name
    for opt, v in (("width", width), ("height", height)):
        if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= 16384:
            raise SettingsError(opt, v, "must be an integer from 1 to 16384")
    k_ao = _strata("ao_rays", ao_rays)
    k_dof = _strata("dof_rays", dof_rays)
    k_aa = _strata("aa_rays", aa_rays)
    prims, mats, env = scene_arrays(spec)
    m = look_at(spec.eye, spec.target, spec.up)
    f_px = spec.focal_length_mm / spec.sensor_width_mm * width
    cam = Camera(width, height, float(f_px), 0.5 * width, 0.5 * height,
                 float(spec.focal_length_mm), float(spec.sensor_width_mm),
                 {"focal_length_mm": "scene", "sensor_width_mm": "scene"})
    focus = float(np.dot(np.asarray(spec.focus_point, np.float64) - m[:3, 3], -m[:3, 2]))
    lens_radius = spec.focal_length_mm * 1e-3 / (2.0 * spec.fstop)
    timings = {}

    t0 = time.perf_counter()
    depth, normal_view, position_view, point_world, normal_world, prim_index = rk.empty_gbuffer(height, width)
    rk.render_gbuffer(prims, m, cam.f_px, cam.cx, cam.cy, depth, normal_view, position_view,
                      point_world, normal_world, prim_index)
    timings["gbuffer_s"] = time.perf_counter() - t0

    def ao_pass(s):
        out = np.empty((height, width), np.float32)
        rk.ambient_occlusion(prims, point_world, normal_world, prim_index, m[:3, 3].copy(),
                             float(spec.ao_distance_m), k_ao, s, out)
        return out

    cdf_rows, cdf_cols = aperture_cdf(spec.aperture_image)
    barrel = barrel_stop(spec.cats_eye, lens_radius, cam)

    def colour_pass(radius, strata, s):
        out = np.empty((height, width, 3), np.float32)
        rk.render_colour(prims, mats, env, m, cam.f_px, cam.cx, cam.cy, float(radius),
                         focus if radius > 0 else 1.0, strata, s, out, float(spec.aperture_ratio),
                         cdf_rows, cdf_cols, *(barrel if radius > 0 else (0.0, 0.0)))
        return out

    t0 = time.perf_counter()
    ao = ao_pass(seed)
    timings["ao_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    pinhole = colour_pass(0.0, k_aa, seed)
    timings["pinhole_colour_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    dof = colour_pass(lens_radius, k_dof, seed)
    timings["dof_colour_s"] = time.perf_counter() - t0
    timings["total_s"] = sum(timings.values())

    noise = {}
    if measure_noise:
        t0 = time.perf_counter()
        geometry = prim_index >= 0
        noise["ao_pass"] = _diff_stats(ao, ao_pass(seed + 1), geometry)
        noise["pinhole_beauty_rgb"] = _diff_stats(pinhole, colour_pass(0.0, k_aa, seed + 1))
        noise["dof_beauty_rgb"] = _diff_stats(dof, colour_pass(lens_radius, k_dof, seed + 1))
        noise["pinhole_beauty_mean"] = float(pinhole.mean())
        noise["dof_beauty_mean"] = float(dof.mean())
        timings["noise_second_seed_s"] = time.perf_counter() - t0

    return RenderedScene(
        spec=spec, camera=cam, cam_to_world=m, colour_pinhole=pinhole, colour_dof=dof,
        depth_view=depth, normal_view=normal_view, position_view=position_view, ao=ao,
        focus_distance=focus, aperture_radius=lens_radius,
        samples={"ao_rays": ao_rays, "dof_rays": dof_rays, "aa_rays": aa_rays, "seed": seed},
        timings=timings, noise=noise)


def aperture_shape(name: str, n: int = 64) -> np.ndarray:
    """A built-in aperture picture (n x n float32, 1 open, row 0 at the top), 4x4
    supersampled: 'star' (five points, one up)."""
    if name not in APERTURE_SHAPES:
        raise SettingsError("aperture image", name, "must be one of " + ", ".join(APERTURE_SHAPES))
    k = 4
    c = (np.arange(n * k) + 0.5) / (n * k) * 2.0 - 1.0
    u, v = np.meshgrid(c, -c)                      # x right, y up
    mask = APERTURE_SHAPES[name](u, v).astype(np.float32)
    return mask.reshape(n, k, n, k).mean(axis=(1, 3))


APERTURE_SHAPES = {
    "star": lambda u, v: np.hypot(u, v) < 0.4 + 0.58 * np.abs(np.cos(2.5 * (np.arctan2(v, u) - np.pi / 2))) ** 3,
}


def aperture_cdf(name):
    """Cumulative distributions (rows, then columns per row) of a built-in aperture picture for
    the ray caster's importance sampling; (1,) and (1, 1) zeros for the round aperture."""
    if name is None:
        return np.zeros(1), np.zeros((1, 1))
    m = aperture_shape(name).astype(np.float64)
    rows = m.sum(axis=1)
    cdf_rows = np.concatenate([[0.0], np.cumsum(rows)]) / rows.sum()
    cols = np.cumsum(m, axis=1)
    cdf_cols = np.concatenate([np.zeros((m.shape[0], 1)), cols], axis=1)
    cdf_cols /= np.maximum(cols[:, -1:], 1e-300)
    return cdf_rows, np.ascontiguousarray(cdf_cols)


def barrel_stop(amount: float, lens_radius: float, cam: Camera) -> tuple:
    """(distance, radius) of the barrel stop that gives the lens DOF's ``--cats-eye AMOUNT``:
    a stop of the aperture's radius at a distance d in front of it clips the rays of image
    point p (camera units p / f_px) to the aperture points within its radius of -d p (for a
    point at infinity; a point at depth Z: d / (1 - d / Z), 1 % more at Z = 12 m, d = 0.12 m),
    i.e. a disc displaced by AMOUNT radii at the frame's corner: d = AMOUNT r f_px / r_corner.
    (0, 0) when AMOUNT is 0."""
    if amount <= 0.0:
        return (0.0, 0.0)
    r_corner = math.hypot(0.5 * cam.width, 0.5 * cam.height)
    return (float(amount * lens_radius * cam.f_px / r_corner), float(lens_radius))


def _diff_stats(a, b, mask=None) -> dict:
    d = np.abs(a.astype(np.float64) - b.astype(np.float64))
    rms = float(np.sqrt(np.mean(d * d)))
    out = {"rms_diff": rms, "max_abs_diff": float(d.max()),
           "p99_abs_diff": float(np.percentile(d, 99)),
           "per_render_sigma_estimate": rms / math.sqrt(2.0)}
    if mask is not None and mask.any():
        dm = d[mask]
        out["per_render_sigma_estimate_geometry_only"] = float(np.sqrt(np.mean(dm * dm)) / math.sqrt(2.0))
    return out


# ----------------------------------------------------------------------------- writing

def _header(r: RenderedScene) -> dict:
    cam = r.camera
    return {
        "camera:model": "perspective pinhole (thin-lens parameters below are for the DOF render)",
        "camera:convention": "right-handed, +X right, +Y up, looks down -Z; camera:to_world is "
                             "row-major with column vectors (p_world = M * p_cam)",
        "camera:focal_length_mm": float(cam.focal_length_mm),
        "camera:sensor_width_mm": float(cam.sensor_width_mm),
        "camera:sensor_height_mm": float(cam.sensor_width_mm * cam.height / cam.width),
        "camera:sensor_fit": "horizontal",
        "camera:fov_h": float(2.0 * math.atan(0.5 * cam.width / cam.f_px)),
        "camera:fov_v": float(2.0 * math.atan(0.5 * cam.height / cam.f_px)),
        "camera:fov_units": "radians",
        "camera:focal_length_px": float(cam.f_px),
        "camera:principal_point_x_px": float(cam.cx),
        "camera:principal_point_y_px": float(cam.cy),
        "camera:focus_distance": float(r.focus_distance),
        "camera:fstop": float(r.spec.fstop),
        "camera:aperture_radius_m": float(r.aperture_radius),
        "camera:aperture_blades": 0,
        "camera:to_world": tuple(float(v) for v in r.cam_to_world.ravel()),
        "depth:background": SKY_DEPTH_VALUE,
        "depth:convention": "planar (view-space Z distance along the optical axis, metres)",
        "normal:space": "camera (view) space, unit length, background 0",
        "position:space": "camera (view) space, metres, background 0",
        "ao:distance_m": float(r.spec.ao_distance_m),
        "ao:semantics": "ground truth at the pixel-centre point: cosine-weighted hemisphere, "
                        "1 = no hit within ao:distance_m, sky 0",
        "lab:scene": r.spec.name,
        "lab:renderer": "ssaopost.measure.scenes (numba ray caster)",
        "lab:seed": int(r.samples["seed"]),
        "lab:units": "metres",
    }


def _stats_json(r: RenderedScene) -> dict:
    sky = r.sky
    geo = ~sky
    depth = r.depth_view[geo].astype(np.float64)
    coc = r.coc_px()[geo].astype(np.float64)
    a_fpx = 2.0 * r.aperture_radius * r.camera.f_px
    return {
        "depth": {
            "n_hit_pixels": int(geo.sum()), "n_background_pixels": int(sky.sum()),
            "sky_fraction": float(sky.mean()),
            "depth_min": float(depth.min()) if depth.size else None,
            "depth_max": float(depth.max()) if depth.size else None,
            "depth_p01": float(np.percentile(depth, 1)) if depth.size else None,
            "depth_p99": float(np.percentile(depth, 99)) if depth.size else None,
        },
        "coc": {
            "max_over_geometry": float(coc.max()) if coc.size else None,
            "p99_over_geometry": float(np.percentile(coc, 99)) if coc.size else None,
            "median_over_geometry": float(np.median(coc)) if coc.size else None,
            "background_infinity": float(a_fpx / r.focus_distance),
        },
        "ao": {"min": float(r.ao[geo].min()) if geo.any() else None,
               "mean": float(r.ao[geo].mean()) if geo.any() else None,
               "fraction_open": float((r.ao[geo] >= 1.0).mean()) if geo.any() else None},
    }


def scene_json(r: RenderedScene) -> dict:
    """The ``<scene>.json`` document (keys as in the Cycles reference scenes where they apply)."""
    cam, spec = r.camera, r.spec
    stats = _stats_json(r)
    return {
        "scene": spec.name,
        "description": spec.description,
        "exercises": spec.exercises,
        "renderer": "ssaopost.measure.scenes numba ray caster (analytic planes, spheres, rotated boxes)",
        "camera": {
            "resolution": [cam.width, cam.height],
            "pixel_aspect": 1.0,
            "focal_length_mm": cam.focal_length_mm,
            "sensor_width_mm": cam.sensor_width_mm,
            "sensor_height_mm_effective": cam.sensor_width_mm * cam.height / cam.width,
            "sensor_fit": "HORIZONTAL",
            "fov_h_rad": 2.0 * math.atan(0.5 * cam.width / cam.f_px),
            "fov_v_rad": 2.0 * math.atan(0.5 * cam.height / cam.f_px),
            "fov_h_deg": math.degrees(2.0 * math.atan(0.5 * cam.width / cam.f_px)),
            "fov_v_deg": math.degrees(2.0 * math.atan(0.5 * cam.height / cam.f_px)),
            "focal_length_px": cam.f_px,
            "principal_point_px": [cam.cx, cam.cy],
            "camera_to_world": r.cam_to_world.tolist(),
            "camera_to_world_convention": "4x4 row-major, column vectors: p_world = M @ [x_cam, "
                "y_cam, z_cam, 1]. Camera space is right-handed: +X right, +Y up, camera looks "
                "down -Z. World +Z up. Image row 0 is the TOP of the image; pixel (i, j) centre "
                "is at x = (i + 0.5 - W/2) / f_px * (-z), y = -(j + 0.5 - H/2) / f_px * (-z).",
            "eye_world": list(spec.eye), "target_world": list(spec.target),
        },
        "dof": {
            "focus_distance_m": r.focus_distance,
            "focus_point_world": list(spec.focus_point),
            "fstop": spec.fstop,
            "focal_length_mm": spec.focal_length_mm,
            "sensor_width_mm": spec.sensor_width_mm,
            "aperture_radius_m": r.aperture_radius,
            "aperture_blades": 0,
            "aperture_ratio": float(spec.aperture_ratio),
            "aperture_image": spec.aperture_image,
            "cats_eye": float(spec.cats_eye),
            "focus_plane": "planar (the lens focuses on the plane z_cam = -focus_distance)",
            "predicted_coc_diameter_px": {
                "model": "thin lens: (f/N) * f_px * |1/S - 1/z|, z planar (exact for this renderer)",
                **stats["coc"],
            },
        },
        "ao_distance_m": spec.ao_distance_m,
        "render_settings": {
            "ao_rays": r.samples["ao_rays"], "dof_samples": r.samples["dof_rays"],
            "pinhole_samples": r.samples["aa_rays"], "seed": r.samples["seed"],
            "noise_seed": r.samples["seed"] + 1 if r.noise else None,
            "sampling": "k x k jittered strata through the concentric disk (AO: lifted to the "
                        "cosine-weighted hemisphere; DOF: aperture); sub-pixel positions R2 with "
                        "a per-pixel shift; all from ssaopost._kernels.noise.pixel_random",
            "pixel_filter": "box 1 px",
            "shading": "diffuse: albedo * (sun * cos * hard shadow + hemispherical ambient); "
                       "sky: zenith-horizon gradient",
            "exr": "flat single part, ZIP; R,G,B,A half, other channels float32",
        },
        "conventions": {
            "depth": "planar view-space Z distance along the optical axis (metres), Z = -P_cam.z",
            "depth_background_value": SKY_DEPTH_VALUE,
            "depth_and_position_sampling": "one ray through the exact pixel centre",
            "normal_space": "camera space, unit length, from the pixel-centre ray (not averaged), "
                            "facing the camera; background 0",
            "position_space": "camera space (metres), pixel-centre ray; background 0",
            "ao": "ground truth at the pixel-centre surface point: fraction of cosine-weighted "
                  "hemisphere directions with no hit closer than ao_distance_m; not albedo "
                  "weighted; background 0; not averaged over the pixel (no silhouette dilution)",
            "beauty": "scene-linear radiance, 1 px box filter; alpha 1 everywhere (sky visible)",
        },
        "checks": stats,
        "noise_floor": {
            "method": "second render with seed + 1; stats of the per-pixel difference; "
                      "per_render_sigma_estimate = rms_diff / sqrt(2) over all pixels "
                      "(AO: also over geometry pixels only)",
            **r.noise,
        } if r.noise else None,
        "times": {k: round(v, 3) for k, v in r.timings.items()},
    }


def write_scene(rendered: RenderedScene, out_dir, *, overwrite: bool = True) -> dict:
    """Write ``<scene>_pinhole.exr``, ``<scene>_dof.exr`` and ``<scene>.json`` into ``out_dir``.

    Returns {"pinhole": path, "dof": path, "json": path}.
    """
    r = rendered
    out_dir = os.fspath(out_dir)
    if not os.path.isdir(out_dir):
        raise OutputError(out_dir, "output folder does not exist; create it first")
    name = r.spec.name
    h, w = r.depth_view.shape
    ones = np.ones((h, w), np.float32)
    depth = np.where(r.sky, np.float32(SKY_DEPTH_VALUE), r.depth_view).astype(np.float32)
    pin = {"R": r.colour_pinhole[:, :, 0], "G": r.colour_pinhole[:, :, 1],
           "B": r.colour_pinhole[:, :, 2], "A": ones, "Z": depth,
           "N.X": r.normal_view[:, :, 0], "N.Y": r.normal_view[:, :, 1],
           "N.Z": r.normal_view[:, :, 2], "P.X": r.position_view[:, :, 0],
           "P.Y": r.position_view[:, :, 1], "P.Z": r.position_view[:, :, 2], "AO": r.ao}
    half = {c: "half" for c in "RGBA"}
    header = _header(r)
    paths = {"pinhole": os.path.join(out_dir, f"{name}_pinhole.exr"),
             "dof": os.path.join(out_dir, f"{name}_dof.exr"),
             "json": os.path.join(out_dir, f"{name}.json")}
    exr.write_channels(paths["pinhole"], pin, attributes=header, formats=half, overwrite=overwrite)
    dof = {"R": r.colour_dof[:, :, 0], "G": r.colour_dof[:, :, 1], "B": r.colour_dof[:, :, 2],
           "A": ones}
    exr.write_channels(paths["dof"], dof, attributes={**header, "lab:dof": 1}, formats=half,
                       overwrite=overwrite)
    doc = scene_json(r)
    doc["files"] = {k: os.path.basename(v) for k, v in paths.items()}
    with exr.atomic_path(paths["json"], overwrite=overwrite, suffix=".json") as tmp:
        with open(tmp, "w") as fh:
            json.dump(doc, fh, indent=2, allow_nan=False)
            fh.write("\n")
    return paths


# ----------------------------------------------------------------------------- axial colour

#: A scene built to show axial chromatic aberration (``--axial-ca``): high-contrast black and
#: white checker boards before the focus (1.5 m, CoC about -10 px), at it (2.5 m) and behind
#: it (a wall at 7 m, about +9 px), neutral grey so that every fringe is the lens's.
AXIAL_CA_SCENE = SceneSpec(
    name="axial_edges",
    description="Black-and-white checker boards at 1.5 m (left, before the focus), 2.5 m "
                "(centre, in focus) and a checker wall at 7 m (behind the focus).",
    exercises="axial colour: fringes of high-contrast edges before and behind the focus",
    materials={
        "near": Material((0.92, 0.92, 0.92), (0.02, 0.02, 0.02), "checker", 0.12),
        "focus": Material((0.92, 0.92, 0.92), (0.02, 0.02, 0.02), "checker", 0.10),
        "wall": Material((0.92, 0.92, 0.92), (0.02, 0.02, 0.02), "checker", 0.45),
    },
    primitives=(
        Plane((0.0, 7.0, 0.0), (0.0, -1.0, 0.0), "wall"),
        Box((0.15, 2.5, 1.0), (0.35, 0.01, 0.4), "focus"),
        Box((-0.55, 1.5, 1.0), (0.3, 0.01, 0.25), "near"),
    ),
    eye=(0.0, 0.0, 1.0), target=(0.0, 7.0, 1.0),
    focal_length_mm=50.0, fstop=1.2, focus_point=(0.0, 2.5, 1.0), ao_distance_m=0.3,
    lighting=Lighting(sun_elevation_deg=60.0, sun_azimuth_deg=-100.0,
                      sun_rgb=(2.0, 2.0, 2.0), ambient_above=(0.4, 0.4, 0.4),
                      ambient_below=(0.2, 0.2, 0.2)),
)


def channel_focus_distances(focus_distance: float, shift: float) -> tuple[float, float, float]:
    """(red, green, blue) planar focus distances of axial colour ``shift`` (the model of
    :mod:`ssaopost.dof.axial_ca`: 1/S_red = (1 - shift/2)/S, 1/S_blue = (1 + shift/2)/S)."""
    s = float(focus_distance)
    return s / (1.0 - 0.5 * shift), s, s / (1.0 + 0.5 * shift)


def render_axial_truth(spec: SceneSpec = AXIAL_CA_SCENE, shift: float = 0.2, width: int = 640,
                       height: int = 360, *, dof_rays: int = DEFAULT_DOF_RAYS, seed: int = 0):
    """The thin lens with a focus distance per colour channel: ``(rendered, truth)``, where
    ``rendered`` is :func:`render_scene`'s result (its ``colour_dof`` the lens without axial
    colour) and ``truth`` (H, W, 3) each channel rendered through the lens focused at that
    channel's distance (:func:`channel_focus_distances`), with the same samples per pixel."""
    r = render_scene(spec, width, height, ao_rays=1, dof_rays=dof_rays, seed=seed,
                     measure_noise=False)
    k_dof = _strata("dof_rays", dof_rays)
    prims, mats, env = scene_arrays(spec)
    cam = r.camera
    truth = r.colour_dof.copy()
    for ch, focus in ((0, channel_focus_distances(r.focus_distance, shift)[0]),
                      (2, channel_focus_distances(r.focus_distance, shift)[2])):
        out = np.empty((height, width, 3), np.float32)
        # a round thin lens (ratio 1, no aperture picture, no barrel stop)
        rk.render_colour(prims, mats, env, r.cam_to_world, cam.f_px, cam.cx, cam.cy,
                         float(r.aperture_radius), float(focus), k_dof, seed, out, 1.0,
                         *aperture_cdf(None), 0.0, 0.0)
        truth[..., ch] = out[..., ch]
    return r, truth
