"""Camera model and depth linearisation. Pure numpy.

The thin-lens circle of confusion built on this camera is in :mod:`ssaopost.dof.optics`.

Conventions (documented in docs/conventions.md):
- Camera space is right-handed: +X right, +Y up, the camera looks down -Z.
- Image row 0 is the top. The centre of array pixel (i, j) is at
  ``x = (i + 0.5 - cx) / f_px * Z``, ``y = -(j + 0.5 - cy) / f_px * Z``, ``z = -Z`` where Z is
  the planar depth (distance along the optical axis).
- The focal length in pixels is measured on the display window's width; with overscan the
  principal point (cx, cy) is where the display window's centre falls in the data array.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import SettingsError
from ..settings import CameraSettings

DEFAULT_FOCAL_LENGTH_MM = 50.0
DEFAULT_SENSOR_WIDTH_MM = 36.0
DEFAULT_FSTOP = 2.8

#: Depth values at or beyond this are sky (renderers write 1e10, FLT_MAX or inf for "no hit").
SKY_DEPTH = 1.0e9


@dataclass(frozen=True)
class Camera:
    """A resolved pinhole camera for one frame (array coordinates, pixels)."""

    width: int
    height: int
    f_px: float
    cx: float
    cy: float
    focal_length_mm: float
    sensor_width_mm: float
    sources: dict = field(default_factory=dict, compare=False)

    @property
    def fov_deg(self) -> float:
        return math.degrees(2.0 * math.atan(0.5 * self.width / self.f_px))

    def pixel_to_view(self, i, j, depth_planar):
        """Camera-space position of pixel centres; inverse of :meth:`view_to_pixel`."""
        z = np.asarray(depth_planar, dtype=np.float64)
        x = (np.asarray(i, dtype=np.float64) + 0.5 - self.cx) / self.f_px * z
        y = -(np.asarray(j, dtype=np.float64) + 0.5 - self.cy) / self.f_px * z
        return x, y, -z

    def view_to_pixel(self, x, y, z):
        """Continuous pixel index (i, j) and planar depth of camera-space points (z < 0)."""
        depth = -np.asarray(z, dtype=np.float64)
        i = np.asarray(x, dtype=np.float64) * self.f_px / depth + self.cx - 0.5
        j = -np.asarray(y, dtype=np.float64) * self.f_px / depth + self.cy - 0.5
        return i, j, depth


def resolve_camera(settings: CameraSettings, width: int, height: int, *,
                   display_width: int | None = None, offset_x: float = 0.0,
                   offset_y: float = 0.0, display_height: int | None = None,
                   header: dict | None = None) -> Camera:
    """Resolve the camera for an array of ``width`` x ``height`` pixels.

    Precedence per value: flags (``settings``), then the file header (``header``: a dict of
    already-parsed values such as ``focal_length_mm``), then the defaults (50 mm on 36 mm).
    ``offset_x/y`` is the data window origin relative to the display window origin.
    """
    header = header or {}
    sources = {}
    dw = display_width or width
    dh = display_height or height

    def pick(name, default):
        value = getattr(settings, name)
        if value is not None:
            sources[name] = "flag"
            return value
        if header.get(name) is not None:
            sources[name] = header.get("_source", {}).get(name, "header")
            return header[name]
        sources[name] = "default"
        return default

    sensor = pick("sensor_width_mm", DEFAULT_SENSOR_WIDTH_MM)
    if settings.fov_deg is not None:
        f_px = 0.5 * dw / math.tan(math.radians(settings.fov_deg) * 0.5)
        focal = f_px * sensor / dw
        sources["focal_length_mm"] = "from --fov"
        sources["fov_deg"] = "flag"
    elif settings.focal_length_mm is None and header.get("fov_deg") is not None:
        f_px = 0.5 * dw / math.tan(math.radians(header["fov_deg"]) * 0.5)
        focal = f_px * sensor / dw
        sources["fov_deg"] = header.get("_source", {}).get("fov_deg", "header")
    else:
        focal = pick("focal_length_mm", DEFAULT_FOCAL_LENGTH_MM)
        f_px = focal / sensor * dw
    if not (math.isfinite(f_px) and f_px > 0 and math.isfinite(focal) and focal > 0):
        # (a header's or sidecar's values: the flags are range-checked in the settings)
        raise SettingsError("focal length", focal, f"with a sensor width of {sensor:g} mm it gives "
                            f"{f_px:g} pixels (from {sources.get('focal_length_mm', 'the field of view')}); "
                            "give --focal-length and --sensor-width, or --fov")
    cx = 0.5 * dw - offset_x
    cy = 0.5 * dh - offset_y
    return Camera(int(width), int(height), float(f_px), float(cx), float(cy), float(focal),
                  float(sensor), sources)


def _rows2d(a: np.ndarray) -> np.ndarray:
    """A C-contiguous array of any shape as a 2-D view for the row kernels (an image as is)."""
    return a if a.ndim == 2 else a.reshape(1, -1)


def sky_mask(depth_raw: np.ndarray) -> np.ndarray:
    """True where a raw depth value means "no geometry": inf, NaN, <= 0 or >= SKY_DEPTH."""
    with np.errstate(invalid="ignore"):
        return ~(np.isfinite(depth_raw) & (depth_raw > 0) & (depth_raw < SKY_DEPTH))


def linearize_depth(depth_raw: np.ndarray, kind: str, camera: Camera,
                    near: float | None = None, far: float | None = None) -> np.ndarray:
    """Planar depth (float32, +inf for sky) from a raw depth channel.

    kind 'planar' is used as is; 'radial' (distance to the camera centre) is divided by the
    length of each pixel's ray direction; 'ndc' is an OpenGL depth buffer value d in [0, 1]
    with clip distances ``near``/``far``: Z = 2 n f / (f + n - (2 d - 1)(f - n)); d = 1 is sky.
    Linearising once here is the fix the paper proposes in its section 4.2.1.
    """
    raw = np.asarray(depth_raw, dtype=np.float32)
    if kind == "ndc":
        if near is None or far is None:
            raise SettingsError("--depth-kind", "ndc", "must come with --near and --far")
        d = raw.astype(np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            valid = np.isfinite(d) & (d >= 0) & (d < 1.0)
            z_ndc = 2.0 * d - 1.0
            planar = 2.0 * near * far / (far + near - z_ndc * (far - near))
        out = np.where(valid, planar, np.inf).astype(np.float32)
        return out
    from .._kernels import use_kernels

    if use_kernels():
        from .._kernels.image import planar_depth

        out = np.empty(raw.shape, np.float32)
        raw2 = _rows2d(np.ascontiguousarray(raw))
        planar_depth(raw2, float(SKY_DEPTH), _rows2d(out), np.empty(raw2.shape[0]))  # sky -> inf
    else:
        out = np.where(sky_mask(raw), np.float32(np.inf), raw).astype(np.float32)
    if kind == "radial":
        h, w = raw.shape
        i = (np.arange(w, dtype=np.float64) + 0.5 - camera.cx) / camera.f_px
        j = (np.arange(h, dtype=np.float64) + 0.5 - camera.cy) / camera.f_px
        ray_len = np.sqrt(1.0 + i[None, :] ** 2 + j[:, None] ** 2)
        out = (out / ray_len).astype(np.float32)
    return out
