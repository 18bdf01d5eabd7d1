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

Method: the lens DOF once per channel at that channel's CoC (green's run also carries the
alpha), so every channel has its own layers, occlusion and near field, and keeps its energy.
It costs three lens-DOF runs. A cheaper correction (each near-focus source's disc swapped
for the channel's own in red and blue, on top of green's run) was measured at 2.5-5x a run on
the refscenes: its per-channel spans cost more than the level-0 scatter it corrects, so the
exact run is used (docs/axial-ca.md).
"""

from __future__ import annotations

import numpy as np

from .dof_lens import apply_lens_dof
from .settings import DOFSettings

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


def axial_lens_dof(color: np.ndarray, depth_view: np.ndarray, coc_px: np.ndarray,
                   settings: DOFSettings, coc_at_infinity_px: float, *,
                   overwrite_input: bool = False) -> np.ndarray:
    """The lens DOF with axial colour ``settings.axial_ca`` (see the module docstring).

    Arguments as :func:`ssaopost.dof_lens.apply_lens_dof` (``coc_px`` is green's CoC), plus the
    lens's CoC at infinity in px. SHIFT 0 (or a lens focused at infinity) is exactly the lens
    DOF."""
    offsets = channel_coc_offsets(settings.axial_ca, coc_at_infinity_px)
    if settings.axial_ca == 0.0 or not all(np.isfinite(offsets)) or offsets[0] == 0.0:
        return apply_lens_dof(color, depth_view, coc_px, settings, overwrite_input=overwrite_input)
    out = apply_lens_dof(color, depth_view, coc_px, settings)
    for ch, d in zip(CHANNELS, offsets):
        ck = channel_coc(coc_px, d, settings.max_coc_px)
        out[..., ch] = apply_lens_dof(color, depth_view, ck, settings)[..., ch]
    return out
