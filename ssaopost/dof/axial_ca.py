"""Axial (longitudinal) chromatic aberration of the lens DOF (``--axial-ca SHIFT``).

Model. Each colour channel has its own focus distance, the aperture is shared: green focuses
at the focus distance S, red and blue at 1/S_red = (1 - SHIFT/2)/S and 1/S_blue = (1 + SHIFT/2)/S.
SHIFT > 0 focuses red farther and blue nearer than green (an undercorrected singlet: red
refracts least); S_red - S_blue = SHIFT S / (1 - SHIFT^2/4), about SHIFT S. As the thin-lens CoC
is A f_px (1/S_k - 1/Z), each channel's CoC is green's plus a constant:
c_red = c - SHIFT/2 * c_inf, c_blue = c + SHIFT/2 * c_inf (c_inf = A f_px / S, the CoC at
infinity; focused at infinity there is none). In front of the focus (c < 0) SHIFT > 0 blurs red
more and blue less than green: a bright object there gets a red rim outside its edge and a
blue-cyan one inside; behind the focus the colours swap (tests/test_axial_ca.py).

Method (figures: docs/lens-character.md, benchmarks/axial_ca.py). Green (and the alpha) is the
lens DOF at green's CoC, bit for bit. Red and blue add a central difference taken at half
resolution: L(c -+ d) ~ L(c) -+ (L_h(c + d) - L_h(c - d)) / 2, where L_h is the lens DOF of the
2x2-averaged RGB (CoCs and base halved, one far layer fewer), bilinearly upsampled. Both
half-resolution runs have their own layers and near field, so the difference keeps the
occlusion (the near field stays over the focus); each keeps the frame's light up to the lens
DOF's own change of it with the CoC, which the difference carries into red and blue (a lone
highlight whose blur reaches sharp surroundings: the lens DOF at -13 px keeps 101.1 % of its
light, at -10 px 100 %, so red gets 101.1 % and blue 98.9 %). It costs one lens DOF
plus about half of one; its error against the exact per-channel run (three full runs,
:func:`exact_axial_lens_dof`, ``--axial-ca-exact``) is second order in d plus the half
resolution's: fringes are about 2 px soft and weaker, and a shift whose CoC change is under a
half-resolution pixel at the focus (d < 0.5 px) leaves in-focus pixels sharp in every channel.
On the generated axial_edges scene at SHIFT 0.2 the difference gains 1.5 dB over the lens DOF
without axial colour against the ray-cast truth, the exact run 6.1 dB (docs/lens-character.md).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._kernels import axial_ca as _k
from ..settings import DOFSettings
from .lens import apply_lens_dof

#: Channel CoC offsets (px) below which the half-resolution difference is skipped: a disc
#: edge moves by under 1/40 px (refscene street, 0.02-0.03 px: PSNR against the exact run
#: 70.01 with it, 70.02 without, at 1.78x the time).
MIN_OFFSET_PX = 0.05

#: The channels that take their own CoC (green, index 1, is the reference) and the sign of
#: their CoC offset in units of SHIFT/2 * c_inf.
CHANNELS = (0, 2)
CHANNEL_SIGN = (-1.0, 1.0)


def channel_coc_offsets(shift: float, coc_at_infinity_px: float) -> tuple[float, float]:
    """(red, blue) CoC offsets in px: a channel's signed CoC is green's plus its offset."""
    d = 0.5 * float(shift) * float(coc_at_infinity_px)
    return CHANNEL_SIGN[0] * d, CHANNEL_SIGN[1] * d


def channel_coc(coc_px: np.ndarray, offset: float, max_coc_px: float | None) -> np.ndarray:
    """A channel's signed CoC (float32) from green's, clamped like green's to +-max_coc_px."""
    c = np.asarray(coc_px, np.float32) + np.float32(offset)
    return np.clip(c, -max_coc_px, max_coc_px) if max_coc_px is not None else c


def _half_settings(settings: DOFSettings) -> DOFSettings:
    """The lens of the half-resolution pair: CoCs and the base in half-resolution pixels (the
    same pyramid levels as the full-resolution run: a smaller base put the axial_edges scene's
    blur on coarse levels, whose softening changes with the CoC and entered the difference,
    48.9 -> 42.8 dB against the exact run) and one far layer fewer (48.65 -> 48.87 dB)."""
    m = settings.max_coc_px
    return dataclasses.replace(settings, axial_ca=0.0,
                               max_coc_px=None if m is None else max(0.5 * m, 1e-6),
                               lens_base_coc_px=max(1.0, 0.5 * settings.lens_base_coc_px),
                               lens_far_layers=max(1, settings.lens_far_layers - 1))


def axial_lens_dof(color: np.ndarray, depth_view: np.ndarray, coc_px: np.ndarray,
                   settings: DOFSettings, coc_at_infinity_px: float, *,
                   overwrite_input: bool = False) -> np.ndarray:
    """The lens DOF with axial colour ``settings.axial_ca`` (see the module docstring).

    Arguments as :func:`ssaopost.dof.lens.apply_lens_dof` (``coc_px`` is green's CoC), plus the
    lens's CoC at infinity in px. SHIFT 0 (or a channel CoC offset under MIN_OFFSET_PX, as
    with a lens focused at infinity) is exactly the lens DOF."""
    offsets = channel_coc_offsets(settings.axial_ca, coc_at_infinity_px)
    if settings.axial_ca == 0.0 or not all(math.isfinite(d) for d in offsets) \
            or abs(offsets[1]) < MIN_OFFSET_PX:
        return apply_lens_dof(color, depth_view, coc_px, settings, overwrite_input=overwrite_input)
    col = np.ascontiguousarray(color, dtype=np.float32)
    if col.ndim != 3 or col.shape[2] not in (3, 4) or np.shape(coc_px) != col.shape[:2] \
            or np.shape(depth_view) != col.shape[:2]:
        return apply_lens_dof(color, depth_view, coc_px, settings)   # (its own error)
    h, w = col.shape[:2]
    # the half-resolution frame (read before the full-resolution run may reuse the colour;
    # non-finite colour as the lens DOF takes it: its warning comes from the green run)
    small = np.empty(((h + 1) // 2, (w + 1) // 2, 3), np.float32)   # RGB: alpha is green's
    small_coc = np.empty(small.shape[:2], np.float32)
    small_depth = np.empty(small.shape[:2], np.float32)
    limit = settings.max_coc_px
    coc = np.asarray(coc_px, np.float32)
    if not np.isfinite(coc).all():
        finite = np.abs(coc[np.isfinite(coc)])
        big = limit if limit is not None else float(finite.max()) if finite.size else 0.0
        coc = np.nan_to_num(coc, nan=0.0, posinf=big, neginf=-big)
    _k.downsample_half(small, col, np.ascontiguousarray(coc),
                       np.ascontiguousarray(depth_view, np.float32), small_coc, small_depth)
    half = _half_settings(settings)
    d = 0.5 * offsets[1]                      # blue's offset in half-resolution pixels
    hi = apply_lens_dof(small, small_depth, channel_coc(small_coc, d, half.max_coc_px), half)
    lo = apply_lens_dof(small, small_depth, channel_coc(small_coc, -d, half.max_coc_px), half,
                        overwrite_input=True)
    out = apply_lens_dof(color, depth_view, coc_px, settings, overwrite_input=overwrite_input)
    # red's CoC is green's - offset, blue's + offset: L(c +- d) ~ L(c) +- (L(c + d) - L(c - d)) / 2
    np.subtract(hi, lo, out=hi)
    _k.add_half_difference(out, hi, CHANNELS[0], 0.5 * CHANNEL_SIGN[0], CHANNELS[1],
                           0.5 * CHANNEL_SIGN[1])
    return out


def exact_axial_lens_dof(color, depth_view, coc_px, settings: DOFSettings,
                         coc_at_infinity_px: float) -> np.ndarray:
    """The reference: the whole lens DOF once per channel at that channel's CoC (three runs;
    each channel its own layers, occlusion and near field)."""
    offsets = channel_coc_offsets(settings.axial_ca, coc_at_infinity_px)
    out = apply_lens_dof(color, depth_view, coc_px, settings)
    if not all(math.isfinite(d) and d != 0.0 for d in offsets):
        return out
    for ch, d in zip(CHANNELS, offsets):
        ck = channel_coc(coc_px, d, settings.max_coc_px)
        out[..., ch] = apply_lens_dof(color, depth_view, ck, settings)[..., ch]
    return out
