"""Camera data from EXR header attributes, with where each value came from.

Conventions read, first found wins: OpenEXR standard attributes (``pinholeFocalLength``,
``nominalFocalLength``, ``sensorOverallDimensions``, ``aperture`` f-number, ``focus`` in metres)
and Blender's stamp (``Lens`` as "50.00 mm"). Values from flags always override these.
"""

from __future__ import annotations

import re

from .exr import ExrImage


def _num(v):
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if f == f and f not in (float("inf"), float("-inf")) else None


def _mm(v):
    if isinstance(v, str):
        m = re.match(r"\s*([0-9.]+)\s*(mm)?\s*$", v)
        return float(m.group(1)) if m else None
    return _num(v)


def camera_from_header(image: ExrImage) -> dict:
    """Parsed camera values (focal_length_mm, sensor_width_mm, fstop, focus_distance)."""
    found: dict = {}
    source: dict = {}

    def put(key, value, where):
        if value is not None and value > 0 and key not in found:
            found[key] = value
            source[key] = where

    for part in image.parts:
        attrs = {n: v for n, _t, v in part.attributes}
        for name in ("pinholeFocalLength", "effectiveFocalLength", "nominalFocalLength"):
            if name in attrs:
                put("focal_length_mm", _num(attrs[name]), f"EXR {name}")
        dims = attrs.get("sensorOverallDimensions")
        if dims is not None:
            try:
                put("sensor_width_mm", _num(dims[0]), "EXR sensorOverallDimensions")
            except (TypeError, IndexError):
                pass
        if "aperture" in attrs:
            put("fstop", _num(attrs["aperture"]), "EXR aperture")
        if "focus" in attrs:
            put("focus_distance", _num(attrs["focus"]), "EXR focus")
        if "Lens" in attrs:
            put("focal_length_mm", _mm(attrs["Lens"]), "Blender stamp Lens")
    found["_source"] = source
    return found
