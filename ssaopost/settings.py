"""User settings: frozen dataclasses validated on creation.

Field names match the CLI options (``AOSettings.radius`` is ``--ao-radius``), so TOML presets,
the CLI and the Python API share one vocabulary. A :class:`~ssaopost.errors.SettingsError`
names the option, the value and the allowed range. Derived kernel constants are computed
elsewhere (:mod:`ssaopost.geometry.camera`, the effect modules); settings never reach numba.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field

from .errors import SettingsError

DEPTH_KINDS = ("planar", "radial", "ndc", "inverse")
NORMAL_SPACES = ("auto", "camera", "world")
AO_METHODS = ("gtao", "hemisphere")
AO_QUALITIES = ("low", "medium", "high", "ultra")
DOF_METHODS = ("lens", "gather")
#: Longest accepted focal length (1 km): longer ones overflow the lens arithmetic (1e308 mm
#: made the CoC bound infinite) and no camera has one.
MAX_FOCAL_LENGTH_MM = 1.0e6


def _finite(option, value, lo=None, hi=None, lo_open=False, hi_open=False, allowed=None):
    """Check a float is finite and inside [lo, hi] (open ends where asked)."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok and lo is not None:
        ok = value > lo if lo_open else value >= lo
    if ok and hi is not None:
        ok = value < hi if hi_open else value <= hi
    if not ok:
        if allowed is None:
            lo_s = "" if lo is None else (f"> {lo}" if lo_open else f">= {lo}")
            hi_s = "" if hi is None else (f"< {hi}" if hi_open else f"<= {hi}")
            allowed = "must be a finite number " + " and ".join(s for s in (lo_s, hi_s) if s)
        raise SettingsError(option, value, allowed.strip())


def _integer(option, value, lo, hi):
    if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
        raise SettingsError(option, value, f"must be an integer from {lo} to {hi}")


def _choice(option, value, choices):
    if value not in choices:
        raise SettingsError(option, value, "must be one of " + ", ".join(choices))


class _FromMapping:
    """Mixin: build from a mapping (a TOML table), rejecting unknown keys."""

    @classmethod
    def from_mapping(cls, mapping, *, where="settings"):
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(mapping) - names)
        if unknown:
            raise SettingsError(where, unknown[0], "unknown key; known keys: " + ", ".join(sorted(names)))
        return cls(**dict(mapping))

    def to_dict(self):
        return dataclasses.asdict(self)


@dataclass(frozen=True, kw_only=True)
class CameraSettings(_FromMapping):
    """How to interpret the frame geometrically. ``None`` means: from the file header, else default.

    fov_deg : horizontal field of view in degrees, (0, 180). Overrides focal length and sensor.
    focal_length_mm : lens focal length in mm (default 50 when neither flag nor header gives it).
    sensor_width_mm : sensor (film back) width in mm (default 36).
    depth_kind : 'planar' (distance along the optical axis), 'radial' (distance to the camera
        centre), 'ndc' (OpenGL depth buffer in [0, 1], needs near and far) or 'inverse'
        (1/Z, 0 for sky). None: from the header/sidecar, else detected from the frame.
    near, far : clip distances in scene units, for ``depth_kind='ndc'``.
    camera_file : a JSON sidecar with camera values (see :func:`ssaopost.io.metadata.camera_from_sidecar`);
        it overrides the header, flags override it.
    normal_space : space of the given normals: 'camera' (used as given), 'world' (rotated into
        camera space with the header/sidecar matrix, else a fitted rotation) or None / 'auto'
        (detected against depth, see :func:`ssaopost.geometry.spaces.detect_normal_space`).
    """

    fov_deg: float | None = None
    focal_length_mm: float | None = None
    sensor_width_mm: float | None = None
    depth_kind: str | None = None
    near: float | None = None
    far: float | None = None
    camera_file: str | None = None
    normal_space: str | None = None

    def __post_init__(self):
        if self.normal_space is not None:
            _choice("--normal-space", self.normal_space, NORMAL_SPACES)
        if self.fov_deg is not None:
            _finite("--fov", self.fov_deg, 0, 180, True, True)
        if self.focal_length_mm is not None:
            _finite("--focal-length", self.focal_length_mm, 0, MAX_FOCAL_LENGTH_MM, lo_open=True)
        if self.sensor_width_mm is not None:
            _finite("--sensor-width", self.sensor_width_mm, 0, lo_open=True)
        if self.depth_kind is not None:
            _choice("--depth-kind", self.depth_kind, DEPTH_KINDS)
        if self.near is not None:
            _finite("--near", self.near, 0, lo_open=True)
        if self.far is not None:
            _finite("--far", self.far, 0, lo_open=True)
        if self.near is not None and self.far is not None and not self.far > self.near:
            raise SettingsError("--far", self.far, f"must be greater than --near ({self.near})")
        if self.depth_kind == "ndc" and (self.near is None or self.far is None):
            raise SettingsError("--depth-kind", "ndc", "must come with --near and --far")


@dataclass(frozen=True, kw_only=True)
class AOSettings(_FromMapping):
    """Ambient occlusion.

    method : 'gtao' (horizon-based, converges to a ray-traced AO pass) or 'hemisphere' (the
        paper's kernel of points in the normal-oriented hemisphere).
    radius : AO distance in scene units (a ray-traced AO pass's "distance"); None picks 10 % of
        the median depth of the geometry, reported in the frame's log.
    strength : how much of the AO is composited, 0 (none) to 1 (all). Debug AO is unaffected.
    power : exponent applied to AO before compositing (artistic contrast). Debug AO is unaffected.
    samples : hemisphere kernel size (method 'hemisphere').
    quality : preset of the GTAO sampling (slices and steps); see :mod:`ssaopost.ao.gtao`.
    grid : GTAO computes AO on every ``grid``-th pixel (1: every pixel) and upsamples it
        edge-aware; None: the preset's, one step coarser from 1200x1200 pixels and two from
        2400x2400 (:func:`ssaopost.ao.gtao.grid_divisor`). A fixed grid gives frames of any size
        the same AO work per pixel.
    thickness : assumed thickness of depth-buffer surfaces in scene units, as a fraction of the
        radius (GTAO; limited near curved silhouettes); thin occluders stop occluding behind it.
    denoise : run the edge-aware blur of the AO buffer.
    seed : noise seed; output is deterministic for a given seed.
    bent_normals : also return GTAO bent normals (debug output).
    """

    method: str = "gtao"
    radius: float | None = None
    strength: float = 1.0
    power: float = 1.0
    samples: int = 64
    quality: str = "high"
    grid: int | None = None
    thickness: float = 0.75
    denoise: bool = True
    seed: int = 0
    bent_normals: bool = False

    def __post_init__(self):
        _choice("--ao-method", self.method, AO_METHODS)
        if self.radius is not None:
            _finite("--ao-radius", self.radius, 0, lo_open=True)
        _finite("--ao-strength", self.strength, 0, 1)
        _finite("--ao-power", self.power, 0, 16, lo_open=True)
        _integer("--ao-samples", self.samples, 1, 4096)
        _choice("--ao-quality", self.quality, AO_QUALITIES)
        if self.grid is not None:
            _integer("--ao-grid", self.grid, 1, 8)
        _finite("--ao-thickness", self.thickness, 0, lo_open=True)
        _integer("--ao-seed", self.seed, 0, 2**31 - 1)


@dataclass(frozen=True, kw_only=True)
class DOFSettings(_FromMapping):
    """Depth of field.

    method : 'lens' (layered scatter-as-gather that matches a thin-lens render) or 'gather'
        (the paper's CoC-sized gather with its colour-bleed fix).
    fstop : f-number N; the aperture diameter is focal length / N. None: header, else 2.8.
    focus_distance : planar distance of the focal plane in scene units (None: autofocus).
    focus_pixel : (x, y) pixel whose depth is the focus (None: the image centre).
    max_coc_px : largest blur-disc diameter in pixels; bigger CoCs are clamped. None: 20 px for
        'gather' (the paper's bound), and for 'lens' 5 % of the display width (96 px at
        1920 wide: cinematic blur is not clipped; the lens method's cost barely grows with it).
    blades : aperture blades; 0 is a circular bokeh, 3 or more a regular polygon.
    blade_rotation_deg : rotation of the polygonal aperture in degrees, counter-clockwise, as
        Cycles' ``aperture_rotation``: at 0 an edge's midpoint faces +x (vertices at
        rotation + 180/blades + k 360/blades).
    aperture_ratio : Cycles' aperture ratio (anamorphic bokeh): the aperture is 1/ratio as wide
        as it is tall (its height the CoC), after the blades' rotation; 1 is round, above 1 a
        vertical oval, below 1 a horizontal one. Method 'lens' only.
    aperture_image : path of a greyscale picture of the aperture (white open, grey partly
        transmitting), scaled to each pixel's CoC (its larger side the CoC; x / aperture_ratio);
        seen upright behind the focus, rotated 180 degrees in front. Replaces the blades.
        Method 'lens' only.
    cats_eye : optical vignetting (cat's-eye bokeh): the aperture is intersected with the lens
        barrel, a disc of its radius displaced towards the image centre by cats_eye radii times
        the pixel's distance from the centre over the half diagonal; 0 is off, 1 a barrel
        disc one radius off at the corners. Not with aperture_image. Method 'lens' only.
    units_per_metre : scene units per metre, to turn the focal length in mm into scene units.
    lens_base_coc_px : method 'lens': the largest CoC diameter scattered at full resolution
        (bigger ones blend into half, quarter... resolution, each level holding diameters of
        base/2 to 1.41*base of its own pixels; a frame whose largest CoC is under 2*base stays
        at full resolution). Smaller is faster on strong blur, larger keeps bokeh edges crisper.
    lens_far_layers : method 'lens': depth layers behind the focus (geometric in CoC), composited
        with occlusion; more layers separate a sharper far object from a blurrier one behind it.
    axial_ca : method 'lens': axial chromatic aberration, the relative change of focus distance
        from blue to red (green at the focus distance; 1/S_red = (1 - SHIFT/2)/S, 1/S_blue =
        (1 + SHIFT/2)/S). Positive focuses red farther than blue; 0 is off. See
        :mod:`ssaopost.dof.axial_ca`.
    axial_ca_exact : with ``axial_ca``: run the lens DOF once per channel at its own CoC (three
        runs, exact within the lens model) instead of the half-resolution difference (about
        1.5 runs, fringes softer and weaker).
    """

    method: str = "lens"
    fstop: float | None = None
    focus_distance: float | None = None
    focus_pixel: tuple[int, int] | None = None
    max_coc_px: float | None = None
    blades: int = 0
    blade_rotation_deg: float = 0.0
    aperture_ratio: float = 1.0
    aperture_image: str | None = None
    cats_eye: float = 0.0
    units_per_metre: float = 1.0
    lens_base_coc_px: float = 6.0
    lens_far_layers: int = 3
    axial_ca: float = 0.0
    axial_ca_exact: bool = False

    def __post_init__(self):
        _choice("--dof-method", self.method, DOF_METHODS)
        if self.fstop is not None:
            _finite("--fstop", self.fstop, 0, 1024, lo_open=True)
        if self.focus_distance is not None and self.focus_distance != math.inf:
            _finite("--focus-distance", self.focus_distance, 0, lo_open=True,
                    allowed="must be a number > 0 (inf focuses at infinity)")
        if self.focus_pixel is not None:
            fp = self.focus_pixel
            if (not isinstance(fp, tuple) or len(fp) != 2
                    or not all(isinstance(v, int) and v >= 0 for v in fp)):
                raise SettingsError("--focus-pixel", fp, "must be two non-negative integers X,Y")
        if self.max_coc_px is not None:
            _finite("--max-coc", self.max_coc_px, 0, 4096, lo_open=True)
        if self.blades != 0:
            _integer("--blades", self.blades, 3, 64)
        _finite("--blade-rotation", self.blade_rotation_deg)
        _finite("--aperture-ratio", self.aperture_ratio, 0.1, 10.0)
        if self.aperture_image is not None and (not isinstance(self.aperture_image, str)
                                                or not self.aperture_image.strip()):
            raise SettingsError("--aperture-image", self.aperture_image,
                                "must be the path of a greyscale picture (white open)")
        _finite("--cats-eye", self.cats_eye, 0.0, 1.5)
        if self.cats_eye > 0.0 and self.aperture_image is not None:
            raise SettingsError("--cats-eye", self.cats_eye,
                                "does not combine with --aperture-image; leave one out")
        if self.aperture_image is not None and not os.path.isfile(self.aperture_image):
            raise SettingsError("--aperture-image", self.aperture_image,
                                "is not a readable file; give a greyscale picture (white open)")
        _finite("--units-per-metre", self.units_per_metre, 0, lo_open=True)
        _finite("--lens-base-coc", self.lens_base_coc_px, 1, 64)
        _integer("--lens-far-layers", self.lens_far_layers, 1, 8)
        _finite("--axial-ca", self.axial_ca, -1, 1)
        if not isinstance(self.axial_ca_exact, bool):
            raise SettingsError("--axial-ca-exact", self.axial_ca_exact, "must be true or false")
        if self.axial_ca != 0 and self.method != "lens":
            raise SettingsError("--axial-ca", self.axial_ca, "needs --dof-method lens")


@dataclass(frozen=True, kw_only=True)
class ChannelMap(_FromMapping):
    """Channel names for each role; None means: detect."""

    color: tuple[str, ...] | None = None
    depth: str | None = None
    normals: tuple[str, str, str] | None = None
    ao_layer: str | None = None
    view: str | None = None          # multi-view files: the view to process (None: default view)
    albedo_layer: str | None = None  # LAYER.R/G/B diffuse albedo for multi-bounce AO

    def __post_init__(self):
        if self.color is not None and len(self.color) not in (3, 4):
            raise SettingsError("--color-channels", ",".join(self.color), "needs 3 or 4 names R,G,B[,A]")
        if self.normals is not None and len(self.normals) != 3:
            raise SettingsError("--normal-channels", ",".join(self.normals), "needs 3 names X,Y,Z")


#: ``--compression`` names (OpenEXR's codecs, as OpenImageIO spells them); dwaa and dwab take
#: an optional ``:LEVEL`` (OpenEXR's default 45; higher is smaller and lossier). htj2k is
#: OpenEXR's high-throughput JPEG 2000 (256-line chunks; htj2k32 for 32), where the installed
#: OpenImageIO can write it (checked when used: :func:`ssaopost.io.exr.output_compression`).
COMPRESSIONS = ("zip", "zips", "piz", "rle", "none", "dwaa", "dwab", "htj2k", "htj2k32", "htj2k256")


def check_compression_name(value) -> str:
    """``value`` lower-cased if it names a compression of :data:`COMPRESSIONS` (with a level for
    dwaa/dwab); raises :class:`SettingsError` otherwise."""
    allowed = "expected zip, zips, piz, rle, none, dwaa[:LEVEL], dwab[:LEVEL] or htj2k"
    if not isinstance(value, str):
        raise SettingsError("--compression", value, allowed)
    text = value.strip().lower()
    name, colon, level = text.partition(":")
    if name not in COMPRESSIONS:
        raise SettingsError("--compression", value, allowed)
    if colon:
        if name not in ("dwaa", "dwab"):
            raise SettingsError("--compression", value, f"{name} takes no level; only dwaa and dwab do")
        try:
            lv = float(level)
        except ValueError:
            lv = math.nan
        if not (math.isfinite(lv) and lv > 0):
            raise SettingsError("--compression", value, "the DWA level must be a number > 0, e.g. dwaa:45")
    return text


@dataclass(frozen=True, kw_only=True)
class OutputSettings(_FromMapping):
    """What to write besides the composite."""

    overwrite: bool = False
    debug_dir: str | None = None
    debug_channels: bool = False
    flatten: bool = False            # one flat part (composite, Z, camera-space N) instead of the input's parts
    compression: str | None = None   # EXR compression of the outputs (None: each input part's own)

    def __post_init__(self):
        if self.compression is not None:
            object.__setattr__(self, "compression", check_compression_name(self.compression))


@dataclass(frozen=True, kw_only=True)
class Settings:
    """Everything one frame needs. ``ao``/``dof`` None turns that effect off."""

    camera: CameraSettings = field(default_factory=CameraSettings)
    ao: AOSettings | None = field(default_factory=AOSettings)
    dof: DOFSettings | None = field(default_factory=DOFSettings)
    channels: ChannelMap = field(default_factory=ChannelMap)
    output: OutputSettings = field(default_factory=OutputSettings)

    def to_dict(self):
        return dataclasses.asdict(self)

    def __post_init__(self):
        # Cross-check what can be checked before any frame is read.
        cam, dof = self.camera, self.dof
        if dof is not None and dof.focus_distance is not None and cam.focal_length_mm is not None \
                and cam.fov_deg is None:
            focal_world = cam.focal_length_mm * 1e-3 * dof.units_per_metre
            if not dof.focus_distance > focal_world:
                raise SettingsError("--focus-distance", dof.focus_distance,
                                    f"must be greater than the focal length ({focal_world:g} scene units)")
