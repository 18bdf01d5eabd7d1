"""Camera data from EXR header attributes (and JSON sidecars), with where each value came from.

Conventions, in precedence order (the first convention that gives a value wins; flags always
override, a ``--camera`` sidecar overrides the header):

1. OpenEXR standard attributes: ``worldToCamera`` (Imath row-vector matrix into a left-handed
   camera space looking down +Z), ``worldToNDC`` (with ``worldToCamera`` gives the field of
   view), ``pinholeFocalLength`` / ``effectiveFocalLength`` / ``nominalFocalLength`` /
   ``focalLength`` (mm), ``sensorOverallDimensions`` (mm), ``aperture`` / ``fNumber``
   (f-number), ``focus`` (metres), ``screenWindowWidth`` (only when not the default 1).
2. Arnold: ``worldToCamera``, ``worldToNDC`` (as above), ``CameraFocalLength`` (mm),
   ``CameraFilmApertureHorizontal`` (mm; values under 4 are taken as inches, Maya's unit).
3. V-Ray: ``cameraFov`` (horizontal, degrees), ``cameraAperture`` (film width, mm),
   ``cameraFocalLength`` (mm), ``cameraFNumber``, ``cameraTargetDistance`` (focus, scene units),
   ``cameraTransform`` (camera to world, camera looking down -Z).
4. Redshift: ``rs/camera/fov`` (radians per Redshift's docs; values over pi taken as degrees),
   ``rs/camera/aperture`` (film width; under 4 taken as inches), ``rs/camera/FStop``,
   ``rs/camera/DOFFocusDistance`` (scene units), ``rs/camera/transform`` (camera to world).
5. Unreal Movie Render Queue: ``unreal/camera/<pass>/fov`` (horizontal degrees, widened by
   the overscan), ``overscanPercent``, ``focalLength``, ``sensorWidth`` (mm), ``fstop``,
   ``focalDistance`` (scene units, cm in Unreal).
6. Blender's stamp: ``Lens`` ("50.00 mm").

:func:`camera_from_header` returns a dict with the keys ``focal_length_mm``,
``sensor_width_mm``, ``fov_deg``, ``fstop``, ``focus_distance``, ``depth_kind``,
``world_to_camera`` (4x4 float64, column vectors, into ssaopost's camera space: +X right, +Y
up, looking down -Z) -- each present only when found -- plus ``_source`` (key -> where it came
from), ``_units`` (``focus_distance`` -> 'm' when the convention says metres) and ``_found``
(every value seen, also those overridden by an earlier convention, for ``ssaopost info``).
"""

from __future__ import annotations

import json
import math
import os
import re

import numpy as np

from ..errors import InputError
from .exr import ExrImage

#: Film apertures below this many units are inches (Maya stores film backs in inches; no CG
#: film back is narrower than 4 mm, no real one is wider than 4 in).
INCH_APERTURE_LIMIT = 4.0
#: Focus distances at or beyond this mean "not set" (V-Ray writes 1e18 for no target).
FOCUS_UNSET = 1.0e15

CAMERA_KEYS = ("focal_length_mm", "sensor_width_mm", "fov_deg", "fstop", "focus_distance",
               "depth_kind", "world_to_camera")

# Our camera space from a camera space looking down +Z (OpenEXR/RenderMan): flip Z.
_FLIP_Z = np.diag([1.0, 1.0, -1.0, 1.0])


def _num(v):
    if isinstance(v, str):
        m = re.match(r"\s*([-+0-9.eE]+)", v)
        if not m:
            return None
        v = m.group(1)
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _mm(v):
    if isinstance(v, str):
        m = re.match(r"\s*([0-9.]+)\s*(mm)?\s*$", v)
        return float(m.group(1)) if m else None
    return _num(v)


def _vec(v, n=None):
    """A flat float64 vector from a tuple/list/array/string of numbers, or None."""
    if v is None:
        return None
    if isinstance(v, str):
        parts = re.findall(r"[-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?", v)
        v = [float(p) for p in parts]
    try:
        arr = np.asarray(v, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        return None
    if arr.size == 0 or not np.all(np.isfinite(arr)) or (n is not None and arr.size != n):
        return None
    return arr


def _matrix(v):
    arr = _vec(v, 16)
    return None if arr is None else arr.reshape(4, 4)


def _column_form(m: np.ndarray) -> np.ndarray:
    """A 4x4 as a column-vector matrix (p' = M p): Imath stores row vectors (translation in
    the last row); a matrix with its translation in the last column is already column form."""
    last_row = np.abs(m[3, :3]).max()
    last_col = np.abs(m[:3, 3]).max()
    if last_col > 0 and last_row == 0:
        return m.copy()
    return m.T.copy()


def exr_world_to_camera(m_row) -> np.ndarray | None:
    """OpenEXR ``worldToCamera`` (row vectors, +Z forward) -> ours (column vectors, -Z forward)."""
    m = _matrix(m_row)
    if m is None:
        return None
    return _FLIP_Z @ m.T


def camera_to_world_inverse(m_any, *, looks_down_plus_z=False) -> np.ndarray | None:
    """A camera-to-world transform (either storage order) -> our world-to-camera."""
    m = _matrix(m_any)
    if m is None:
        return None
    c2w = _column_form(m)
    try:
        w2c = np.linalg.inv(c2w)
    except np.linalg.LinAlgError:
        return None
    # drop any scale from the rotation part so it maps normals as a rotation
    r = w2c[:3, :3]
    scale = np.linalg.norm(r, axis=1, keepdims=True)
    if np.any(scale == 0):
        return None
    w2c[:3, :] /= scale
    if looks_down_plus_z:
        w2c = _FLIP_Z @ w2c
    return w2c


def fov_from_ndc(world_to_camera_row, world_to_ndc_row) -> float | None:
    """Horizontal FOV in degrees across the display window from OpenEXR's two matrices."""
    w2c = _matrix(world_to_camera_row)
    w2n = _matrix(world_to_ndc_row)
    if w2c is None or w2n is None:
        return None
    try:
        proj = np.linalg.inv(w2c) @ w2n          # row vectors: p_ndc ~ p_cam @ proj
    except np.linalg.LinAlgError:
        return None

    def ndc(x, z):
        h = np.array([x, 0.0, z, 1.0]) @ proj
        return h[0] / h[3] if h[3] != 0 else math.nan

    d = ndc(1.0, 1.0) - ndc(0.0, 1.0)           # NDC per unit x at unit depth (z forward)
    if not math.isfinite(d) or d == 0:
        return None
    return math.degrees(2.0 * math.atan(0.5 / abs(d)))


def _inches_or_mm(v, what):
    if v is None or v <= 0:
        return None, what
    if v < INCH_APERTURE_LIMIT:
        return v * 25.4, f"{what} (read as inches)"
    return v, what


def _first_prefixed(attrs: dict, prefix: str, leaf: str, pass_name: str | None = None):
    """Value of ``<prefix><pass>/<leaf>``: the named pass, else 'FinalImage', else any pass."""
    hits = {}
    for name, value in attrs.items():
        if name.startswith(prefix) and name.endswith("/" + leaf):
            middle = name[len(prefix):-len(leaf) - 1]
            if "/" not in middle:
                hits[middle] = (name, value)
    if not hits:
        return None, None
    for key in (pass_name, "FinalImage"):
        if key in hits:
            return hits[key]
    return hits[sorted(hits)[0]]


class _Collector:
    def __init__(self):
        self.found: dict = {}
        self.source: dict = {}
        self.units: dict = {}
        self.seen: list = []

    def put(self, key, value, where, unit=None):
        if value is None:
            return
        if isinstance(value, float) and not (math.isfinite(value) and value > 0):
            return
        if key == "fov_deg" and not value < 180:   # no pinhole sees 180 degrees or more
            return
        shown = value.tolist() if isinstance(value, np.ndarray) else value
        self.seen.append({"key": key, "value": shown, "source": where,
                          "used": key not in self.found})
        if key not in self.found:
            self.found[key] = value
            self.source[key] = where
            if unit:
                self.units[key] = unit

    def result(self) -> dict:
        out = dict(self.found)
        out["_source"] = self.source
        out["_units"] = self.units
        out["_found"] = self.seen
        return out


def _openexr(c: _Collector, attrs: dict, where: str):
    w2c = attrs.get("worldToCamera")
    renderer = "Arnold" if ("CameraFocalLength" in attrs or any(k.startswith("arnold/") for k in attrs)) \
        else "EXR"
    if w2c is not None:
        c.put("world_to_camera", exr_world_to_camera(w2c), f"{renderer} worldToCamera{where}")
        fov = fov_from_ndc(w2c, attrs.get("worldToNDC"))
        if fov is not None:
            c.put("fov_deg", fov, f"{renderer} worldToNDC{where}")
    for name in ("pinholeFocalLength", "effectiveFocalLength", "nominalFocalLength", "focalLength"):
        if name in attrs:
            c.put("focal_length_mm", _num(attrs[name]), f"EXR {name}{where}")
    dims = _vec(attrs.get("sensorOverallDimensions"))
    if dims is not None and dims.size >= 1:
        c.put("sensor_width_mm", float(dims[0]), f"EXR sensorOverallDimensions{where}")
    for name, shown in (("fNumber", "fNumber"), ("aperture", "aperture"),
                        ("FNumber", "aperture (read by OpenImageIO as FNumber)")):
        if name in attrs:
            c.put("fstop", _num(attrs[name]), f"EXR {shown}{where}")
    if "focus" in attrs:
        f = _num(attrs["focus"])
        if f is not None and f < FOCUS_UNSET:
            c.put("focus_distance", f, f"EXR focus{where}", unit="m")
    sww = _num(attrs.get("screenWindowWidth"))
    if sww is not None and sww > 0 and abs(sww - 1.0) > 1e-6:
        # the screen window lies on the projection plane at unit distance
        c.put("fov_deg", math.degrees(2.0 * math.atan(0.5 * sww)), f"EXR screenWindowWidth{where}")


def _arnold(c: _Collector, attrs: dict, where: str):
    if "CameraFocalLength" in attrs:
        c.put("focal_length_mm", _num(attrs["CameraFocalLength"]), f"Arnold CameraFocalLength{where}")
    if "CameraFilmApertureHorizontal" in attrs:
        v, what = _inches_or_mm(_num(attrs["CameraFilmApertureHorizontal"]),
                                f"Arnold CameraFilmApertureHorizontal{where}")
        c.put("sensor_width_mm", v, what)


def _vray(c: _Collector, attrs: dict, where: str):
    if "cameraFov" in attrs:
        c.put("fov_deg", _num(attrs["cameraFov"]), f"V-Ray cameraFov{where}")
    if "cameraFocalLength" in attrs:
        c.put("focal_length_mm", _num(attrs["cameraFocalLength"]), f"V-Ray cameraFocalLength{where}")
    if "cameraAperture" in attrs:
        v, what = _inches_or_mm(_num(attrs["cameraAperture"]), f"V-Ray cameraAperture{where}")
        c.put("sensor_width_mm", v, what)
    if "cameraFNumber" in attrs:
        c.put("fstop", _num(attrs["cameraFNumber"]), f"V-Ray cameraFNumber{where}")
    if "cameraTargetDistance" in attrs:
        f = _num(attrs["cameraTargetDistance"])
        if f is not None and f < FOCUS_UNSET:
            c.put("focus_distance", f, f"V-Ray cameraTargetDistance{where}")
    if "cameraTransform" in attrs:
        c.put("world_to_camera", camera_to_world_inverse(attrs["cameraTransform"]),
              f"V-Ray cameraTransform{where}")


def _redshift(c: _Collector, attrs: dict, where: str):
    p = "rs/camera/"
    if p + "fov" in attrs:
        v = _num(attrs[p + "fov"])
        if v is not None and v > 0:
            if v <= math.pi:
                c.put("fov_deg", math.degrees(v), f"Redshift rs/camera/fov (radians){where}")
            else:
                c.put("fov_deg", v, f"Redshift rs/camera/fov (read as degrees){where}")
    ap = _vec(attrs.get(p + "aperture"))
    if ap is not None:
        v, what = _inches_or_mm(float(ap[0]), f"Redshift rs/camera/aperture{where}")
        c.put("sensor_width_mm", v, what)
    for name in ("FStop", "fstop", "fStop"):
        if p + name in attrs:
            c.put("fstop", _num(attrs[p + name]), f"Redshift rs/camera/{name}{where}")
    if p + "DOFFocusDistance" in attrs:
        c.put("focus_distance", _num(attrs[p + "DOFFocusDistance"]),
              f"Redshift rs/camera/DOFFocusDistance{where}")
    if p + "transform" in attrs:
        c.put("world_to_camera", camera_to_world_inverse(attrs[p + "transform"]),
              f"Redshift rs/camera/transform{where}")


def _unreal(c: _Collector, attrs: dict, where: str, pass_name=None):
    p = "unreal/camera/"
    name, fov = _first_prefixed(attrs, p, "fov", pass_name)
    if fov is not None:
        fov = _num(fov)
        _n2, over = _first_prefixed(attrs, p, "overscanPercent", pass_name)
        over = _num(over) if over is not None else None
        if over is None:
            over = _num(attrs.get(p + "overscanPercentage"))
        over = over or 0.0
        if over > 1.0:          # newer releases write 0..100
            over /= 100.0
        if fov is not None and 0 < fov < 180:
            # MRQ widens the FOV to cover the overscan: tan(fov/2) = (1 + o) tan(fov_display/2)
            t = math.tan(math.radians(fov) * 0.5) / (1.0 + over)
            note = f" less {over:.0%} overscan" if over else ""
            c.put("fov_deg", math.degrees(2.0 * math.atan(t)), f"Unreal {name}{note}{where}")
    for leaf, key in (("focalLength", "focal_length_mm"), ("sensorWidth", "sensor_width_mm"),
                      ("fstop", "fstop"), ("focalDistance", "focus_distance")):
        n, v = _first_prefixed(attrs, p, leaf, pass_name)
        if v is not None:
            c.put(key, _num(v), f"Unreal {n}{where}")


def _blender(c: _Collector, attrs: dict, where: str):
    if "Lens" in attrs:
        c.put("focal_length_mm", _mm(attrs["Lens"]), f"Blender stamp Lens{where}")


_CONVENTIONS = (_openexr, _arnold, _vray, _redshift, _unreal, _blender)


def camera_from_attributes(attrs: dict, where: str = "") -> dict:
    """Parsed camera values from one attribute mapping (see the module docstring)."""
    c = _Collector()
    for convention in _CONVENTIONS:
        convention(c, attrs, where)
    return c.result()


def camera_from_header(image: ExrImage, parts=None) -> dict:
    """Parsed camera values of a file, searching ``parts`` (indices; default all, in order).

    Conventions are tried in precedence order; within a convention the parts in order.
    """
    order = list(range(len(image.parts))) if parts is None else list(parts)
    c = _Collector()
    multi = len(image.parts) > 1
    per_part = [({n: v for n, _t, v in image.parts[k].attributes},
                 f" (part {k})" if multi else "") for k in order]
    for convention in _CONVENTIONS:
        for attrs, where in per_part:
            convention(c, attrs, where)
    return c.result()


def camera_from_sidecar(path) -> dict:
    """Camera values from a JSON sidecar (``--camera FILE.json``).

    Keys are either ssaopost's own (``focal_length_mm``, ``sensor_width_mm``, ``fov_deg``,
    ``fstop``, ``focus_distance``, ``depth_kind``, ``world_to_camera`` or ``camera_to_world``
    as 4x4 nested lists in column-vector form, ssaopost's camera space) or any header
    attribute names of the conventions above (e.g. ``pinholeFocalLength``, ``cameraFov``).
    """
    path = os.fspath(path)
    try:
        if not os.path.isfile(path) and os.path.exists(path):   # a FIFO would block the read
            raise InputError(path, "the camera file is not a regular file; check --camera")
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except FileNotFoundError:
        raise InputError(path, "no such camera file; check --camera") from None
    except (OSError, ValueError) as exc:
        raise InputError(path, f"cannot read the camera JSON: {exc}") from None
    if not isinstance(data, dict):
        raise InputError(path, "the camera JSON must be an object of field: value")
    if isinstance(data.get("camera"), dict):
        data = {**data, **data["camera"]}
    data = {k: v for k, v in data.items() if v is not None}   # null: not given
    _check_sidecar(path, data)
    where = f" ({os.path.basename(path)})"
    c = _Collector()
    for key in ("focal_length_mm", "sensor_width_mm", "fov_deg", "fstop", "focus_distance"):
        if key in data:
            c.put(key, _num(data[key]), f"sidecar {key}{where}")
    if isinstance(data.get("depth_kind"), str):
        c.put("depth_kind", data["depth_kind"], f"sidecar depth_kind{where}")
    if "world_to_camera" in data:
        m = _matrix(data["world_to_camera"])
        c.put("world_to_camera", m, f"sidecar world_to_camera{where}")
    if "camera_to_world" in data:
        m = _matrix(data["camera_to_world"])
        if m is not None:
            try:
                c.put("world_to_camera", np.linalg.inv(m), f"sidecar camera_to_world{where}")
            except np.linalg.LinAlgError:
                pass
    side = c.result()
    header_style = camera_from_attributes({k: v for k, v in data.items() if k not in CAMERA_KEYS},
                                          f" (sidecar{where[1:]}")
    return merge_camera(side, header_style)


#: ssaopost's own numeric sidecar keys: (accepted, the allowed range as said in errors). The
#: same ranges as the flags (--focal-length, --sensor-width, --fov, --fstop, --focus-distance).
_SIDECAR_NUMBERS = {
    "focal_length_mm": (lambda v: 0 < v <= 1.0e6, "must be a number of mm > 0 and <= 1e6"),
    "sensor_width_mm": (lambda v: 0 < v <= 1.0e6, "must be a number of mm > 0 and <= 1e6"),
    "fov_deg": (lambda v: 0 < v < 180, "must be a number of degrees > 0 and < 180"),
    "fstop": (lambda v: 0 < v <= 1024, "must be a number > 0 and <= 1024"),
    "focus_distance": (lambda v: v > 0, "must be a number > 0 (scene units; Infinity focuses "
                                        "at infinity)"),
}


def _check_sidecar(path: str, data: dict) -> None:
    """Refuse a sidecar whose own keys hold values the flags would refuse: a SettingsError
    naming the file, the key, the value and the allowed range (a usage error in the CLI)."""
    from ..errors import SettingsError
    from ..settings import DEPTH_KINDS

    def bad(key, allowed):
        return SettingsError(f"--camera {path} key {key}", data[key], allowed)

    for key, (accepted, allowed) in _SIDECAR_NUMBERS.items():
        if key in data:
            v = data[key]
            if not (isinstance(v, (int, float)) and not isinstance(v, bool)
                    and not math.isnan(v) and accepted(float(v))):
                raise bad(key, allowed)
    if "depth_kind" in data and data["depth_kind"] not in DEPTH_KINDS:
        raise bad("depth_kind", "must be one of " + ", ".join(DEPTH_KINDS))
    for key in ("world_to_camera", "camera_to_world"):
        if key not in data:
            continue
        v = data[key]
        try:
            m = np.asarray(v, dtype=np.float64) if isinstance(v, list) else None
        except (TypeError, ValueError):
            m = None
        ok = (m is not None and m.shape in ((4, 4), (16,)) and bool(np.all(np.isfinite(m)))
              and not isinstance(v[0], bool))
        if ok:
            m = m.reshape(4, 4)
            ok = abs(np.linalg.det(m[:3, :3])) > 1e-12 and np.allclose(m[3], [0, 0, 0, 1])
        if not ok:
            raise bad(key, "must be a 4x4 matrix of finite numbers (4 lists of 4, column vectors, "
                           "last row 0 0 0 1) with an invertible rotation part")


def merge_camera(first: dict, second: dict) -> dict:
    """Values of ``first`` over those of ``second`` (both as from :func:`camera_from_header`)."""
    out = {k: v for k, v in second.items() if not k.startswith("_")}
    src = dict(second.get("_source", {}))
    units = dict(second.get("_units", {}))
    for k, v in first.items():
        if k.startswith("_"):
            continue
        out[k] = v
        src[k] = first.get("_source", {}).get(k, "sidecar")
        units.pop(k, None)
        if k in first.get("_units", {}):
            units[k] = first["_units"][k]
    out["_source"] = src
    out["_units"] = units
    out["_found"] = list(first.get("_found", [])) + list(second.get("_found", []))
    return out
