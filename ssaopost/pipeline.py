"""One frame, file to file: read, resolve roles and camera, AO, composite, DOF, write.

:func:`process_file` is the library's main entry point; the CLI's ``apply`` and ``batch`` call
it. It never prints: warnings raised while processing are collected into the result.
"""

from __future__ import annotations

import json
import math
import os
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import __version__
from .camera import linearize_depth, resolve_camera
from .channels import Roles, find_roles
from .errors import InputError, OutputError, SsaoPostWarning
from .exr import ExrImage, ExrPart, read_exr, write_channels, write_exr, write_png
from .settings import Settings


@dataclass
class FrameResult:
    """What happened to one frame. ``error`` is set (and nothing written) when it failed."""

    input: str
    output: str | None
    outputs: list[str] = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    info: dict = field(default_factory=dict)
    error: Exception | None = None
    skipped: bool = False


@dataclass
class Frame:
    """The arrays one frame's effects need, in the colour part's data window."""

    color: np.ndarray            # (H, W, C) float32, C = 3 or 4
    depth_view: np.ndarray       # (H, W) float32 planar, +inf sky
    normal_view: np.ndarray | None
    ao_pass: np.ndarray | None   # (H, W, 3) the layer AO multiplies, or None (whole colour)
    valid_rect: tuple[int, int, int, int]


def _window(part: ExrPart):
    return part.x, part.y, part.width, part.height


def _aligned(image: ExrImage, ref, target: ExrPart, fill: float) -> np.ndarray:
    """Channel ``ref`` resampled (by integer offset) into ``target``'s data window."""
    src = image.parts[ref.part]
    data = src.channel(ref.name)
    if _window(src) == _window(target):
        return data
    # Parts share pixel coordinates through the display window: data windows are absolute.
    out = np.full((target.height, target.width), fill, np.float32)
    x0 = max(src.x, target.x)
    y0 = max(src.y, target.y)
    x1 = min(src.x + src.width, target.x + target.width)
    y1 = min(src.y + src.height, target.y + target.height)
    if x1 > x0 and y1 > y0:
        out[y0 - target.y:y1 - target.y, x0 - target.x:x1 - target.x] = \
            data[y0 - src.y:y1 - src.y, x0 - src.x:x1 - src.x]
    return out


def check_paths(input_path, output_path, overwrite: bool) -> None:
    """Refuse an output equal to the input, or an existing output without overwrite."""
    inp = os.path.abspath(input_path)
    out = os.path.abspath(output_path)
    same = inp == out
    if not same and os.path.exists(out) and os.path.exists(inp):
        same = os.path.samefile(inp, out)
    if same:
        raise OutputError(output_path, "is the input file; choose another output path (inputs are never modified)")
    if os.path.exists(out) and not overwrite:
        from .errors import OutputExistsError

        raise OutputExistsError(output_path, "exists; pass --overwrite to replace it")


def load_frame(image: ExrImage, roles: Roles, settings: Settings, camera_header: dict):
    """Arrays and camera for the effects (in the colour part's data window)."""
    target = image.parts[roles.color_part]
    color = np.stack([_aligned(image, r, target, 0.0) for r in roles.color], axis=-1)
    color = np.ascontiguousarray(color, dtype=np.float32)
    depth_raw = _aligned(image, roles.depth, target, np.nan)
    normals = None
    if roles.normals is not None:
        normals = np.stack([_aligned(image, r, target, 0.0) for r in roles.normals], axis=-1)
    ao_pass = None
    if roles.ao_layer is not None:
        ao_pass = np.stack([_aligned(image, r, target, 0.0) for r in roles.ao_layer], axis=-1)
    full_w = target.full_width or target.width
    full_h = target.full_height or target.height
    camera = resolve_camera(settings.camera, target.width, target.height, display_width=full_w,
                            display_height=full_h, offset_x=target.x - target.full_x,
                            offset_y=target.y - target.full_y, header=camera_header)
    kind = settings.camera.depth_kind or camera_header.get("depth_kind") or "planar"
    depth_view = linearize_depth(depth_raw, kind, camera, settings.camera.near, settings.camera.far)
    x0 = max(0, target.full_x - target.x)
    y0 = max(0, target.full_y - target.y)
    x1 = min(target.width, target.full_x + full_w - target.x)
    y1 = min(target.height, target.full_y + full_h - target.y)
    return Frame(color, depth_view, normals, ao_pass, (x0, y0, x1, y1)), camera


def sanitize_color(frame: Frame) -> None:
    """NaN/inf colour (a renderer's firefly or a damaged file) would spread through the blur:
    such values are set to 0 with a warning. Negative and HDR values are kept as they are."""
    for arr, what in ((frame.color, "colour"), (frame.ao_pass, "AO layer")):
        if arr is None:
            continue
        bad = ~np.isfinite(arr)
        if bad.any():
            arr[bad] = 0.0
            warnings.warn(f"{int(bad.any(axis=-1).sum())} pixels had NaN or infinite {what} "
                          "values; set to 0", SsaoPostWarning, stacklevel=2)


def _camera_header(image: ExrImage) -> dict:
    from .metadata import camera_from_header

    return camera_from_header(image)


def process_file(input_path, output_path, settings: Settings) -> FrameResult:
    """Process one EXR file into ``output_path`` (and debug files). Raises SsaoPostError."""
    from .dof import apply_dof
    from .normals import prepare_normals
    from .ssao import compute_ao, shape_ao

    input_path = os.fspath(input_path)
    output_path = os.fspath(output_path)
    result = FrameResult(input_path, output_path)
    t_all = time.perf_counter()
    check_paths(input_path, output_path, settings.output.overwrite)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SsaoPostWarning)
        t = time.perf_counter()
        image = read_exr(input_path)
        roles = find_roles(image, settings.channels)
        header = _camera_header(image)
        frame, camera = load_frame(image, roles, settings, header)
        result.timings["read"] = time.perf_counter() - t
        result.info["camera"] = {"f_px": camera.f_px, "focal_length_mm": camera.focal_length_mm,
                                 "sensor_width_mm": camera.sensor_width_mm,
                                 "fov_deg": camera.fov_deg, "sources": camera.sources}
        sanitize_color(frame)
        composite = frame.color  # a fresh array (stacked from the parts): modified in place
        ao = coc = None
        max_coc = settings.dof.max_coc_px if settings.dof else 1.0
        if settings.ao is not None:
            t = time.perf_counter()
            normal_view = prepare_normals(frame.normal_view, frame.depth_view, camera)
            ao_res = compute_ao(frame.depth_view, normal_view, camera, settings.ao,
                                valid_rect=frame.valid_rect)
            ao = ao_res.ao
            factor = shape_ao(ao, settings.ao.strength, settings.ao.power)
            if frame.ao_pass is not None:
                # Rebuild the colour as the paper does: only the ambient/diffuse pass is shaded.
                composite[:, :, :3] -= frame.ao_pass * (1.0 - factor)[:, :, None]
            else:
                composite[:, :, :3] *= factor[:, :, None]
            result.timings["ao"] = time.perf_counter() - t
            result.info["ao_radius"] = ao_res.radius_world
        if settings.dof is not None:
            t = time.perf_counter()
            dof_res = apply_dof(composite, frame.depth_view, camera, settings.dof,
                                header_focus=header.get("focus_distance"),
                                header_fstop=header.get("fstop"))
            composite = dof_res.color
            coc = dof_res.coc_px
            result.timings["dof"] = time.perf_counter() - t
            result.info["focus_distance"] = dof_res.focus_distance
            result.info["fstop"] = dof_res.fstop
        t = time.perf_counter()
        out_parts = build_output_parts(image, roles, composite, ao, coc, settings)
        write_exr(output_path, out_parts, overwrite=settings.output.overwrite)
        result.outputs.append(output_path)
        if settings.output.debug_dir:
            result.outputs += write_debug(settings.output.debug_dir, Path(output_path).stem, ao,
                                          coc, max_coc, settings.output.overwrite)
        result.timings["write"] = time.perf_counter() - t
    result.warnings = [str(w.message) for w in caught if issubclass(w.category, SsaoPostWarning)]
    result.timings["total"] = time.perf_counter() - t_all
    return result


def settings_record(settings: Settings) -> str:
    return json.dumps(settings.to_dict(), sort_keys=True, default=str)


def build_output_parts(image: ExrImage, roles: Roles, composite, ao, coc, settings: Settings):
    """Every input part and channel, with the colour channels replaced by the composite."""
    parts = [replace(p, pixels=p.pixels.copy(), attributes=list(p.attributes)) for p in image.parts]
    for c, ref in enumerate(roles.color):
        part = parts[ref.part]
        part.pixels[:, :, part.channel_names.index(ref.name)] = composite[:, :, c]
    target = parts[roles.color_part]
    if settings.output.debug_channels:
        extra = []
        if ao is not None:
            extra.append(("AO.Y", ao))
        if coc is not None:
            extra.append(("CoC.Y", coc))
        if extra:
            target.pixels = np.concatenate([target.pixels] + [a[:, :, None] for _n, a in extra], axis=2)
            target.channel_names = tuple(target.channel_names) + tuple(n for n, _a in extra)
            target.channel_formats = tuple(target.channel_formats) + ("float",) * len(extra)
    record = [("ssaopost:version", "string", __version__),
              ("ssaopost:settings", "string", settings_record(settings))]
    target.attributes = [a for a in target.attributes if not a[0].startswith("ssaopost:")] + record
    return parts


def write_debug(debug_dir, stem: str, ao, coc, max_coc: float, overwrite: bool) -> list[str]:
    """``<stem>.ao.exr``/``.coc.exr`` (channel Y) and their PNG previews."""
    from .debug import ao_preview, coc_preview

    folder = Path(debug_dir)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(debug_dir, f"cannot create the debug folder: {exc.strerror}") from None
    written = []
    if ao is not None:
        p = folder / f"{stem}.ao.exr"
        write_channels(p, {"Y": ao}, overwrite=True)
        write_png(folder / f"{stem}.ao.png", ao_preview(ao))
        written += [str(p), str(folder / f"{stem}.ao.png")]
    if coc is not None:
        p = folder / f"{stem}.coc.exr"
        write_channels(p, {"Y": coc}, overwrite=True)
        write_png(folder / f"{stem}.coc.png", coc_preview(coc, max_coc))
        written += [str(p), str(folder / f"{stem}.coc.png")]
    return written
