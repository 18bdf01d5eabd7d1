"""Lens DOF: a highlight within a blur disc of the frame's right or bottom edge keeps its
light when the frame's sides are not multiples of the coarse levels' pixels (2^L).

The coarse levels' cells past the frame's edges hold the frame mirrored about those edges
(``ssaopost.dof.lens.coarse_margin``, ``downsample_level``'s virtual pixels); before, the
levels were mirrored at their own last pixel's edge, past the frame's, and the layer's coverage
there fell short: a highlight's light (its colour on level 0, normalised by that coverage)
grew by up to 52 % at a corner of a 101 x 97 frame. At full resolution every edge is exact
(``lens_base_coc_px`` above the CoC), so the expected light is the input's.
"""

import numpy as np
import pytest

from ssaopost.dof.lens import apply_lens_dof
from ssaopost.measure import lens_bench
from ssaopost.settings import DOFSettings

#: (h, w): neither side a multiple of 8 or 16 (the levels of 24 and 48 px: 2^2 .. 2^3);
#: 90 x 100 also has a side a multiple of 4 but not 8.
SIZES = ((90, 100), (101, 97), (83, 115))


def _light(h, w, y, x, coc, fields):
    color = np.zeros((h, w, 3), np.float32)
    cocs = np.full((h, w), abs(coc), np.float32)
    color[y - 1:y + 2, x - 1:x + 2] = (50.0, 40.0, 30.0)
    cocs[y - 1:y + 2, x - 1:x + 2] = coc
    out = apply_lens_dof(color, np.ones((h, w), np.float32), cocs, DOFSettings(**fields))
    return out.astype(np.float64).sum() / color.astype(np.float64).sum()


@pytest.mark.parametrize("coc", [24.0, 48.0])
@pytest.mark.parametrize("size", SIZES)
def test_highlights_at_every_edge_keep_their_light(size, coc, tmp_path):
    h, w = size
    places = {"left": (h // 2, 3), "right": (h // 2, w - 4), "top": (3, w // 2),
              "bottom": (h - 4, w // 2), "bottom right": (h - 4, w - 4),
              "top left": (3, 3), "bottom left": (h - 3, 4), "inside": (h // 2, w // 2)}
    for fields in ({}, {"aperture_ratio": 2.0}, {"aperture_image": "star"}):
        fields = lens_bench._with_files({"method": "lens", **fields}, tmp_path)
        for name, (y, x) in places.items():
            for c in (coc, -coc):     # behind and in front of the focus
                e = _light(h, w, y, x, c, fields)
                assert e == pytest.approx(1.0, abs=0.005), (fields, name, c, e)


def test_full_resolution_reference_keeps_its_light():
    # the reference the levels are held to: everything at full resolution
    fields = {"method": "lens", "lens_base_coc_px": 64.0}
    for y, x in ((45, 96), (86, 50), (86, 96)):
        assert _light(90, 100, y, x, 48.0, fields) == pytest.approx(1.0, abs=1e-4)
