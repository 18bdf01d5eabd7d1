"""Options shared by ``apply`` and ``batch``, and their translation into library settings.

Every effect option defaults to None on the click side, so a ``--config`` preset (which fills
click's default map) and the library's dataclass defaults both show through; the help text
quotes the dataclass default. Settings errors become usage errors (exit 2) naming the option.
"""

from __future__ import annotations

import dataclasses
import functools

import click


def _csv(n_allowed):
    def convert(ctx, param, value):
        if value is None:
            return None
        if isinstance(value, (list, tuple)):
            parts = [str(v) for v in value]
        else:
            parts = [p.strip() for p in str(value).split(",") if p.strip()]
        if len(parts) not in n_allowed:
            raise click.BadParameter(f"{value!r}: expected {' or '.join(map(str, n_allowed))} "
                                     "comma-separated names", ctx=ctx, param=param)
        return tuple(parts)
    return convert


def _pixel(ctx, param, value):
    if value is None:
        return None
    try:
        if isinstance(value, (list, tuple)):
            x, y = (int(v) for v in value)
        else:
            x, y = (int(v) for v in str(value).split(","))
    except ValueError:
        raise click.BadParameter(f"{value!r}: expected X,Y in pixels, e.g. 320,180",
                                 ctx=ctx, param=param) from None
    return (x, y)


def _defaults():
    from ssaopost.settings import AOSettings, DOFSettings

    return AOSettings(), DOFSettings()


_AO, _DOF = None, None


def _d(obj, name):
    return f"default {getattr(obj, name)}"


def effect_options(fn):
    """All channel, camera, AO, DOF and output options (one definition for every command)."""
    global _AO, _DOF
    if _AO is None:
        _AO, _DOF = _defaults()
    ao, dof = _AO, _DOF
    opts = [
        # channels
        click.option("--color-channels", callback=_csv((3, 4)), metavar="R,G,B[,A]",
                     help="Colour channel names (default: detected)."),
        click.option("--depth-channel", metavar="NAME", help="Depth channel (default: detected: Z, depth.Z, <layer>.Depth.Z)."),
        click.option("--normal-channels", callback=_csv((3,)), metavar="X,Y,Z",
                     help="Camera-space normal channels (default: detected N.X/Y/Z, <layer>.Normal.X/Y/Z); none: rebuilt from depth."),
        click.option("--ao-channels", "ao_layer", metavar="LAYER",
                     help="Apply AO only to this layer's LAYER.R/G/B (e.g. a diffuse or ambient pass): colour = colour - pass*(1-AO). Default: AO multiplies the whole colour."),
        # camera
        click.option("--fov", "fov_deg", type=float, metavar="DEG", help="Horizontal field of view in degrees (overrides focal length)."),
        click.option("--focal-length", "focal_length_mm", type=float, metavar="MM", help="Lens focal length in mm (default: header, else 50)."),
        click.option("--sensor-width", "sensor_width_mm", type=float, metavar="MM", help="Sensor width in mm (default: header, else 36)."),
        click.option("--depth-kind", type=click.Choice(["planar", "radial", "ndc", "inverse"]), help="What the depth channel holds: planar, radial (distance to the camera), ndc, inverse (1/Z) (default: header, else detected)."),
        click.option("--normal-space", type=click.Choice(["auto", "camera", "world"]), help="Space of the normal channels: camera (used as given), world (rotated with the camera matrix, else a fitted rotation), auto (detected against depth; default)."),
        click.option("--camera", "camera_file", type=click.Path(dir_okay=False), metavar="FILE.json|SHOT.usd[:/PRIM]", help="Camera sidecar (focal_length_mm, sensor_width_mm, fov_deg, fstop, focus_distance, depth_kind, world_to_camera, or header attribute names), or a USD UsdGeom.Camera read at each frame's time code (its file-name frame number; needs pip install 'ssaopost[usd]'); overrides the header."),
        click.option("--view", metavar="NAME", help="Multi-view files: the view to process (default: the file's default view); in batch inputs it also fills %V (the name) and %v (its first letter), as in shot.%V.####.exr."),
        click.option("--near", type=float, metavar="UNITS", help="Near clip distance (for --depth-kind ndc)."),
        click.option("--far", type=float, metavar="UNITS", help="Far clip distance (for --depth-kind ndc)."),
        # AO
        click.option("--no-ao", is_flag=True, default=None, help="Turn ambient occlusion off."),
        click.option("--ao-method", type=click.Choice(["gtao", "hemisphere"]), help=f"AO method ({_d(ao, 'method')}; hemisphere is the paper's)."),
        click.option("--ao-radius", type=float, metavar="UNITS", help="AO distance in scene units (default: 10% of the median geometry depth)."),
        click.option("--ao-strength", type=float, help=f"How much AO is composited, 0..1 ({_d(ao, 'strength')})."),
        click.option("--ao-power", type=float, help=f"Exponent on AO before compositing ({_d(ao, 'power')})."),
        click.option("--ao-samples", type=int, help=f"Hemisphere kernel size ({_d(ao, 'samples')})."),
        click.option("--ao-quality", type=click.Choice(["low", "medium", "high", "ultra"]), help=f"GTAO sampling preset ({_d(ao, 'quality')})."),
        click.option("--ao-grid", type=int, metavar="N", help="GTAO: compute AO on every N-th pixel, 1..8 (default: the preset's 2, 3 from 1200x1200 pixels, 4 from 2400x2400)."),
        click.option("--ao-thickness", type=float, help=f"Assumed surface thickness, as a fraction of the AO radius ({_d(ao, 'thickness')})."),
        click.option("--ao-denoise/--no-ao-denoise", default=None, help="Edge-aware blur of the AO buffer (default on)."),
        click.option("--ao-seed", type=int, help=f"Noise seed ({_d(ao, 'seed')})."),
        click.option("--ao-albedo-channels", "albedo_layer", metavar="LAYER", help="Multi-bounce AO (GTAO's approximation) from this layer's LAYER.R/G/B diffuse albedo; the debug AO stays the single-bounce pass quantity."),
        click.option("--ao-bent-normals", is_flag=True, default=None, help="GTAO: also write bent normals (<stem>.bent.exr in --debug-dir)."),
        # DOF
        click.option("--no-dof", is_flag=True, default=None, help="Turn depth of field off."),
        click.option("--dof-method", type=click.Choice(["lens", "gather"]), help=f"DOF method ({_d(dof, 'method')}; gather is the paper's)."),
        click.option("--fstop", type=float, metavar="N", help="f-number; aperture diameter = focal length / N (default: header, else 2.8)."),
        click.option("--focus-distance", type=float, metavar="UNITS", help="Planar focus distance in scene units (default: autofocus)."),
        click.option("--focus-pixel", callback=_pixel, metavar="X,Y", help="Autofocus on the median depth around this pixel (default: image centre)."),
        click.option("--max-coc", "max_coc_px", type=float, metavar="PX", help="Largest blur diameter in pixels (default: 5% of the image width for lens, at least 20; 20 for gather)."),
        click.option("--lens-base-coc", "lens_base_coc_px", type=float, metavar="PX", help=f"Lens method: largest CoC scattered at full resolution; bigger blur uses coarser levels (1..64, {_d(dof, 'lens_base_coc_px')})."),
        click.option("--lens-far-layers", type=int, metavar="N", help=f"Lens method: depth layers behind the focus (1..8, {_d(dof, 'lens_far_layers')})."),
        click.option("--blades", type=int, help="Aperture blades: 0 round bokeh (default), 3+ polygon."),
        click.option("--blade-rotation", "blade_rotation_deg", type=float, metavar="DEG", help="Rotation of the polygonal aperture, as Cycles' aperture rotation (default 0: an edge faces +x)."),
        click.option("--aperture-image", "aperture_image", type=str, metavar="FILE", help="Custom bokeh: a greyscale picture of the aperture (white open; PNG, TIFF, EXR...) scaled to each pixel's CoC, energy kept (lens method; replaces --blades)."),
        click.option("--cats-eye", "cats_eye", type=float, metavar="AMOUNT", help="Cat's-eye bokeh (optical vignetting): the aperture clipped by the lens barrel, a disc displaced AMOUNT radii at the frame corners, in proportion towards the centre (0 off, default; up to 1.5; lens method)."),
        click.option("--aperture-ratio", "aperture_ratio", type=float, metavar="R", help="Anamorphic bokeh, as Cycles' aperture ratio: the aperture 1/R as wide as tall (default 1 round; 2 a vertical oval; lens method)."),
        click.option("--axial-ca", type=float, metavar="SHIFT", help="Lens method: axial chromatic aberration, the relative change of focus distance from blue to red (green at the focus; positive focuses red farther, e.g. 0.05; default 0: off)."),
        click.option("--axial-ca-exact", is_flag=True, default=None, help="With --axial-ca: the lens DOF once per colour channel (exact, 3x the time) instead of the half-resolution difference (about 1.5x)."),
        click.option("--units-per-metre", type=float, help="Scene units per metre, to convert the focal length (default 1: scene in metres; a USD --camera gives 1/metersPerUnit)."),
        # output
        click.option("--overwrite", is_flag=True, default=None, help="Replace existing outputs."),
        click.option("--debug-dir", type=click.Path(file_okay=False), help="Write <stem>.ao.exr/.coc.exr (channel Y) and PNG previews here; with GTAO also <stem>.aoconf.exr (Y, 0..1: lower where the AO is a guess)."),
        click.option("--debug-channels", is_flag=True, default=None, help="Add AO.Y and CoC.Y channels (and with GTAO AO.conf, its confidence 0..1) to the output EXR."),
        click.option("--flatten", is_flag=True, default=None, help="Write one flat part (composite R,G,B[,A], Z, camera-space N.X/Y/Z) instead of keeping the input's parts."),
        click.option("--compression", metavar="NAME[:LEVEL]", help="EXR compression of the outputs and debug EXRs: zip (16 lines), zips, piz, rle, none, dwaa[:LEVEL], dwab[:LEVEL] (lossy, level default 45), htj2k where OpenImageIO supports it (default: each input part's own)."),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


_GROUPS = {
    "camera": ("fov_deg", "focal_length_mm", "sensor_width_mm", "depth_kind", "near", "far",
               "camera_file", "normal_space"),
    "ao": ("ao_method", "ao_radius", "ao_strength", "ao_power", "ao_samples", "ao_quality",
           "ao_grid", "ao_thickness", "ao_denoise", "ao_seed", "ao_bent_normals"),
    "dof": ("dof_method", "fstop", "focus_distance", "focus_pixel", "max_coc_px", "blades",
            "blade_rotation_deg", "aperture_ratio", "aperture_image", "cats_eye", "units_per_metre",
            "lens_base_coc_px", "lens_far_layers", "axial_ca", "axial_ca_exact"),
    "channels": ("color_channels", "depth_channel", "normal_channels", "ao_layer", "view",
                 "albedo_layer"),
    "output": ("overwrite", "debug_dir", "debug_channels", "flatten", "compression"),
}
EFFECT_OPTION_NAMES = tuple(n for g in _GROUPS.values() for n in g) + ("no_ao", "no_dof")


def build_settings(kw: dict):
    """Library :class:`~ssaopost.settings.Settings` from the parsed options (None = default)."""
    from ssaopost.settings import (
        AOSettings,
        CameraSettings,
        ChannelMap,
        DOFSettings,
        OutputSettings,
        Settings,
    )

    def given(names, strip=""):
        out = {}
        for n in names:
            v = kw.get(n)
            if v is not None:
                out[n[len(strip):] if strip and n.startswith(strip) else n] = v
        return out

    camera = CameraSettings(**given(_GROUPS["camera"]))
    ao_kw = given(_GROUPS["ao"], "ao_")
    dof_kw = given(_GROUPS["dof"], "dof_")
    ch = given(_GROUPS["channels"])
    channels = ChannelMap(color=ch.get("color_channels"), depth=ch.get("depth_channel"),
                          normals=ch.get("normal_channels"), ao_layer=ch.get("ao_layer"),
                          view=ch.get("view"), albedo_layer=ch.get("albedo_layer"))
    output = OutputSettings(**{k: bool(v) if k not in ("debug_dir", "compression") else v
                               for k, v in given(_GROUPS["output"]).items()})
    ao = None if kw.get("no_ao") else AOSettings(**ao_kw)
    dof = None if kw.get("no_dof") else DOFSettings(**dof_kw)
    return Settings(camera=camera, ao=ao, dof=dof, channels=channels, output=output)


def settings_or_usage_error(kw: dict):
    """:func:`build_settings`, with a settings error turned into click's exit-2 usage error."""
    from ssaopost.errors import SettingsError, SsaoPostError

    try:
        settings = build_settings(kw)
        if settings.output.compression:   # can this OpenImageIO write it? (before any frame)
            from ssaopost.io.exr import output_compression

            output_compression(settings.output.compression)
    except SettingsError as exc:
        raise click.UsageError(str(exc)) from None
    _check_usd_camera(settings)
    if settings.camera.camera_file and parse_usd_camera_spec(settings) is None:
        # checked as strictly as the flags, before any frame (each frame reads it again)
        from ssaopost.io.metadata import camera_from_sidecar

        try:
            camera_from_sidecar(settings.camera.camera_file)
        except SsaoPostError as exc:
            raise click.UsageError(str(exc)) from None
    return settings


def parse_usd_camera_spec(settings):
    """The ``--camera`` value as a USD camera reference, or None for a JSON sidecar."""
    from ssaopost.io.usd_camera import parse_usd_camera

    return parse_usd_camera(settings.camera.camera_file)


def _check_usd_camera(settings) -> None:
    """A USD ``--camera``: the library installed, the stage and camera there (before any frame)."""
    from ssaopost.errors import InputError
    from ssaopost.io.usd_camera import check_usd_camera

    spec = parse_usd_camera_spec(settings)
    if spec is not None:
        try:
            check_usd_camera(spec)
        except InputError as exc:
            raise click.UsageError(str(exc)) from None


def pass_effect_options(fn):
    """Collect the effect options into one dict argument ``effect_kw``."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        effect_kw = {n: kwargs.pop(n) for n in EFFECT_OPTION_NAMES if n in kwargs}
        return fn(*args, effect_kw=effect_kw, **kwargs)
    return effect_options(wrapper)


def describe(result) -> str:
    """One human line about a processed frame."""
    bits = []
    info = result.info
    if "ao_radius" in info:
        bits.append(f"AO r={info['ao_radius']:.4g}")
    if "focus_distance" in info:
        bits.append(f"DOF f/{info['fstop']:.3g} focus {info['focus_distance']:.4g}")
    t = result.timings.get("total", 0.0)
    return f"wrote {result.output} ({', '.join(bits) or 'no effects'}) in {t:.2f} s"


__all__ = ["effect_options", "pass_effect_options", "build_settings", "settings_or_usage_error",
           "describe", "dataclasses"]


# --------------------------------------------------------------------------- --config presets

def _config_keys(command: click.Command, skip) -> dict:
    """Preset key (an option's long name, dashes or underscores) -> parameter name."""
    keys = {}
    for p in command.params:
        if not isinstance(p, click.Option) or p is skip or p.name in (None, "help"):
            continue
        for name in [p.name] + [o[2:] for o in p.opts if o.startswith("--")]:
            keys[name.replace("_", "-")] = p.name
    return keys


def _load_config(ctx, param, value):
    """Eager: read the TOML preset into ``ctx.default_map`` before the other options parse."""
    if value is None or ctx.resilient_parsing:
        return
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    import os
    import stat

    try:
        if not stat.S_ISREG(os.stat(value).st_mode):   # a FIFO would block the read
            raise click.BadParameter(f"{value}: not a regular file", ctx=ctx, param=param)
        with open(value, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise click.BadParameter(f"{value}: cannot read: {exc.strerror}", ctx=ctx, param=param) from None
    except tomllib.TOMLDecodeError as exc:
        raise click.BadParameter(f"{value}: not valid TOML: {exc}", ctx=ctx, param=param) from None
    except UnicodeDecodeError:
        raise click.BadParameter(f"{value}: not UTF-8 text (TOML presets are UTF-8)", ctx=ctx,
                                 param=param) from None
    keys = _config_keys(ctx.command, param)
    params = {p.name: p for p in ctx.command.params}
    defaults = {}
    for key, v in data.items():
        name = keys.get(key.replace("_", "-"))
        if name is None:
            import difflib

            close = difflib.get_close_matches(key.replace("_", "-"), sorted(keys), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else \
                f" (the preset is flat: one key per option of `{ctx.info_name}`, e.g. ao-radius = 0.3)"
            raise click.BadParameter(f"{value}: unknown key {key!r}{hint}", ctx=ctx, param=param)
        opt = params[name]
        why = _preset_type_error(opt, v)
        if why:
            raise click.BadParameter(f"{value}: key {key!r} = {_toml_shown(v)} {why}", ctx=ctx,
                                     param=param)
        if isinstance(v, list) and not opt.multiple and opt.nargs == 1:
            v = ",".join(str(x) for x in v)  # focus-pixel = [320, 180] -> "320,180"
        defaults[name] = v
    ctx.default_map = {**(ctx.default_map or {}), **defaults}


def _toml_shown(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    kind = {int: "an integer", float: "a number", str: "a string", list: "a list",
            dict: "a table"}.get(type(v), f"a {type(v).__name__}")
    text = repr(v) if isinstance(v, str) else str(v)
    return f"{text[:60]} ({kind})"


def _preset_type_error(opt: click.Parameter, v) -> str | None:
    """Why preset value ``v`` does not suit option ``opt``, or None. Nothing is coerced: a
    boolean is no number (``fstop = true``), a fraction no integer (``ao-samples = 3.7``), a
    number no name or path (``debug-dir = 5``)."""
    def number(x):
        return isinstance(x, (int, float)) and not isinstance(x, bool)

    if getattr(opt, "is_flag", False):
        return None if isinstance(v, bool) else "must be true or false"
    if isinstance(opt.type, click.types.IntParamType):
        return None if isinstance(v, int) and not isinstance(v, bool) else "must be an integer"
    if isinstance(opt.type, click.types.FloatParamType):
        return None if number(v) else "must be a number"
    if isinstance(v, list) and opt.callback is not None:   # focus-pixel = [320, 180]
        return None if all(isinstance(x, str) or number(x) for x in v) else \
            "must be a list of names or numbers"
    return None if isinstance(v, str) else "must be a string"


def config_option(fn):
    """``--config PRESET.toml``: defaults for any of the command's options; flags override."""
    return click.option(
        "--config", type=click.Path(exists=True, dir_okay=False), metavar="PRESET.toml",
        is_eager=True, expose_value=False, callback=_load_config,
        help="TOML preset of option defaults, one flat key per option (ao-radius = 0.3, "
             "dof-method = \"lens\", no-ao = true); command-line flags override it; an unknown "
             "key is an error.")(fn)
