"""One frame, file to file: read, resolve roles and camera, AO, composite, DOF, write.

:func:`process_file` is the library's main entry point; the CLI's ``apply`` and ``batch`` call
it. It never prints: warnings raised while processing are collected into the result.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import InputError, OutputError, SsaoPostWarning
from ..geometry.camera import linearize_depth, resolve_camera
from ..io.channels import Roles, find_roles
from ..io.exr import (
    ExrImage,
    ExrPart,
    PendingOutputs,
    check_output_folder,
    output_compression,
    part_compression,
    read_exr,
    with_compression,
    write_channels,
    write_exr,
    write_png,
)
from ..settings import Settings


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
    albedo: np.ndarray | None = None  # (H, W, 3) diffuse albedo for multi-bounce AO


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


def _stacked(image: ExrImage, refs, target: ExrPart, fill: float) -> np.ndarray:
    """Channels ``refs`` as a fresh (H, W, len(refs)) float32 array in ``target``'s window.

    When they all live in one part with target's window this is one gather of the channel
    axis (a single parallel pass over the pixels), else a stack of :func:`_aligned` planes.
    """
    from .._kernels import use_kernels

    parts = {r.part for r in refs}
    if len(parts) == 1 and use_kernels():
        src = image.parts[next(iter(parts))]
        if _window(src) == _window(target) and src.pixels.dtype == np.float32 \
                and src.pixels.flags.c_contiguous:
            from .._kernels.image import take_channels

            idx = np.asarray([src.channel_names.index(r.name) for r in refs], np.int64)
            out = np.empty(src.pixels.shape[:2] + (idx.size,), np.float32)
            take_channels(src.pixels, idx, out)
            return out
    return np.ascontiguousarray(np.stack([_aligned(image, r, target, fill) for r in refs],
                                         axis=-1), dtype=np.float32)


def check_paths(input_path, output_path, overwrite: bool, settings: Settings | None = None,
                *, keep_existing: bool = False) -> list[str]:
    """Check every output a frame will write before any work: the output (an ``.exr`` name)
    and, with ``settings``, its debug files (see :func:`frame_outputs`; the debug folder is
    created). Refuses an output that is the input, a name that is not a regular file or not
    UTF-8, an existing output without overwrite, an output folder that is missing or not
    writable. With ``keep_existing`` (batch resuming a frame) outputs that exist are left as
    they are instead of refused. Returns the outputs to write (the write checks again)."""
    from ..io.exr import check_output_target

    check_output_target(output_path, overwrite or keep_existing)   # a FIFO, device... first
    if not str(output_path).lower().endswith(".exr"):
        raise OutputError(output_path, "the output must be an .exr file (ssaopost writes "
                          "OpenEXR; PNG previews go to --debug-dir); name it NAME.exr")
    paths = frame_outputs(output_path, settings) if settings is not None else [os.fspath(output_path)]
    inp = os.path.abspath(input_path)
    todo = []
    for path in paths:
        out = os.path.abspath(path)
        same = inp == out
        if not same and os.path.exists(out) and os.path.exists(inp):
            same = os.path.samefile(inp, out)
        if same:
            raise OutputError(path, "is the input file; choose another output path (inputs are "
                              "never modified)")
        if keep_existing and os.path.lexists(out):
            continue
        check_output_target(path, overwrite)
        todo.append(os.fspath(path))
    check_output_folder(output_path)
    if len(paths) > 1:   # the debug folder last: nothing is created for a refused frame
        prepare_debug_dir(settings.output.debug_dir)
    return todo


def frame_outputs(output_path, settings: Settings) -> list[str]:
    """Every file a frame may write: the output and, with a debug folder, ``<stem>.ao.exr/.png``
    (AO on), ``<stem>.coc.exr/.png`` (DOF on), ``<stem>.aoconf.exr`` (GTAO's confidence) and
    ``<stem>.bent.exr`` (GTAO bent normals)."""
    paths = [os.fspath(output_path)]
    debug_dir = settings.output.debug_dir
    if debug_dir:
        stem = Path(output_path).stem
        kinds = (["ao"] if settings.ao is not None else []) + (["coc"] if settings.dof is not None else [])
        for kind in kinds:
            paths += [os.path.join(debug_dir, f"{stem}.{kind}.exr"),
                      os.path.join(debug_dir, f"{stem}.{kind}.png")]
        if settings.ao is not None and settings.ao.method == "gtao":
            paths.append(os.path.join(debug_dir, f"{stem}.aoconf.exr"))
            if settings.ao.bent_normals:
                paths.append(os.path.join(debug_dir, f"{stem}.bent.exr"))
    return paths


def prepare_folder(folder, what: str, fix: str | None = None) -> None:
    """Create ``folder`` (and parents) and refuse one that cannot be written, naming it as
    ``what`` (and the ``fix`` for an unwritable one). Raises :class:`OutputError`."""
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise OutputError(folder, f"cannot create the {what}: {exc.strerror}") from None
    if not os.access(folder, os.W_OK):
        raise OutputError(folder, f"the {what} is not writable" + (f"; {fix}" if fix else ""))


def prepare_debug_dir(debug_dir) -> None:
    """Create the debug folder (and parents); refuse one that cannot be written."""
    prepare_folder(debug_dir, "debug folder", "choose another --debug-dir")


def check_image(image: ExrImage, roles: Roles, settings: Settings) -> None:
    """Refuse, before any kernel runs, a frame whose processing would fail later: a colour
    data window entirely outside the display window, a part mixing uint with half/float
    channels (OpenImageIO cannot write it back; --flatten leaves uint channels out) or a
    focus pixel outside the image."""
    target = image.parts[roles.color_part]
    x0, y0, x1, y1 = _display_rect(target)
    if x1 <= x0 or y1 <= y0:
        raise InputError(image.path, f"the data window ({target.x},{target.y} {target.width}x"
                         f"{target.height}) lies entirely outside the display window "
                         f"({target.full_x},{target.full_y} {target.full_width}x"
                         f"{target.full_height}), so none of it is shown; fix the file's windows")
    if not settings.output.flatten:
        for k, part in enumerate(image.parts):
            uints = [n for n, f in zip(part.channel_names, part.channel_formats) if f == "uint"]
            if uints and len(uints) < len(part.channel_names):
                raise InputError(image.path, f"part {k} mixes uint channels ({', '.join(uints[:4])}) "
                                 "with half/float ones, which cannot be written back; convert "
                                 "them to float, or pass --flatten (which leaves uint channels out)")
    dof = settings.dof
    if dof is not None and dof.focus_distance is None and dof.focus_pixel is not None:
        x, y = dof.focus_pixel
        if not (0 <= x < target.width and 0 <= y < target.height):
            from ..errors import SettingsError

            raise SettingsError("--focus-pixel", f"{x},{y}", f"must lie inside the "
                                f"{target.width}x{target.height} image of {image.path}")


def _complete_header(camera_header: dict, settings: Settings, input_path=None) -> dict:
    """Merge the ``--camera`` sidecar (JSON, or a USD camera at the frame's time code, from
    ``input_path``'s frame number) over the header values and convert units, in place.

    In place because :func:`process_file` reads the focus and f-stop from the same dict after
    :func:`load_frame`. Focus distances given in metres (OpenEXR ``focus``) become scene units.
    """
    if camera_header.get("_complete"):
        return camera_header
    merged = dict(camera_header)
    if settings.camera.camera_file:
        from ..io.metadata import camera_from_sidecar, merge_camera
        from ..io.usd_camera import camera_from_usd, parse_usd_camera
        from .sequence import frame_number

        usd = parse_usd_camera(settings.camera.camera_file)
        # the USD time code of a frame is the frame number in its file name (None: none there)
        time_code = None if input_path is None else frame_number(input_path)
        side = (camera_from_usd(usd, time_code) if usd is not None
                else camera_from_sidecar(settings.camera.camera_file))
        merged = merge_camera(side, camera_header)
    units = merged.get("_units", {})
    if units.get("focus_distance") == "m" and merged.get("focus_distance") is not None:
        upm = settings.dof.units_per_metre if settings.dof is not None else 1.0
        if upm != 1.0:
            merged["focus_distance"] = merged["focus_distance"] * upm
            merged["_source"] = dict(merged.get("_source", {}))
            merged["_source"]["focus_distance"] += f" (m x {upm:g})"
    merged["_complete"] = True
    camera_header.clear()
    camera_header.update(merged)
    return camera_header


def _display_rect(target: ExrPart) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of the display window inside the part's data array (clipped)."""
    full_w = target.full_width or target.width
    full_h = target.full_height or target.height
    x0 = max(0, target.full_x - target.x)
    y0 = max(0, target.full_y - target.y)
    x1 = min(target.width, target.full_x + full_w - target.x)
    y1 = min(target.height, target.full_y + full_h - target.y)
    return x0, y0, max(x0, x1), max(y0, y1)


def resolve_depth_kind(depth_raw, camera, settings: Settings, camera_header: dict, position=None):
    """(kind, where it came from, DepthKind report or None): flag, header/sidecar, detection."""
    from ..geometry.spaces import detect_depth_kind

    if settings.camera.depth_kind is not None:
        return settings.camera.depth_kind, "flag", None
    if camera_header.get("depth_kind") is not None:
        return camera_header["depth_kind"], camera_header.get("_source", {}).get("depth_kind", "header"), None
    report = detect_depth_kind(depth_raw, camera, position=position)
    return report.kind, ("detected: " if report.detected else "guessed: ") + report.method, report


def load_frame(image: ExrImage, roles: Roles, settings: Settings, camera_header: dict):
    """Arrays and camera for the effects (in the colour part's data window).

    Role channels of other parts are placed by absolute data-window coordinates (parts share
    the display window's pixel grid). The depth kind is taken from the flags, the header, or
    detected; normals not in camera space are rotated into it (header matrix, else a fit) and
    the inferences are recorded in ``camera.sources`` (and as warnings where they are guesses).
    """
    from ..geometry.spaces import (
        FIT_GOOD_MEDIAN_DEG,
        apply_normal_space,
        detect_normal_space,
    )

    _complete_header(camera_header, settings, image.path)
    target = image.parts[roles.color_part]
    color = _stacked(image, roles.color, target, 0.0)
    depth_raw = _stacked(image, [roles.depth], target, np.nan)[:, :, 0]   # (a parallel copy)
    normals = None
    if roles.normals is not None:
        normals = _stacked(image, roles.normals, target, 0.0)
    position = None
    if roles.position is not None:
        position = _stacked(image, roles.position, target, np.nan)
    ao_pass = None
    if roles.ao_layer is not None:
        ao_pass = _stacked(image, roles.ao_layer, target, 0.0)
    albedo = None
    if roles.albedo_layer is not None:
        albedo = _stacked(image, roles.albedo_layer, target, 0.0)
    full_w = target.full_width or target.width
    full_h = target.full_height or target.height
    camera = resolve_camera(settings.camera, target.width, target.height, display_width=full_w,
                            display_height=full_h, offset_x=target.x - target.full_x,
                            offset_y=target.y - target.full_y, header=camera_header)
    kind, kind_source, kind_report = resolve_depth_kind(depth_raw, camera, settings, camera_header,
                                                        position)
    camera.sources["depth_kind"] = f"{kind} ({kind_source})"
    if kind_report is not None and not kind_report.detected:
        warnings.warn(f"depth kind is a guess: {kind_report.describe()}; pass --depth-kind to be "
                      "sure", SsaoPostWarning, stacklevel=2)
    elif kind_report is not None and kind != "planar":
        warnings.warn(f"depth channel read as {kind_report.describe()}; pass --depth-kind to "
                      "override", SsaoPostWarning, stacklevel=2)
    lin_kind = kind
    if kind == "inverse":
        with np.errstate(divide="ignore", invalid="ignore"):
            depth_raw = np.where(depth_raw > 0, 1.0 / depth_raw, np.inf).astype(np.float32)
        lin_kind = "planar"
    near = settings.camera.near if settings.camera.near is not None else camera_header.get("near")
    far = settings.camera.far if settings.camera.far is not None else camera_header.get("far")
    depth_view = linearize_depth(depth_raw, lin_kind, camera, near, far)
    if position is not None and camera.sources.get("focal_length_mm") == "default" \
            and "fov_deg" not in camera.sources:
        camera, depth_view = _focal_from_position_pass(camera, position, depth_raw, depth_view,
                                                       lin_kind, settings)
    if normals is not None:
        space = detect_normal_space(normals, depth_view, camera,
                                    world_to_camera=camera_header.get("world_to_camera"),
                                    matrix_source=camera_header.get("_source", {}).get("world_to_camera"),
                                    space=settings.camera.normal_space or "auto")
        camera.sources["normal_space"] = space.describe()
        camera.sources["normal_space_evidence"] = space.describe_evidence()
        if not space.usable:
            warnings.warn(f"normals {roles.normals[0].name}...: {space.describe()}",
                          SsaoPostWarning, stacklevel=2)
            normals = None
        elif space.space == "world":
            normals = apply_normal_space(normals, space)
            if "fitted" in space.method:
                poor = ("; the fit is poor: check the focal length / field of view"
                        if space.median_error_deg > FIT_GOOD_MEDIAN_DEG else "")
                warnings.warn(f"normals are not camera space: {space.describe()}{poor}; pass a "
                              "camera matrix (--camera) to skip the fit", SsaoPostWarning,
                              stacklevel=2)
            if not space.well_determined:
                warnings.warn("normal rotation is poorly determined (the flat pixels face one way)",
                              SsaoPostWarning, stacklevel=2)
        elif space.space == "unknown":
            warnings.warn(f"normals: {space.describe()}", SsaoPostWarning, stacklevel=2)
    return Frame(color, depth_view, normals, ao_pass, _display_rect(target), albedo), camera


def sanitize_color(frame: Frame) -> None:
    """NaN or infinite colour (and AO pass) values become 0, in place, with a warning.

    Such values (a renderer's firefly, a damaged file) would spread through every blur.
    Negative and HDR values are kept as they are.
    """
    from .._kernels.image import zero_nonfinite

    for arr in (frame.color, frame.ao_pass):   # (H, W, C) float32, as load_frame stacks them
        if arr is None:
            continue
        bad_per_row = np.empty(arr.shape[0], np.int64)
        zero_nonfinite(arr, bad_per_row)
        n = int(bad_per_row.sum())
        if n:
            warnings.warn(f"{n} pixels had NaN or infinite colour; set to 0", SsaoPostWarning,
                          stacklevel=2)


def _focal_from_position_pass(camera, position, depth_raw, depth_view, lin_kind, settings):
    """No focal length anywhere: measure it from the position pass (see spaces)."""
    from dataclasses import replace as dc_replace

    from ..geometry.spaces import focal_from_positions

    for _round in range(3):   # radial depth depends on f: re-linearise and measure again
        est = focal_from_positions(position, depth_view, camera)
        if est is None:
            return camera, depth_view
        f_px, spread = est
        sensor = camera.sensor_width_mm
        display_w = camera.f_px * sensor / camera.focal_length_mm  # the width f_px is relative to
        sources = dict(camera.sources)
        sources["focal_length_mm"] = (f"measured from the position pass ({f_px:.2f} px, spread "
                                      f"{spread:.1e}, with the {sources.get('sensor_width_mm')} "
                                      f"sensor width)")
        camera = dc_replace(camera, f_px=float(f_px), focal_length_mm=float(f_px * sensor / display_w),
                            sources=sources)
        depth_view = linearize_depth(depth_raw, lin_kind, camera, settings.camera.near,
                                     settings.camera.far)
        if lin_kind != "radial":
            break
    return camera, depth_view


def _camera_header(image: ExrImage, roles: Roles | None = None) -> dict:
    """Camera values from the header, searching the colour part first when ``roles`` is given."""
    from ..io.metadata import camera_from_header

    order = None
    if roles is not None:
        first = roles.color_part
        order = [first] + [k for k in range(len(image.parts)) if k != first]
    return camera_from_header(image, order)


def check_focus_pixel(input_path, settings: Settings) -> None:
    """Refuse a ``--focus-pixel`` outside the input's image from its header alone (before its
    pixels are read): raises SettingsError; an unreadable input raises nothing here (its error
    comes when it is read)."""
    dof = settings.dof
    if dof is None or dof.focus_distance is not None or dof.focus_pixel is None:
        return
    from ..errors import SettingsError, SsaoPostError
    from ..io.exr import read_header

    try:
        image = read_header(input_path)
        roles = find_roles(image, settings.channels)
    except SsaoPostError:
        return
    target = image.parts[roles.color_part]
    x, y = dof.focus_pixel
    if not (0 <= x < target.width and 0 <= y < target.height):
        raise SettingsError("--focus-pixel", f"{x},{y}", f"must lie inside the "
                            f"{target.width}x{target.height} image of {input_path}")


def read_frame(input_path, settings: Settings, before_kernels=None):
    """Read a file and resolve everything the effects need.

    Returns (image, roles, camera header dict, :class:`Frame`, camera). Shared by
    :func:`process_file` and the batch focus pass, so both read a frame the same way.
    ``before_kernels``: called (no arguments) once the file is read and its channels found
    (and :func:`check_image` passed), before the first kernel runs.
    """
    image = read_exr(input_path)
    roles = find_roles(image, settings.channels)
    check_image(image, roles, settings)
    header = _camera_header(image)
    if before_kernels is not None:
        before_kernels()
    frame, camera = load_frame(image, roles, settings, header)
    return image, roles, header, frame, camera


def display_centre(frame: Frame) -> tuple[int, int]:
    """Array pixel (x, y) at the centre of the display window (the centre autofocus point)."""
    x0, y0, x1, y1 = frame.valid_rect
    return (x0 + x1) // 2, (y0 + y1) // 2


def process_file(input_path, output_path, settings: Settings, *,
                 before_kernels=None, before_dof=None, keep_existing: bool = False) -> FrameResult:
    """Process one EXR file into ``output_path`` (and debug files). Raises SsaoPostError.

    Every output is checked before any work (:func:`check_paths`) and all are published
    together once all are written and verified: a frame that fails publishes nothing.
    ``keep_existing``: outputs that exist are left as they are and not written (batch
    finishing a frame whose debug images are missing).

    ``before_kernels``: called (no arguments) once the paths are checked, the file is read and
    its channels are found, before the first kernel runs: where the CLI says that kernels
    are being compiled (an input refused before that gets its one-line error alone).
    ``before_dof``: called (no arguments) just before the depth of field runs.

    On a cold kernel cache a helper process compiles the DOF kernels meanwhile (see
    :mod:`ssaopost.frames.warmup`); every caller (the CLI's apply and batch, batch's worker
    processes, the Python API) gets it here. Once the frame is done its kernel stages are
    marked warm (:func:`ssaopost.frames.warmup.stages`)."""
    from .._kernels import jit_disabled, mark_warm
    from . import warmup

    lens = settings.dof is not None and settings.dof.method == "lens"
    helper = warmup.start_background_compile() if lens else None

    def at_dof():
        if lens:
            warmup.before_dof(helper)
        if before_dof is not None:
            before_dof()
    try:
        result = _process_file(input_path, output_path, settings, before_kernels=before_kernels,
                               before_dof=at_dof, keep_existing=keep_existing)
    except BaseException:
        warmup.finish(helper, stop=True)   # the error at once, not after the helper's compile
        raise
    warmup.finish(helper)
    if not jit_disabled():
        for stage in warmup.stages(settings):
            mark_warm(stage)
    return result


@contextlib.contextmanager
def timed(timings: dict, name: str):
    """Record the wall time of the ``with`` block as ``timings[name]`` (seconds)."""
    t = time.perf_counter()
    yield
    timings[name] = time.perf_counter() - t


def _process_file(input_path, output_path, settings: Settings, *,
                  before_kernels=None, before_dof=None, keep_existing: bool = False) -> FrameResult:
    """:func:`process_file` without the cold-start helper: check, read, AO, DOF, write."""
    from ..io.usd_camera import with_stage_units

    input_path = os.fspath(input_path)
    output_path = os.fspath(output_path)
    settings = with_stage_units(settings)   # a USD --camera's metersPerUnit (else unchanged)
    result = FrameResult(input_path, output_path)
    with timed(result.timings, "total"), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SsaoPostWarning)
        todo = check_paths(input_path, output_path, settings.output.overwrite, settings,
                           keep_existing=keep_existing)
        with timed(result.timings, "read"):
            image, roles, header, frame, camera = read_frame(input_path, settings, before_kernels)
        result.info["camera"] = {"f_px": camera.f_px, "focal_length_mm": camera.focal_length_mm,
                                 "sensor_width_mm": camera.sensor_width_mm,
                                 "fov_deg": camera.fov_deg, "sources": camera.sources}
        sanitize_color(frame)
        composite = frame.color  # a fresh array (stacked from the parts): modified in place
        ao = bent = ao_conf = coc = None
        max_coc = 1.0
        if settings.ao is not None:
            with timed(result.timings, "ao"):
                ao, ao_conf, bent, result.info["ao_radius"] = shade_ao(frame, camera, settings,
                                                                       composite)
        if settings.dof is not None:
            if before_dof is not None:
                before_dof()
            with timed(result.timings, "dof"):
                dof_res = depth_of_field(frame, camera, header, settings, composite)
            composite, coc, max_coc = dof_res.color, dof_res.coc_px, dof_res.lens.max_coc_px
            result.info["focus_distance"] = dof_res.focus_distance
            result.info["fstop"] = dof_res.fstop
        with timed(result.timings, "write"):
            result.outputs += write_outputs(image, roles, output_path, todo, settings, composite,
                                            ao=ao, coc=coc, max_coc=max_coc, bent=bent,
                                            ao_conf=ao_conf)
    result.warnings = [str(w.message) for w in caught if issubclass(w.category, SsaoPostWarning)]
    return result


def shade_ao(frame: Frame, camera, settings: Settings, composite: np.ndarray):
    """The frame's AO, composited into ``composite`` (H, W, C) in place.

    Returns (ao, confidence, bent normals, AO radius): the AO pass quantity and its confidence
    when a debug output reports them (else None), the bent normals for ``--debug-dir``.
    Releases the frame's normal, AO and albedo buffers as soon as they are used (at 8K each
    (H, W, 3) buffer is 0.37 GiB)."""
    from ..ao.dispatch import compute_ao, shape_ao
    from ..geometry.normals import prepare_normals

    debug = bool(settings.output.debug_channels or settings.output.debug_dir)
    # frame.normal_view is this call's own array (stacked from the parts): repaired in place
    normal_view = prepare_normals(frame.normal_view, frame.depth_view, camera,
                                  overwrite_input=True)
    frame.normal_view = None
    ao_res = compute_ao(frame.depth_view, normal_view, camera, settings.ao,
                        valid_rect=frame.valid_rect, prepared_normals=True, confidence=debug)
    del normal_view
    ao = ao_res.ao  # the AO pass quantity, reported as is in the debug outputs
    bent = ao_res.bent_normals if settings.output.debug_dir else None
    shaded = ao
    if frame.albedo is not None:
        from ..ao.gtao import multibounce

        # Jimenez et al.'s multi-bounce: bright surfaces receive interreflected light
        shaded = multibounce(ao, frame.albedo)
    if frame.ao_pass is not None:
        # Rebuild the colour as the paper does: only the ambient/diffuse pass is shaded.
        factor = shape_ao(shaded, settings.ao.strength, settings.ao.power)
        composite[:, :, :3] -= frame.ao_pass * (1.0 - factor)[:, :, None]
        del factor
    else:
        from .._kernels.image import multiply_ao

        # composite[..., :3] *= shape_ao(shaded), in one parallel pass
        multiply_ao(composite, np.ascontiguousarray(shaded, np.float32),
                    float(settings.ao.strength), float(settings.ao.power))
    del shaded
    frame.ao_pass = frame.albedo = None
    return (ao if debug else None), ao_res.confidence, bent, ao_res.radius_world


def depth_of_field(frame: Frame, camera, header: dict, settings: Settings, composite: np.ndarray):
    """The depth of field of ``composite`` (this call's own array: reused for the result), focused
    as the settings, the header and the display window's centre say. Returns a DOFResult."""
    from ..dof.dispatch import apply_dof

    return apply_dof(composite, frame.depth_view, camera, settings.dof,
                     header_focus=header.get("focus_distance"), header_fstop=header.get("fstop"),
                     centre=display_centre(frame), overwrite_input=True)


def write_outputs(image: ExrImage, roles: Roles, output_path: str, todo, settings: Settings,
                  composite: np.ndarray, *, ao=None, coc=None, max_coc: float = 1.0, bent=None,
                  ao_conf=None) -> list[str]:
    """Write the output EXR and the debug files among ``todo`` as hidden temporaries, verify
    them, and publish them together (none of them if any fails). Returns the published paths."""
    pending = PendingOutputs()
    try:
        if output_path in todo:
            out_parts = build_output_parts(image, roles, composite, ao, coc, settings,
                                           ao_conf=ao_conf)
            out_parts = with_compression(out_parts, settings.output.compression)
            write_exr(output_path, out_parts, overwrite=settings.output.overwrite,
                      pending=pending)
        if settings.output.debug_dir:
            # the debug images follow --compression, else the colour part's own compression
            debug_compression = (output_compression(settings.output.compression)
                                 if settings.output.compression
                                 else part_compression(image.parts[roles.color_part]))
            write_debug(settings.output.debug_dir, Path(output_path).stem, ao, coc, max_coc,
                        settings.output.overwrite, bent, pending=pending, only=todo,
                        compression=debug_compression, conf=ao_conf)
    except BaseException:
        pending.discard()
        raise
    return pending.publish()


def settings_record(settings: Settings) -> str:
    return json.dumps(settings.to_dict(), sort_keys=True, default=str)


def build_output_parts(image: ExrImage, roles: Roles, composite, ao, coc, settings: Settings,
                       ao_conf=None):
    """Every input part and channel, with the colour channels replaced by the composite.

    With ``settings.output.flatten``: one part in the colour part's windows holding the
    composite as R,G,B[,A] and every other channel of the processed view (aligned into that
    data window, named without the view component; uint channels are left out).
    """
    if getattr(settings.output, "flatten", False):
        parts = [_flat_part(image, roles, composite)]
        target = parts[0]
    else:
        # The image was read for this call and is not used afterwards: the colour channels are
        # overwritten in place and untouched parts share their pixels (no frame-sized copies).
        parts = [replace(p, attributes=list(p.attributes)) for p in image.parts]
        part = parts[roles.color[0].part]
        idx = [part.channel_names.index(r.name) if r.part == roles.color[0].part else -1
               for r in roles.color]
        if (min(idx) >= 0 and part.pixels.dtype == np.float32 and part.pixels.flags.c_contiguous
                and composite.shape == part.pixels.shape[:2] + (len(idx),)):
            from .._kernels.image import put_channels

            # one parallel pass (numpy's strided assignment runs on one thread)
            put_channels(part.pixels, np.asarray(idx, np.int64),
                         np.ascontiguousarray(composite, dtype=np.float32))
        else:
            for c, ref in enumerate(roles.color):
                part = parts[ref.part]
                part.pixels[:, :, part.channel_names.index(ref.name)] = composite[:, :, c]
        target = parts[roles.color_part]
    if settings.output.debug_channels:
        extra = []
        if ao is not None:
            extra.append(("AO.Y", ao))
        if ao is not None and ao_conf is not None:
            extra.append(("AO.conf", ao_conf))   # 0..1: where the AO rests on a guess
        if coc is not None:
            extra.append(("CoC.Y", coc))
        if extra:
            target.pixels = np.concatenate([target.pixels] + [a[:, :, None] for _n, a in extra], axis=2)
            target.channel_names = tuple(target.channel_names) + tuple(n for n, _a in extra)
            target.channel_formats = tuple(target.channel_formats) + ("float",) * len(extra)
            if target.uint_channels:
                target.uint_channels = dict(target.uint_channels)
    record = [("ssaopost:version", "string", __version__),
              ("ssaopost:settings", "string", settings_record(settings))]
    target.attributes = [a for a in target.attributes if not a[0].startswith("ssaopost:")] + record
    return parts


def _flat_part(image: ExrImage, roles: Roles, composite) -> ExrPart:
    from ..io.channels import catalog

    src = image.parts[roles.color_part]
    color_names = ("R", "G", "B", "A")[:composite.shape[2]]
    names = list(color_names)
    formats = [src.channel_formats[src.channel_names.index(r.name)] for r in roles.color]
    planes = [composite[:, :, c] for c in range(composite.shape[2])]
    skip = {(r.part, r.name) for r in roles.color}
    dropped = []
    for k, stored, logical in catalog(image, roles.view):
        if (k, stored) in skip:
            continue
        part = image.parts[k]
        fmt = part.channel_formats[part.channel_names.index(stored)]
        if fmt == "uint":
            dropped.append(stored)
            continue
        name = logical if logical not in names else f"{part.name or k}.{logical}"
        if name in names:
            continue
        from ..io.channels import ChannelRef

        planes.append(_aligned(image, ChannelRef(k, stored), src, 0.0))
        names.append(name)
        formats.append(fmt)
    if dropped:
        warnings.warn(f"--flatten leaves out uint channels {', '.join(dropped[:5])}"
                      f"{'...' if len(dropped) > 5 else ''}", SsaoPostWarning, stacklevel=3)
    attrs = [a for a in src.attributes if a[0] not in ("name", "view", "multiView")]
    pixels = np.ascontiguousarray(np.stack(planes, axis=-1), dtype=np.float32)
    return replace(src, name=None, pixels=pixels, channel_names=tuple(names),
                   channel_formats=tuple(formats), attributes=attrs, uint_channels={})


def write_debug(debug_dir, stem: str, ao, coc, max_coc: float, overwrite: bool,
                bent=None, *, pending: PendingOutputs | None = None, only=None,
                compression: str | None = None, conf=None) -> list[str]:
    """``<stem>.ao.exr``/``.coc.exr`` (channel Y) and their PNG previews; with bent normals
    (``--ao-bent-normals``) also ``<stem>.bent.exr`` (N.X/N.Y/N.Z, camera space); with the
    AO confidence (GTAO) ``<stem>.aoconf.exr`` (channel Y, 0..1: 1 where the AO rests on seen
    geometry, lower where on off-screen extrapolation or an assumed thickness). Like the
    output: an existing file is replaced only with ``overwrite``. With ``pending`` they are
    published with the frame's other outputs; ``only``: write just these paths."""
    from .debug_views import ao_preview, coc_preview

    folder = Path(debug_dir)
    prepare_debug_dir(folder)
    written = []
    attrs = {"compression": compression} if compression else None

    only = None if only is None else {os.path.abspath(p) for p in only}

    def wanted(p):
        return only is None or os.path.abspath(p) in only

    def put(p, write):
        if wanted(p):
            write(p)
            written.append(str(p))

    def exr(channels):
        return lambda p: write_channels(p, channels, overwrite=overwrite, pending=pending,
                                        attributes=attrs)

    def png(rgb):
        return lambda p: write_png(p, rgb, overwrite=overwrite, pending=pending)

    if ao is not None:
        put(folder / f"{stem}.ao.exr", exr({"Y": ao}))
        put(folder / f"{stem}.ao.png", png(ao_preview(ao)))
    if coc is not None:
        put(folder / f"{stem}.coc.exr", exr({"Y": coc}))
        put(folder / f"{stem}.coc.png", png(coc_preview(coc, max_coc)))
    if conf is not None and ao is not None:
        put(folder / f"{stem}.aoconf.exr", exr({"Y": conf}))
    if bent is not None:
        put(folder / f"{stem}.bent.exr", exr({"N.X": bent[..., 0], "N.Y": bent[..., 1],
                                              "N.Z": bent[..., 2]}))
    return written
