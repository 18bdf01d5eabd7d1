"""Optics of the thin lens: the circle of confusion, the CoC bounds and the focus distance.

Pure numpy (the per-pixel CoC runs in :mod:`ssaopost._kernels.image`). The camera these
formulas use is :class:`ssaopost.geometry.camera.Camera`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import SettingsError, SsaoPostWarning
from ..geometry.camera import Camera, _rows2d
from ..settings import DOFSettings


@dataclass(frozen=True)
class LensConstants:
    """Plain numbers the CoC needs: diameter_px(Z) = aperture * f_px * (1/S - 1/Z)."""

    aperture_world: float      # aperture diameter f/N in scene units
    f_px: float
    focus_distance: float      # planar, scene units
    max_coc_px: float

    @property
    def coc_at_infinity_px(self) -> float:
        return self.aperture_world * self.f_px / self.focus_distance


#: The paper's CoC bound, the default for its gather method.
GATHER_MAX_COC_PX = 20.0
#: Default CoC bound of the lens method, as a fraction of the display width (2.5 % is the
#: usual floor for cinematic blur; 5 % leaves headroom at f/1.4 close-ups).
LENS_MAX_COC_FRACTION = 0.05


def max_coc_for(dof: DOFSettings, camera: Camera) -> float:
    """The CoC bound in pixels: the user's, else the method's default."""
    if dof.max_coc_px is not None:
        return float(dof.max_coc_px)
    if dof.method == "gather":
        return GATHER_MAX_COC_PX
    display_width = camera.f_px * camera.sensor_width_mm / camera.focal_length_mm
    return max(GATHER_MAX_COC_PX, LENS_MAX_COC_FRACTION * display_width)


def lens_constants(camera: Camera, dof: DOFSettings, focus_distance: float,
                   fstop: float) -> LensConstants:
    focal_world = camera.focal_length_mm * 1e-3 * dof.units_per_metre
    return LensConstants(focal_world / fstop, camera.f_px, float(focus_distance),
                         max_coc_for(dof, camera))


def coc_px(depth_planar: np.ndarray, lens: LensConstants) -> np.ndarray:
    """Signed circle-of-confusion diameter in pixels, float32 (negative in front of focus).

    This is the exact blur-disc diameter of a thin lens of aperture diameter A = f/N focused on
    the plane at distance S, measured in the pinhole image: ``A * f_px * (1/S - 1/Z)``. It is
    the model Cycles renders (within 1 %); the textbook sensor-side form adds the factor
    S / (S - f), which Blender's Defocus node uses. Sky (Z = inf) gets the far limit A f_px / S.
    Values are clamped to +-max_coc_px.
    """
    from .._kernels.image import signed_coc

    z = np.ascontiguousarray(depth_planar)
    if z.dtype not in (np.float32, np.float64):
        z = z.astype(np.float64)    # (images are float32; a float64 depth keeps its precision)
    out = np.empty(z.shape, np.float32)
    # per pixel in float64: clamp(A f_px (1/S - 1/Z)), Z <= 0 or NaN as 1/Z = inf
    signed_coc(_rows2d(z), float(lens.aperture_world * lens.f_px),
               float(1.0 / lens.focus_distance), float(lens.max_coc_px), _rows2d(out))
    return out


def autofocus_distance(depth_planar: np.ndarray, pixel: tuple[int, int] | None = None,
                       window: int = 5) -> float:
    """Focus distance from the median depth of a small window (sky-robust).

    ``pixel`` is (x, y) in array coordinates; default the image centre (the paper's behaviour).
    Sky pixels in the window are ignored; a window entirely of sky focuses at infinity.
    """
    h, w = depth_planar.shape
    if pixel is None:
        x, y = w // 2, h // 2
    else:
        x, y = pixel
        if not (0 <= x < w and 0 <= y < h):
            raise SettingsError("--focus-pixel", f"{x},{y}", f"must lie inside the {w}x{h} image")
    r = window // 2
    patch = depth_planar[max(0, y - r):y + r + 1, max(0, x - r):x + r + 1]
    finite = patch[np.isfinite(patch)]
    if finite.size == 0:
        return math.inf
    return float(np.median(finite))


def check_focus(focus_distance: float, camera: Camera, dof: DOFSettings, *, from_user: bool) -> float:
    """A focus distance must lie beyond the focal length. User values error; autofocus clamps."""
    focal_world = camera.focal_length_mm * 1e-3 * dof.units_per_metre
    if focus_distance > focal_world * 1.0001:
        return focus_distance
    if from_user:
        raise SettingsError("--focus-distance", focus_distance,
                            f"must be greater than the focal length ({focal_world:g} scene units)")
    clamped = focal_world * 1.01
    warnings.warn(f"autofocus found depth {focus_distance:g}, not beyond the focal length "
                  f"{focal_world:g}; focusing at {clamped:g} instead", SsaoPostWarning, stacklevel=2)
    return clamped


def resolve_focus(depth_view: np.ndarray, camera: Camera, settings: DOFSettings,
                  header_focus: float | None = None, centre=None) -> tuple[float, str]:
    """Focus distance and where it came from: flag, pixel autofocus, header, centre autofocus.

    ``centre`` is the (x, y) array pixel of the display window's centre (with overscan it is not
    the array's centre); default the array centre."""
    if settings.focus_distance is not None:
        return check_focus(settings.focus_distance, camera, settings, from_user=True), "flag"
    if settings.focus_pixel is not None:
        d = autofocus_distance(depth_view, settings.focus_pixel)
        return check_focus(d, camera, settings, from_user=False), "focus pixel"
    if header_focus is not None and math.isfinite(header_focus) and header_focus > 0:
        return check_focus(header_focus, camera, settings, from_user=False), "header"
    d = autofocus_distance(depth_view, centre)
    return check_focus(d, camera, settings, from_user=False), "centre autofocus"


def compute_coc(depth_view: np.ndarray, camera: Camera, settings: DOFSettings,
                focus_distance: float, fstop: float) -> tuple[np.ndarray, LensConstants]:
    """Signed CoC diameter (H, W) float32 in pixels, negative in front of the focal plane."""
    lens = lens_constants(camera, settings, focus_distance, fstop)
    return coc_px(depth_view, lens), lens
