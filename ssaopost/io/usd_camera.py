"""A USD camera as a camera source: ``--camera shot.usd:/World/cam``.

Reads a ``UsdGeom.Camera`` at each frame's time code (the frame number in the input's file
name; a name without one reads the earliest time sample), so a focus pull animated in the stage
drives the depth of field frame by frame. Needs ``usd-core`` (``pip install 'ssaopost[usd]'``).

Units, per the UsdGeom.Camera schema ("Units of Measure for Camera Properties"): focal length
and apertures are in tenths of a scene unit (millimetres on a centimetre stage), focus distance
and clipping range in scene units, scene unit = the stage's ``metersPerUnit`` (fallback 0.01).
So ``focal_length_mm = focalLength * 100 * metersPerUnit``; the focus distance is used as is
(the renders' depth is in the same scene units), and the stage's ``1 / metersPerUnit`` becomes
the DOF's ``units_per_metre`` unless that was set (:func:`with_stage_units`). An ``fStop`` of 0
(USD's "no depth of field") and a ``focusDistance`` of 0 give no value. The camera's transform
gives ``world_to_camera`` (USD cameras look down -Z with +Y up, as ssaopost's camera space).
"""

from __future__ import annotations

import dataclasses
import os
import re
import threading
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

_USD_SPEC = re.compile(r"^(?P<file>.+\.(?:usd|usda|usdc|usdz))(?::(?P<prim>/.*))?$", re.I)
INSTALL_HINT = "pip install 'ssaopost[usd]' (the usd-core package)"

_lock = threading.Lock()          # USD stages are opened once per process and read under it
_stages: dict = {}
_cameras: dict = {}               # spec -> (stage, UsdGeom.Camera), found once


@dataclass(frozen=True)
class UsdCameraSpec:
    """``file`` (a .usd/.usda/.usdc/.usdz layer) and ``prim`` (None: the stage's only camera)."""

    file: str
    prim: str | None

    def __str__(self):
        return self.file + (f":{self.prim}" if self.prim else "")


def parse_usd_camera(text) -> UsdCameraSpec | None:
    """``shot.usd:/World/cam`` (or ``shot.usd``) -> spec; None for anything else (a JSON file)."""
    if text is None:
        return None
    m = _USD_SPEC.match(os.fspath(text))
    if not m:
        return None
    return UsdCameraSpec(m.group("file"), m.group("prim") or None)


def _pxr():
    try:
        from pxr import Usd, UsdGeom
    except ImportError:
        raise InputError("--camera", f"reading a USD camera needs the USD library: {INSTALL_HINT}") from None
    return Usd, UsdGeom


def _camera(spec: UsdCameraSpec):
    """(stage, UsdGeom.Camera), the stage opened once per process. Raises InputError."""
    Usd, UsdGeom = _pxr()
    with _lock:
        if spec in _cameras:
            return _cameras[spec]
        stage = _stages.get(os.path.abspath(spec.file))
        if stage is None:
            if not os.path.isfile(spec.file):
                raise InputError(spec.file, "no such USD file; check --camera")
            reason = "unknown error"
            try:
                stage = Usd.Stage.Open(spec.file)
            except Exception as exc:  # pxr raises Tf.ErrorException with a multi-line text
                stage = None
                reason = " ".join(str(exc).split())[:200]
            if stage is None:
                raise InputError(spec.file, f"cannot open the USD stage: {reason}")
            _stages[os.path.abspath(spec.file)] = stage
        if spec.prim is None:
            cams = [p for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]
            if len(cams) != 1:
                have = ", ".join(str(p.GetPath()) for p in cams[:5]) or "none"
                raise InputError(spec.file, f"has {len(cams)} cameras ({have}); name one as "
                                 f"--camera {spec.file}:/path/to/camera")
            prim = cams[0]
        else:
            prim = stage.GetPrimAtPath(spec.prim)
            if not prim or not prim.IsValid():
                raise InputError(str(spec), f"no prim {spec.prim} in the stage; check --camera")
            if not prim.IsA(UsdGeom.Camera):
                raise InputError(str(spec), f"{spec.prim} is a {prim.GetTypeName() or 'typeless prim'}, "
                                 "not a UsdGeom.Camera")
        _cameras[spec] = stage, UsdGeom.Camera(prim)
        return _cameras[spec]


def check_usd_camera(spec: UsdCameraSpec) -> None:
    """Open the stage and find the camera now (before any frame). Raises InputError."""
    _camera(spec)


def meters_per_unit(spec: UsdCameraSpec) -> float:
    _Usd, UsdGeom = _pxr()
    stage, _cam = _camera(spec)
    with _lock:
        return float(UsdGeom.GetStageMetersPerUnit(stage))


def camera_from_usd(spec: UsdCameraSpec, time: float | None) -> dict:
    """Camera values (as :func:`ssaopost.io.metadata.camera_from_sidecar` gives them) of the USD
    camera at time code ``time`` (None: the earliest time sample). Raises InputError."""
    from .metadata import _Collector

    Usd, _UsdGeom = _pxr()
    stage, cam = _camera(spec)
    tc = Usd.TimeCode.EarliestTime() if time is None else Usd.TimeCode(float(time))
    where = f" ({os.path.basename(spec.file)}:{cam.GetPath()} at time {'earliest' if time is None else f'{time:g}'})"
    with _lock:
        mpu = float(_UsdGeom.GetStageMetersPerUnit(stage))
        projection = cam.GetProjectionAttr().Get(tc)
        focal = cam.GetFocalLengthAttr().Get(tc)
        h_ap = cam.GetHorizontalApertureAttr().Get(tc)
        fstop = cam.GetFStopAttr().Get(tc)
        focus = cam.GetFocusDistanceAttr().Get(tc)
        clip = cam.GetClippingRangeAttr().Get(tc)
        to_world = np.array(cam.ComputeLocalToWorldTransform(tc), dtype=np.float64)
    if projection not in (None, "perspective"):
        raise InputError(str(spec), f"the camera's projection is {projection}; ssaopost needs a "
                         "perspective camera")
    tenth_mm = 100.0 * mpu   # mm per tenth of a scene unit
    c = _Collector()
    if focal is not None:
        c.put("focal_length_mm", float(focal) * tenth_mm, f"USD focalLength{where}")
    if h_ap is not None:
        c.put("sensor_width_mm", float(h_ap) * tenth_mm, f"USD horizontalAperture{where}")
    if fstop is not None:
        c.put("fstop", float(fstop), f"USD fStop{where}")
    if focus is not None:
        c.put("focus_distance", float(focus), f"USD focusDistance{where}")
    if clip is not None:
        near, far = float(clip[0]), float(clip[1])
        if 0.0 < near < far:
            c.put("near", near, f"USD clippingRange{where}")
            c.put("far", far, f"USD clippingRange{where}")
    try:
        # Gf matrices act on row vectors (translation in the last row): transpose to columns
        c.put("world_to_camera", np.linalg.inv(to_world.T), f"USD camera transform{where}")
    except np.linalg.LinAlgError:
        pass
    out = c.result()
    out["_meters_per_unit"] = mpu
    return out


def with_stage_units(settings):
    """``settings`` with the DOF's ``units_per_metre`` from a USD camera's stage
    (1 / metersPerUnit) when it is left at its default 1; otherwise unchanged."""
    spec = parse_usd_camera(settings.camera.camera_file)
    if spec is None or settings.dof is None or settings.dof.units_per_metre != 1.0:
        return settings
    upm = 1.0 / meters_per_unit(spec)
    if upm == 1.0:
        return settings
    return dataclasses.replace(settings, dof=dataclasses.replace(settings.dof, units_per_metre=upm))
