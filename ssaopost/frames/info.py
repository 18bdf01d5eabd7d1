"""``ssaopost info``: what a file holds and what ``apply`` would infer from it, as a dict.

:func:`describe_file` reads the file, lists parts, views, channels, pixel types and windows,
resolves the roles and the camera (every value with its source, including header values that a
higher-precedence convention overrode), detects the depth kind and the space of the normals,
and lists what ``apply`` would still need (values that would fall back to defaults).
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np

from ..errors import SsaoPostError, SsaoPostWarning
from ..io.channels import find_roles, image_views
from ..io.exr import read_exr
from ..settings import Settings

#: Attribute values longer than this are shortened in the listing.
ATTRIBUTE_TEXT_LIMIT = 120


def _window(x, y, w, h):
    return {"x": int(x), "y": int(y), "width": int(w), "height": int(h),
            "box": [int(x), int(y), int(x + w - 1), int(y + h - 1)]}


def _short(value):
    if isinstance(value, (int, float, str, bool)) or value is None:
        text = value
    else:
        try:
            text = [float(v) for v in value]
        except (TypeError, ValueError):
            text = str(value)
    if isinstance(text, str) and len(text) > ATTRIBUTE_TEXT_LIMIT:
        text = text[:ATTRIBUTE_TEXT_LIMIT] + "..."
    if isinstance(text, float) and not math.isfinite(text):
        text = str(text)
    return text


def _ref(r):
    return None if r is None else {"part": r.part, "channel": r.name}


def _refs(rs):
    return None if rs is None else [_ref(r) for r in rs]


def describe_file(path, settings: Settings | None = None) -> dict:
    """A JSON-ready description of ``path`` under ``settings`` (flags; default: none)."""
    from .._kernels import numpy_only
    from ..io.channels import catalog
    from .pipeline import _camera_header, load_frame

    settings = settings or Settings()
    image = read_exr(path)
    views = image_views(image)
    catalog(image, settings.channels.view)      # an unknown --view is an error, not a finding
    out: dict = {"path": str(path), "parts": [], "views": {
        "names": list(views.names), "default": views.default, "how": views.how,
        "selected": settings.channels.view or views.default}}
    for k, p in enumerate(image.parts):
        full_w = p.full_width or p.width
        full_h = p.full_height or p.height
        data = _window(p.x, p.y, p.width, p.height)
        disp = _window(p.full_x, p.full_y, full_w, full_h)
        if p.x < p.full_x or p.y < p.full_y or p.x + p.width > p.full_x + full_w \
                or p.y + p.height > p.full_y + full_h:
            relation = "overscan (data beyond the display window)"
        elif (p.x, p.y, p.width, p.height) == (p.full_x, p.full_y, full_w, full_h):
            relation = "same"
        else:
            relation = "cropped (data inside the display window)"
        out["parts"].append({
            "index": k, "name": p.name, "view": p.attribute("view"),
            "channels": [{"name": n, "type": t} for n, t in zip(p.channel_names, p.channel_formats)],
            "data_window": data, "display_window": disp, "windows": relation,
            "tiled": bool(p.tile_width),
            "attributes": {n: _short(v) for n, _t, v in p.attributes}})
    out["recorded_dof"] = recorded_dof(image)
    notes = []
    try:
        roles = find_roles(image, settings.channels)
    except SsaoPostError as exc:
        out["roles"] = None
        out["error"] = str(exc)
        out["apply_needs"] = [str(exc)]
        return out
    out["roles"] = {"view": roles.view, "color": _refs(roles.color), "depth": _ref(roles.depth),
                    "normals": _refs(roles.normals), "position": _refs(roles.position),
                    "ao_layer": _refs(roles.ao_layer), "color_part": roles.color_part}
    header = _camera_header(image, roles)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SsaoPostWarning)
        with numpy_only():     # describing a file never compiles kernels
            frame, camera = load_frame(image, roles, settings, header)
    out["warnings"] = [str(w.message) for w in caught if issubclass(w.category, SsaoPostWarning)]
    found = [dict(f) for f in header.get("_found", [])]
    for f in found:
        if f["key"] == "world_to_camera" and f["value"] is not None:
            f["value"] = np.round(np.asarray(f["value"], float), 6).tolist()
    src = camera.sources
    cam = {
        "focal_length_mm": camera.focal_length_mm, "sensor_width_mm": camera.sensor_width_mm,
        "fov_deg": camera.fov_deg, "f_px": camera.f_px, "cx": camera.cx, "cy": camera.cy,
        "sources": {k: v for k, v in src.items()
                    if k not in ("depth_kind", "normal_space", "normal_space_evidence")},
        "fstop": settings.dof.fstop if settings.dof and settings.dof.fstop else header.get("fstop"),
        "focus_distance": (settings.dof.focus_distance if settings.dof and settings.dof.focus_distance
                           else header.get("focus_distance")),
        "world_to_camera": (np.round(np.asarray(header["world_to_camera"]), 6).tolist()
                            if header.get("world_to_camera") is not None else None),
        "header_values": found,
    }
    for key in ("fstop", "focus_distance", "world_to_camera"):
        if settings.dof is not None and key != "world_to_camera" and getattr(settings.dof, key) is not None:
            cam["sources"][key] = "flag"
        elif header.get(key) is not None:
            cam["sources"][key] = header["_source"].get(key, "header")
    out["camera"] = cam
    if settings.dof is not None:
        out["lens_character"] = {"axial_ca": settings.dof.axial_ca,
                                 "axial_ca_exact": settings.dof.axial_ca_exact}
    out["depth_kind"] = src.get("depth_kind")
    out["normals"] = {"channels": _refs(roles.normals), "space": src.get("normal_space"),
                      "evidence": src.get("normal_space_evidence") or None,
                      "used": frame.normal_view is not None}
    out["valid_rect"] = list(frame.valid_rect)
    needs = []
    s = cam["sources"]
    if s.get("focal_length_mm") == "default" and "fov_deg" not in s:
        needs.append("focal length: not in the header; apply would assume 50 mm "
                     "(pass --focal-length or --fov)")
    if s.get("sensor_width_mm") == "default":
        needs.append("sensor width: not in the header; apply would assume 36 mm "
                     "(pass --sensor-width; matters for DOF and --focal-length)")
    if cam["fstop"] is None:
        needs.append("f-stop: not in the header; apply would use 2.8 (pass --fstop)")
    if cam["focus_distance"] is None:
        needs.append("focus distance: not in the header; apply would autofocus on the image "
                     "centre (pass --focus-distance or --focus-pixel)")
    if roles.normals is None:
        needs.append("normals: none in the file; apply would rebuild them from depth "
                     "(pass --normal-channels if they have another name)")
    elif frame.normal_view is None:
        needs.append("normals: unusable (no rotation maps them onto depth); rebuilt from depth "
                     "(pass --normal-space camera or world if you know their space)")
    if out["depth_kind"] and "guessed" in out["depth_kind"]:
        needs.append("depth kind: a guess (pass --depth-kind)")
    if settings.ao is not None and settings.ao.radius is None:
        needs.append("AO radius: apply would pick 10% of the median depth (pass --ao-radius)")
    out["apply_needs"] = needs
    out["notes"] = notes
    return out


def recorded_dof(image) -> dict | None:
    """The DOF settings (lens and aperture: blades, aperture ratio...) that ssaopost recorded
    in a file it wrote (``ssaopost:settings`` of the first part holding it), else None."""
    for p in image.parts:
        rec = p.attribute("ssaopost:settings")
        if isinstance(rec, str):
            try:
                dof = json.loads(rec).get("dof")
            except (ValueError, AttributeError):
                return None
            return dof if isinstance(dof, dict) else None
    return None


def format_text(d: dict) -> str:
    """The human-readable form of :func:`describe_file`'s dict."""
    lines = [f"{d['path']}"]
    v = d["views"]
    if v["names"]:
        lines.append(f"views: {', '.join(v['names'])} (default {v['default']}, from {v['how']}); "
                     f"processing {v['selected']}")
    for p in d["parts"]:
        dw, sw = p["data_window"], p["display_window"]
        head = f"part {p['index']}" + (f" {p['name']!r}" if p["name"] else "") + \
            (f" view {p['view']}" if p["view"] else "")
        lines.append(f"{head}: data {dw['box']} display {sw['box']} ({p['windows']})"
                     + (", tiled" if p["tiled"] else ""))
        chans = ", ".join(f"{c['name']}:{c['type']}" for c in p["channels"])
        lines.append(f"    channels: {chans}")
    if d.get("recorded_dof"):
        lines.append("written by ssaopost with DOF: " + ", ".join(
            f"{k} {v}" for k, v in sorted(d["recorded_dof"].items()) if v is not None))
    if d.get("roles") is None:
        lines.append(f"roles: {d.get('error')}")
        return "\n".join(lines)
    r = d["roles"]

    def names(refs):
        return "none" if refs is None else ",".join(x["channel"] for x in refs)

    lines.append(f"roles: colour {names(r['color'])} (part {r['color_part']}); depth "
                 f"{r['depth']['channel']} (part {r['depth']['part']}); normals "
                 f"{names(r['normals'])}; position {names(r['position'])}")
    c = d["camera"]
    s = c["sources"]
    lines.append("camera:")
    lines.append(f"    focal length {c['focal_length_mm']:.4g} mm  <- {s.get('focal_length_mm', s.get('fov_deg', '?'))}")
    lines.append(f"    sensor width {c['sensor_width_mm']:.4g} mm  <- {s.get('sensor_width_mm', '?')}")
    lines.append(f"    fov {c['fov_deg']:.4g} deg (f = {c['f_px']:.2f} px, centre {c['cx']:.1f},{c['cy']:.1f})"
                 + (f"  <- {s['fov_deg']}" if "fov_deg" in s else ""))
    lines.append(f"    f-stop {c['fstop'] if c['fstop'] is not None else '-'}"
                 + (f"  <- {s['fstop']}" if "fstop" in s else ""))
    lines.append(f"    focus {c['focus_distance'] if c['focus_distance'] is not None else '-'}"
                 + (f"  <- {s['focus_distance']}" if "focus_distance" in s else ""))
    if c["world_to_camera"] is not None:
        lines.append(f"    world-to-camera matrix  <- {s.get('world_to_camera')}")
    overridden = [f for f in c["header_values"] if not f["used"]]
    for f in overridden:
        lines.append(f"    (also {f['key']} = {f['value']} from {f['source']}, overridden)")
    lines.append(f"depth kind: {d['depth_kind']}")
    n = d["normals"]
    lines.append(f"normals: {n['space'] or 'none'}")
    if n.get("evidence"):
        lines.append(f"    evidence: {n['evidence']}")
    for w in d.get("warnings", []):
        lines.append(f"warning: {w}")
    if d["apply_needs"]:
        lines.append("apply would still need:")
        lines += [f"    - {x}" for x in d["apply_needs"]]
    else:
        lines.append("apply has everything it needs from the file")
    return "\n".join(lines)
