"""Debug views: AO and CoC as data images and as 8-bit previews. Pure numpy."""

from __future__ import annotations

import numpy as np

#: Preview hues for the CoC: near field (in front of focus) warm, far field cool.
NEAR_HUE = np.array([1.0, 0.45, 0.05], np.float32)
FAR_HUE = np.array([0.1, 0.45, 1.0], np.float32)


def ao_preview(ao: np.ndarray) -> np.ndarray:
    """AO as grey levels (AO is a visibility fraction: shown directly, 1 = white)."""
    a = np.clip(np.nan_to_num(ao, nan=1.0), 0.0, 1.0)
    return np.repeat(a[:, :, None], 3, axis=2).astype(np.float32)


def coc_preview(coc_px: np.ndarray, max_coc_px: float) -> np.ndarray:
    """Signed CoC in two hues: warm in front of the focal plane, cool behind; black in focus.

    Full brightness is the largest |CoC| in the frame (at most ``max_coc_px``, at least 1 px), so
    the preview uses its whole range; the data image ``.coc.exr`` holds the values in pixels."""
    finite = np.abs(coc_px[np.isfinite(coc_px)])
    peak = float(finite.max()) if finite.size else 0.0
    scale = float(max(min(peak, max_coc_px), 1.0))
    t = np.clip(np.abs(np.nan_to_num(coc_px)) / scale, 0.0, 1.0)[:, :, None]
    hue = np.where((coc_px < 0)[:, :, None], NEAR_HUE, FAR_HUE)
    return (t * hue).astype(np.float32)
