"""Depth of field method 'lens': a layered scatter that matches a thin-lens render.

Model. A thin lens images a surface point at signed blur-disc diameter c (``coc_px``; negative in
front of the focus) as the aperture shape of that diameter, centred on the point's pinhole
position (point reflected in front of the focus). Summing every pixel's normalised disc gives
the blur of one depth layer; nearer layers occlude farther ones. This module approximates the
render from a single pinhole layer:

* **Layers** by signed CoC: one near-field layer (c <= -0.5 px), the in-focus pixels
  (|c| < 0.5 px, copied, not spread) and ``lens_far_layers`` far layers with CoC limits
  spaced geometrically between 0.5 px and the frame's largest far CoC.
* **Scatter as gather.** Every defocused pixel spreads its premultiplied colour (alpha channel
  included) with unit total weight over its own shape, into its layer; the coverage channel
  (the layer's alpha) is the fraction of the aperture that sees the layer. A blurred
  foreground thus grows over the sharp pixels behind it, and a sharp foreground (alpha 1 on its
  own pixels only) hides what is behind it: no colour bleeding (paper 4.2.4).
* **Composite.** The near field is one additive layer (coverage capped at 1) over the
  background; background layers are composited front to back with the over operator
  (each coverage capped at 1) and normalised by their total coverage, which extrapolates a
  blurred background into the parts of its disc that a nearer object hides.
* **Silhouettes.** A pixel beside a silhouette holds part of the foreground under the
  background's depth; over a transparent film's empty background or the sky (depth +inf,
  the only use of ``depth_view``), or before a near object, it takes the foreground's CoC
  (:func:`_k.dilate_foreground`).
* **Hidden background.** Where the near field is partly transparent over pixels that the
  pinhole image shows as near field, nothing behind is known. The estimate is a push-pull
  fill of the background (coverage-weighted, holes filled from the surrounding background at
  ever coarser scales), i.e. a smooth continuation of the neighbouring background.
* **Borders.** Parts of a disc beyond the image edges are mirrored back inside, so a layer
  keeps its energy and full coverage up to the border (no background leaking in there). A
  coarse level holds a margin past the right and bottom edges filled with the frame mirrored
  about them (:func:`coarse_margin`), so a frame that is not a multiple of its pixels is
  mirrored at its own edges there too.
* **Cost.** Spans per row make a disc of diameter d cost d + 1 adds; CoCs above
  ``lens_base_coc_px`` blend into a pyramid level (2^L coarser) where their diameter is
  base/2 .. base * 2^LEVEL_BLEND_OCTAVES (half an octave) level pixels, so the frame cost stays
  nearly flat as blur grows; a frame whose largest CoC is under 2 base is scattered at full
  resolution only. In-focus pixels cost a copy; an entirely sharp frame is returned as a copy.
* **Sub-pixel blur.** The spans' area sampling adds a 1 px box to every disc; level-0 radii
  are mapped to the table radius of the thin lens's variance (:func:`level0_radius_map`).
* **Highlights.** A pixel bound for a coarse level that is much brighter than the mean around
  it (a lamp smaller than its bokeh) is scattered at full resolution with its whole CoC, so its
  bokeh keeps the aperture's edge; a span budget per frame keeps the cost flat in the blur
  (:func:`select_highlights`). Its coverage stays on its coarse levels, so the layer's
  normalisation keeps its light whatever the aperture's shape. On refscene ``bokeh_lights``
  (CoC 30 px, base 6) this is the difference between soft blobs and Cycles' crisp hexagons:
  tone-mapped PSNR 30.2 -> 35.8 dB, as close as scattering everything at full resolution
  (35.9 dB, base 64).

Known limits: a single pinhole layer cannot show what is hidden (filled as above); within one
layer there is no occlusion (near objects overlapping each other blend); a layer boundary
crossing a continuous far surface weights the two sides slightly unevenly (over operator);
coarse levels soften bokeh edges by about 2^L / 2 px (their variance is matched, their shape
is not) except the highlights'; a pixel near the highlight threshold switches between a crisp
and a soft bokeh from one frame to the next (its light is kept either way); the parallax of the lens is ignored (the disc is centred on the pinhole position).
"""

from __future__ import annotations

import functools
import math
import warnings
from typing import NamedTuple

import numpy as np

from .._kernels import dof_lens as _k
from .._kernels._jit import run_tasks
from ..errors import SsaoPostWarning
from ..settings import DOFSettings

#: Background coverage at which the background counts as fully known; below it the push-pull
#: fill takes over gradually. Low enough that a blurred background extrapolates into most of
#: what a near object hides; high enough that a few stray far samples don't pass for it.
FILL_FULL_COVERAGE = 0.1

#: Entries of the unit aperture's edge tables (t in [-1, 1]); 1025 keeps the circle's area and
#: band areas within 1e-4 of exact, far below the CoC model's own 1 % error.
SHAPE_TABLE_SIZE = 1025

#: Radius quantisation of the span tables (steps per pixel). 1/32 px moves a disc edge by at
#: most 1/64 px; each quantised radius is normalised by its own tabulated area, so energy is
#: exact regardless.
RADIUS_STEPS_PER_PX = 32



@functools.lru_cache(maxsize=16)
def aperture_tables(blades: int, rotation_deg: float,
                    ratio: float = 1.0) -> tuple[np.ndarray, float]:
    """Integrated left/right edges of the unit aperture (circumradius 1) and its area.

    Returns (tabs, area) with tabs (2, 2, T) float64: [far/near][left/right] integral from -1 to
    t of the edge x(t), t = image-down y / radius. Far field: the aperture as seen on screen
    (vertices at angle rotation + pi / blades + 2 pi k / blades, counter-clockwise from +x with y
    up); near field: its point reflection. The half-blade offset is Cycles' convention
    (``regular_polygon_sample``: each blade's triangle spans rotation +- pi / blades, so an edge
    faces the rotation angle); on the refscene ``bokeh_lights`` (6 blades, 15 degrees) it lines
    our hexagons up with Cycles' (tone-mapped PSNR 33.3 -> 35.9 dB at base 64).

    ``ratio``: Cycles' aperture ratio (``camera_sample_aperture`` divides the sampled aperture
    point's x by it after the blades' rotation): the shape is 1 / ratio as wide as it is tall,
    its height the CoC; above 1 a vertical oval, below 1 a horizontal one. The refscene
    ``bokeh_anamorphic`` (ratio 2) confirms the axis: its isolated lamps' bokeh are twice as
    tall as wide (benchmarks/lens_character.py). At 1 the tables are the round/bladed ones
    bit for bit (x / 1.0 is exact).
    """
    t, left, right = aperture_edges(blades, rotation_deg, ratio)
    return _integrated_edges(t, left, right)


def aperture_edges(blades: int, rotation_deg: float, ratio: float = 1.0):
    """(t, left, right): the far-field unit aperture's edges x(t) on SHAPE_TABLE_SIZE rows t
    in [-1, 1] (image-down y / radius), as :func:`aperture_tables` describes them."""
    t = np.linspace(-1.0, 1.0, SHAPE_TABLE_SIZE)
    if blades == 0:
        half = np.sqrt(np.clip(1.0 - t * t, 0.0, None)) / ratio
        left, right = -half, half
    else:
        ang = math.radians(rotation_deg) + math.pi * (1.0 + 2.0 * np.arange(blades)) / blades
        vx = np.cos(ang) / ratio
        vy = -np.sin(ang)                     # image-down coordinates
        left = np.zeros_like(t)
        right = np.zeros_like(t)
        x1, y1 = vx, vy
        x2, y2 = np.roll(vx, -1), np.roll(vy, -1)
        for n, tv in enumerate(t):
            lo, hi = np.minimum(y1, y2), np.maximum(y1, y2)
            hit = (tv >= lo) & (tv <= hi) & (hi > lo)
            if not hit.any():
                continue
            xs = x1[hit] + (tv - y1[hit]) * (x2[hit] - x1[hit]) / (y2[hit] - y1[hit])
            left[n], right[n] = xs.min(), xs.max()
    return t, left, right


def _integrated_edges(t, left, right):
    """:func:`aperture_tables`' (tabs, area) from the far field's edges on rows t."""
    # near field: point reflection x -> -x, t -> -t
    near_left, near_right = -right[::-1], -left[::-1]
    dt = t[1] - t[0]

    def cum(e):
        return np.concatenate([[0.0], np.cumsum(0.5 * (e[1:] + e[:-1]) * dt)])

    tabs = np.stack([np.stack([cum(left), cum(right)]),
                     np.stack([cum(near_left), cum(near_right)])])
    area = float((tabs[0, 1, -1] - tabs[0, 0, -1]))
    return np.ascontiguousarray(tabs), area


#: Largest side (pixels) an aperture image is reduced to (area average) before its span tables
#: are built: finer detail than 1/128 of the bokeh is below a pixel up to 128 px CoCs.
APERTURE_IMAGE_MAX_PX = 128
#: Grey levels of an aperture image's band profiles: a band's row of the picture becomes runs of
#: one level each (one span per run, its length the run's exact area, at its centroid).
APERTURE_IMAGE_LEVELS = 4
#: Runs narrower than this (px) join their neighbour (an anti-aliased edge column is not a span
#: of its own: like the convex apertures' edge bands it shortens the span beside it).
APERTURE_IMAGE_MIN_RUN_PX = 2.0
#: Radius steps (of 1 / RADIUS_STEPS_PER_PX px) between the radii whose aperture-image tables
#: are built; the radii between take the next smaller built one's spans (4: within 1/8 px).
APERTURE_IMAGE_Q_STEP = 4
#: Most spans per band of an aperture image (the nearest runs are merged beyond it); the
#: scatter's cost grows with the spans per band.
APERTURE_IMAGE_MAX_SPANS = 6


def aperture_image_key(path) -> tuple:
    """(absolute path, mtime, size) of an aperture image: the cache key of its tables, so a
    changed file is read again. SettingsError if it is not a readable file."""
    import os

    from ..errors import SettingsError

    try:
        st = os.stat(path)
    except OSError as exc:
        raise SettingsError("--aperture-image", path,
                            f"cannot be read ({exc.strerror or exc}); give a greyscale picture, "
                            "white where the aperture is open") from None
    return (os.path.abspath(path), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=4)
def aperture_mask(key: tuple) -> np.ndarray:
    """The aperture image of ``key`` (:func:`aperture_image_key`) as float64 transmission in
    [0, 1] (scaled by its maximum, non-finite and negative values 0), reduced to at most
    APERTURE_IMAGE_MAX_PX a side and padded to a square (the CoC spans its larger side)."""
    from ..errors import SettingsError
    from ..io.exr import read_grey_image

    img = np.asarray(read_grey_image(key[0]), np.float64)
    img = np.where(np.isfinite(img) & (img > 0.0), img, 0.0)
    if img.size == 0 or img.max() <= 0.0:
        raise SettingsError("--aperture-image", key[0], "is black everywhere; white is open")
    img /= img.max()
    f = max(1, -(-max(img.shape) // APERTURE_IMAGE_MAX_PX))
    if f > 1:
        h, w = -(-img.shape[0] // f) * f, -(-img.shape[1] // f) * f
        img = np.pad(img, ((0, h - img.shape[0]), (0, w - img.shape[1])))
        img = img.reshape(h // f, f, w // f, f).mean(axis=(1, 3))
    n = max(img.shape)
    out = np.zeros((n, n))
    y0, x0 = (n - img.shape[0]) // 2, (n - img.shape[1]) // 2
    out[y0:y0 + img.shape[0], x0:x0 + img.shape[1]] = img
    return out


def _profile_runs(prof, x_edges):
    """Spans (start, length) of one band's profile (coverage per column, columns between
    x_edges): runs of one grey level, narrow runs merged into a neighbour, at most
    APERTURE_IMAGE_MAX_SPANS; each span's length is its run's area, centred on its centroid."""
    lev = np.ceil(np.clip(prof, 0.0, 1.0) * APERTURE_IMAGE_LEVELS - 1e-9).astype(np.int64)
    lev[prof <= 1e-12] = 0
    if not lev.any():
        return []
    cut = np.flatnonzero(np.diff(lev)) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [lev.size]])
    wid = np.diff(x_edges)
    mid = 0.5 * (x_edges[1:] + x_edges[:-1])
    runs = []       # [x0, x1, area, moment, level]
    for a, b in zip(starts, ends):
        if lev[a] == 0:
            continue
        area = float((prof[a:b] * wid[a:b]).sum())
        runs.append([x_edges[a], x_edges[b], area, float((prof[a:b] * wid[a:b] * mid[a:b]).sum()),
                     int(lev[a])])

    def merge(i):      # run i with run i + 1
        r, o = runs[i], runs.pop(i + 1)
        r[1] = o[1]
        r[2] += o[2]
        r[3] += o[3]
        r[4] = max(r[4], o[4])
    changed = True
    while changed and len(runs) > 1:
        changed = False
        for i, r in enumerate(runs):
            if r[1] - r[0] < APERTURE_IMAGE_MIN_RUN_PX:
                # join the touching neighbour nearest in level (else the nearer one)
                cands = [j for j in (i - 1, i + 1) if 0 <= j < len(runs)]
                touch = [j for j in cands if (runs[j][1] == r[0] or runs[j][0] == r[1])]
                if not touch:
                    continue
                j = min(touch, key=lambda j: abs(runs[j][4] - r[4]))
                merge(min(i, j))
                changed = True
                break
    while len(runs) > APERTURE_IMAGE_MAX_SPANS:
        gaps = [runs[i + 1][0] - runs[i][1] for i in range(len(runs) - 1)]
        merge(int(np.argmin(gaps)))
    return [(r[3] / r[2] - 0.5 * r[2], r[2]) for r in runs if r[2] > 1e-12]


@functools.lru_cache(maxsize=8)
def image_span_tables(key: tuple, base: float, ratio: float = 1.0):
    """:func:`span_tables` of an aperture image (``key``: :func:`aperture_image_key`): the
    picture (row 0 at the top, as seen behind the focus; point-reflected in front of it)
    scaled so that its larger side is the CoC, x divided by ``ratio``; each band holds up to
    APERTURE_IMAGE_MAX_SPANS spans (the last axis is (dy + rmax) * nseg + span)."""
    mask = aperture_mask(key)
    n = mask.shape[0]
    rmax = int(math.ceil(base)) + 1
    nq = int(math.ceil(base * RADIUS_STEPS_PER_PX)) + 2
    ndy = 2 * rmax + 1
    t_edges = np.linspace(-1.0, 1.0, n + 1)
    spans = {}
    nseg = 1
    for shape in range(2):
        m = mask if shape == 0 else mask[::-1, ::-1]
        cum = np.concatenate([np.zeros((1, n)), np.cumsum(m, axis=0) * (2.0 / n)])  # t units
        for q in range(nq):
            # radii are built every APERTURE_IMAGE_Q_STEP steps and shared by their neighbours
            # above them (an edge moves by under 1/8 px; energy stays exact, each q being
            # normalised by its own spans' area)
            qb = APERTURE_IMAGE_Q_STEP * (q // APERTURE_IMAGE_Q_STEP)
            if qb != q and q >= APERTURE_IMAGE_Q_STEP:
                for iy in range(ndy):
                    if (shape, qb, iy) in spans:
                        spans[(shape, q, iy)] = spans[(shape, qb, iy)]
                continue
            r = max(q, 0.5) / RADIUS_STEPS_PER_PX
            x_edges = r * t_edges / ratio
            for iy, dy in enumerate(range(-rmax, rmax + 1)):
                t0 = min(max((dy - 0.5) / r, -1.0), 1.0)
                t1 = min(max((dy + 0.5) / r, -1.0), 1.0)
                if t1 <= t0:
                    continue
                prof = (_interp_rows(cum, t_edges, t1) - _interp_rows(cum, t_edges, t0)) * r
                runs = _profile_runs(prof, x_edges)
                if runs:
                    spans[(shape, q, iy)] = runs
                    nseg = max(nseg, len(runs))
    lut_off = np.zeros((2, nq, ndy, nseg))
    lut_len = np.zeros((2, nq, ndy, nseg))
    for (shape, q, iy), runs in spans.items():
        for k, (start, length) in enumerate(runs):
            lut_off[shape, q, iy, k] = start + 0.5          # pixel i spans [i, i + 1]
            lut_len[shape, q, iy, k] = length
    lut_area = lut_len.sum(axis=(2, 3))
    reach = np.abs(np.arange(-rmax, rmax + 1))
    lut_reach = np.where(lut_len.sum(axis=3) > 0.0, reach[None, None, :], 0).max(axis=2)
    return (rmax, nq, lut_off.reshape(2, nq, ndy * nseg), lut_len.reshape(2, nq, ndy * nseg),
            lut_reach, lut_area)


def _interp_rows(cum, t_edges, t):
    """Row-interpolated cumulative sums: cum (n + 1, n) at t (t_edges the row edges)."""
    n = cum.shape[0] - 1
    u = (t - t_edges[0]) / (t_edges[-1] - t_edges[0]) * n
    i = min(max(int(math.floor(u)), 0), n - 1)
    f = u - i
    return cum[i] * (1.0 - f) + cum[i + 1] * f


@functools.lru_cache(maxsize=16)
def span_tables(blades: int, rotation_deg: float, base: float, ratio: float = 1.0):
    """Per quantised radius q (r = q / RADIUS_STEPS_PER_PX) and row offset dy: the span of the
    aperture in the one-pixel band [dy - 1/2, dy + 1/2] as (start offset, length), with the
    band's exact area as length, plus each radius's reach (max |dy|) and total area.

    Returns (rmax, nq, lut_off, lut_len, lut_reach, lut_area) with arrays indexed [shape, q,
    dy + rmax], shape 0 = far field, 1 = near field (point-reflected aperture).
    """
    tabs, _area = aperture_tables(blades, rotation_deg, ratio)
    return spans_of_tabs(tabs, base)


def spans_of_tabs(tabs, base: float):
    """:func:`span_tables` of an aperture given by its integrated edges (``tabs``, as
    :func:`aperture_tables` returns them)."""
    rmax = int(math.ceil(base)) + 1
    nq = int(math.ceil(base * RADIUS_STEPS_PER_PX)) + 2
    t = np.linspace(-1.0, 1.0, SHAPE_TABLE_SIZE)
    r = np.maximum(np.arange(nq, dtype=np.float64), 0.5) / RADIUS_STEPS_PER_PX
    dy = np.arange(-rmax, rmax + 1, dtype=np.float64)
    t0 = np.clip((dy[None, :] - 0.5) / r[:, None], -1.0, 1.0)
    t1 = np.clip((dy[None, :] + 0.5) / r[:, None], -1.0, 1.0)
    lut_off = np.zeros((2, nq, dy.size))
    lut_len = np.zeros((2, nq, dy.size))
    for shape in range(2):
        cl = np.interp(t1, t, tabs[shape, 0]) - np.interp(t0, t, tabs[shape, 0])
        cr = np.interp(t1, t, tabs[shape, 1]) - np.interp(t0, t, tabs[shape, 1])
        length = np.where(t1 > t0, r[:, None] ** 2 * (cr - cl), 0.0)
        length = np.where(length > 1e-12, length, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mid = np.where(t1 > t0, r[:, None] * (cl + cr) / (2.0 * (t1 - t0)), 0.0)
        lut_len[shape] = length
        lut_off[shape] = mid - 0.5 * length + 0.5
    lut_area = lut_len.sum(axis=2)
    reach = np.abs(dy).astype(np.int64)
    lut_reach = np.where(lut_len > 0.0, reach[None, None, :], 0).max(axis=2)
    return rmax, nq, lut_off, lut_len, lut_reach, lut_area


#: Cat's eye: image-position bins along the frame's larger side (the other side in proportion);
#: each bin has its own span tables, for the barrel disc displaced as at the bin's centre
#: (odd counts, so the centre bin is centred; at 640 x 360, 9 x 5 bins of 71 x 72 px: the
#: displacement within 0.14 AMOUNT radii of exact). Fewer where the tables' radius count would
#: overflow the sources' int16 index.
CATS_EYE_BINS = 9


def cats_eye_grid(width: int, height: int, nq: int) -> tuple[int, int]:
    """(bins across, bins down), both odd, of the cat's eye tables for a frame."""
    long_side = max(width, height, 1)

    def odd(v):
        return max(1, 2 * int(round((v - 1) / 2)) + 1)
    nbx = odd(CATS_EYE_BINS * width / long_side)
    nby = odd(CATS_EYE_BINS * height / long_side)
    while nbx * nby * nq > np.iinfo(np.int16).max and max(nbx, nby) > 1:
        nbx, nby = max(1, nbx - 2), max(1, nby - 2)
    return nbx, nby


@functools.lru_cache(maxsize=4)
def cats_eye_tables(blades: int, rotation_deg: float, base: float, ratio: float, amount: float,
                    width: int, height: int):
    """:func:`span_tables` of the cat's eye: per image-position bin, the aperture intersected
    with the lens barrel, a disc of the aperture's radius (1, the aperture's height) displaced
    towards the image centre by ``amount`` radii times the bin centre's distance from the
    centre over the half diagonal (far field, on screen; the near field is its point
    reflection, displaced away from the centre). Rows of the tables: bin * nq + q. Also
    returns the per-pixel row offset (bin * nq, int16 (height, width)) for the kernels."""
    t, left, right = aperture_edges(blades, rotation_deg, ratio)
    rmax, nq = int(math.ceil(base)) + 1, int(math.ceil(base * RADIUS_STEPS_PER_PX)) + 2
    nbx, nby = cats_eye_grid(width, height, nq)
    r_corner = math.hypot(0.5 * width, 0.5 * height) or 1.0
    parts = []
    for by in range(nby):
        for bx in range(nbx):
            px = (bx + 0.5) / nbx * width - 0.5 * width
            py = (by + 0.5) / nby * height - 0.5 * height
            dx, dy = -amount * px / r_corner, -amount * py / r_corner
            half = np.sqrt(np.clip(1.0 - (t - dy) ** 2, 0.0, None))
            lo = np.maximum(left, dx - half)
            hi = np.minimum(right, dx + half)
            open_ = (hi > lo) & (np.abs(t - dy) < 1.0)
            lo = np.where(open_, lo, 0.0)
            hi = np.where(open_, hi, 0.0)
            tabs, _area = _integrated_edges(t, lo, hi)
            parts.append(spans_of_tabs(tabs, base))
    lut_off = np.ascontiguousarray(np.concatenate([p[2] for p in parts], axis=1))
    lut_len = np.ascontiguousarray(np.concatenate([p[3] for p in parts], axis=1))
    lut_reach = np.ascontiguousarray(np.concatenate([p[4] for p in parts], axis=1))
    lut_area = np.ascontiguousarray(np.concatenate([p[5] for p in parts], axis=1))
    return rmax, nq, lut_off, lut_len, lut_reach, lut_area, cats_eye_q_bin(width, height, nq)


#: The R2 sequence's steps (the plastic number's inverse powers): thresholds from the pixel (or
#: coarse cell) coordinates that spread evenly over [0, 1) in every small window (the cat's
#: eye's dithered bins; on a coarse level they run over the level's own cells).
_R2_A1, _R2_A2 = 0.7548776662466927, 0.5698402909980532


def cats_eye_bin_map(width: int, height: int, nbx: int, nby: int, level: int = 0,
                     dither: bool = True) -> np.ndarray:
    """The cat's-eye position bin (by * nbx + bx, int64 (height, width)) of every pixel, or on a
    coarse level of every 2^level-px cell (repeated over the cell's pixels; a cell counts at its
    centre pixel, as the kernels' ``level_bin`` reads it), dithered between the two bins whose
    centres enclose it along each axis: the farther bin is taken with its linear weight as
    probability, by an R2 threshold of the cell's coordinates. A hard bin edge shifts the
    shapes of its two sides against each other (the barrel's displacement jumps by 0.19 AMOUNT
    radii at 9 bins across), so the layer's coverage had a seam there that took up to 11 % of a
    highlight's light at AMOUNT 1 (``benchmarks/lens_energy.py``); dithered, the shapes' mean
    follows the barrel's linear displacement. Deterministic: the same map for every frame.
    ``dither`` False: the bin that holds the pixel (the highlights' crisp shapes)."""
    if not dither:
        ix = np.minimum((np.arange(width) * nbx) // max(width, 1), nbx - 1)
        iy = np.minimum((np.arange(height) * nby) // max(height, 1), nby - 1)
        return iy[:, None] * nbx + ix[None, :]
    s = 1 << level
    hl, wl = -(-height // s), -(-width // s)

    def axis(n, nl, nb):
        centre = np.minimum(np.arange(nl) * s + s // 2, n - 1) + 0.5       # px
        u = centre * nb / max(n, 1) - 0.5                                  # bins, centres at integers
        lo = np.floor(u)
        return (np.clip(lo, 0, nb - 1).astype(np.int64),
                np.clip(lo + 1, 0, nb - 1).astype(np.int64), u - lo)
    x0, x1, fx = axis(width, wl, nbx)
    y0, y1, fy = axis(height, hl, nby)
    xx, yy = np.arange(wl)[None, :], np.arange(hl)[:, None]
    tx = np.mod(0.5 + xx * _R2_A1 + yy * _R2_A2, 1.0)
    ty = np.mod(0.5 + xx * _R2_A2 + yy * _R2_A1, 1.0)
    bx = np.where(tx < fx[None, :], x1[None, :], x0[None, :])
    by = np.where(ty < fy[:, None], y1[:, None], y0[:, None])
    cells = by * nbx + bx
    if s > 1:
        cells = np.repeat(np.repeat(cells, s, axis=0), s, axis=1)[:height, :width]
    return cells


@functools.lru_cache(maxsize=16)
def cats_eye_q_bin(width: int, height: int, nq: int, level: int = 0,
                   dither: bool = True) -> np.ndarray:
    """The kernels' per-pixel table row offset of the cat's eye (bin * nq, int16, read-only)
    on ``level`` (:func:`cats_eye_bin_map` on :func:`cats_eye_grid`)."""
    nbx, nby = cats_eye_grid(width, height, nq)
    q_bin = (cats_eye_bin_map(width, height, nbx, nby, level, dither) * nq).astype(np.int16)
    q_bin.setflags(write=False)
    return q_bin


#: Radii (px) up to which the level-0 discs are variance-matched on the tables; beyond it the
#: match r' = sqrt(r^2 - 1 / (12 m2)) (the box's variance taken out) is as close.
MATCH_RADIUS_PX = 4.0


@functools.lru_cache(maxsize=16)
def level0_radius_map(blades: int, rotation_deg: float, table_radius: float,
                      ratio: float = 1.0, image: tuple | None = None) -> np.ndarray:
    """Per quantised radius q of a level-0 disc, the quantised radius whose area-sampled
    disc has the variance the thin lens gives radius q (q / RADIUS_STEPS_PER_PX px).

    A pinhole pixel already holds its own footprint; the spans put each part of a disc on
    the pixels it overlaps (a 1 px box filter on top of the disc): a 1.7 px disc spread 22 %
    of its pixel where the thin lens spreads 14 % (refscene interior changed 41 % of its
    pixels by up to 0.2). Each radius is mapped to the table radius whose discrete variance
    (mean of both axes, over the spans) is nearest the continuous one, m2 r^2 per axis (m2:
    the unit aperture's second moment, 1/4 for a disc); discs that the thin lens spreads less
    than the smallest spreading table disc stay in their pixel, as do those of radius up to
    1/2 (inside their pixel).
    """
    rmax, nq, lut_off, lut_len, _reach, _area = lens_tables(blades, rotation_deg, table_radius,
                                                            ratio, image)
    if image is None:
        tabs, _a = aperture_tables(blades, rotation_deg, ratio)
        t = np.linspace(-1.0, 1.0, SHAPE_TABLE_SIZE)
        width = np.diff(tabs[0, 1] - tabs[0, 0])            # aperture width per t step, times dt
        tm = 0.5 * (t[1:] + t[:-1])
        m2 = float((tm * tm * width).sum() / width.sum())
        # x scaled by 1 / ratio scales the x moment by 1 / ratio^2 (the polygon's and disc's
        # moments are isotropic); both axes' mean is the target (exactly m2 at ratio 1)
        m2 = 0.5 * (m2 + m2 / (ratio * ratio))
    else:
        m2 = _image_second_moment(aperture_mask(image), ratio)
    nseg = lut_len.shape[2] // (2 * rmax + 1)
    steps = float(RADIUS_STEPS_PER_PX)
    r = np.maximum(np.arange(nq, dtype=np.float64), 0.5) / steps
    qm = min(nq - 1, int(MATCH_RADIUS_PX * steps))
    # discrete variance of table radii 0..qm (both axes), from the spans of the far shape
    # (an aperture image's several spans per band: the last axis; below ratio 1 the x extent
    # passes rmax)
    ln = lut_len[0, :qm + 1].reshape(qm + 1, 2 * rmax + 1, nseg)
    a = lut_off[0, :qm + 1].reshape(ln.shape)
    b = a + ln
    dy = np.arange(-rmax, rmax + 1, dtype=np.float64)
    tot = ln.sum(axis=(1, 2))
    var_y = (ln.sum(axis=2) * dy * dy).sum(axis=1) / np.maximum(tot, 1e-300)
    var_x = np.zeros(qm + 1)
    xr = rmax if ratio >= 1.0 and image is None else int(math.ceil(rmax / min(ratio, 1.0))) + 1
    for j in range(-xr - 1, xr + 2):                # pixel j spans [j, j + 1]
        cover = np.clip(np.minimum(b, j + 1.0) - np.maximum(a, float(j)), 0.0, None)
        var_x += (cover * ln.astype(bool)).sum(axis=(1, 2)) * j * j
    var_d = 0.5 * (var_y + var_x / np.maximum(tot, 1e-300))
    var_d[0] = 0.0
    target = m2 * r * r
    q_map = np.empty(nq, dtype=np.int64)
    cand = np.arange(1, qm + 1)
    for q in range(nq):
        if r[q] > MATCH_RADIUS_PX:
            rr = math.sqrt(max(r[q] * r[q] - 1.0 / (12.0 * m2), 0.0))
            q_map[q] = min(max(int(rr * steps + 0.5), 1), nq - 1)
        else:
            q_map[q] = int(cand[np.argmin(np.abs(var_d[1:] - target[q]))])
    # a disc of radius <= 1/2 centred on its pixel lies inside it: the thin lens keeps it
    # there (area-sampled), so it stays a copy (the cheapest source)
    inside = r <= 0.5
    q_map[inside] = np.maximum(np.arange(nq)[inside], 1)
    q_map = np.maximum.accumulate(q_map)
    return q_map


#: Largest frame (pixels) whose pyramid levels and full-resolution sources are computed side
#: by side on the kernel threads (one task each, each on one thread) instead of one after the
#: other in row bands. On 640x360 each of those passes takes 0.02-0.6 ms, too little for row
#: bands to pay on two threads. Measured on two threads at 64 px
#: (pixel-repeated bench frames): side by side 0.92-0.93x the time in turn at 640x360,
#: 0.90-1.02x at 1280x720, 0.96-0.98x at 1920x1080; larger frames gain nothing and would hold
#: several levels' buffers at once (at 1280x720, RGBA with 8 far layers: peak +14 % on two
#: threads, +23 % on eight), and a level's passes on one thread would cap more cores.
TASK_PARALLEL_MAX_PIXELS = 1280 * 720


def own_pixel_radius(lut_off, lut_len, lut_reach, rmax: int, base: float) -> int:
    """The largest quantised radius q whose disc, for both shapes and every radius up to q,
    lies inside its own pixel (one band, reach 0, and a span within [0, 1]) and whose CoCs
    all stay on level 0 (at most ``base``). Such a disc's one span puts all of its value on
    its own pixel, so the kernels add those pixels to their layer with weight 1 instead of
    scattering them (same values, up to rounding). 0 if none."""
    off = lut_off[:, :, rmax]
    end = off + lut_len[:, :, rmax]
    inside = ((lut_reach == 0) & (off >= 0.0) & (end <= 1.0)).all(axis=0)
    inside[0] = True     # q = 0 is never used (radii quantise to at least 1)
    bad = np.flatnonzero(~inside)
    q = int(bad[0] - 1) if bad.size else int(inside.size - 1)
    # quantise_radius(|c| / 2) <= Q means |c| < (Q + 1/2) * 2 / steps, at most base for this
    # Q: no coarse-level share (a base under 1.03 px would otherwise give some one)
    return min(q, int(math.floor(base * RADIUS_STEPS_PER_PX / 2.0 - 0.5)))


@functools.lru_cache(maxsize=16)
def _own_pixel_q(blades: int, rotation_deg: float, base: float, ratio: float = 1.0,
                 image: tuple | None = None) -> int:
    """:func:`own_pixel_radius` of the (cached) span tables: computed once per lens."""
    rmax, _nq, lut_off, lut_len, lut_reach, _area = lens_tables(blades, rotation_deg, base, ratio,
                                                                image)
    nseg = lut_len.shape[2] // (2 * rmax + 1)
    if nseg > 1:
        # an aperture image: a disc inside its pixel has one span in band 0
        second = lut_len.reshape(2, -1, 2 * rmax + 1, nseg)[:, :, rmax, 1:].sum(axis=2) > 0.0
        lut_reach = np.where(second, 1, lut_reach)
        lut_off = lut_off.reshape(2, -1, 2 * rmax + 1, nseg)[..., 0]
        lut_len = lut_len.reshape(2, -1, 2 * rmax + 1, nseg)[..., 0]
    return own_pixel_radius(lut_off, lut_len, lut_reach, rmax, base)


def lens_tables(blades: int, rotation_deg: float, base: float, ratio: float = 1.0,
                image: tuple | None = None):
    """The span tables of the lens's aperture: :func:`image_span_tables` with an aperture
    image (``image``: its :func:`aperture_image_key`; blades are then ignored), else
    :func:`span_tables`."""
    if image is not None:
        return image_span_tables(image, base, ratio)
    return span_tables(blades, rotation_deg, base, ratio)


def _image_second_moment(mask, ratio: float) -> float:
    """Mean over both axes of the aperture image's second moment (unit half-side 1, x / ratio)."""
    n = mask.shape[0]
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    tot = mask.sum()
    my = (mask.sum(axis=1) * c).sum() / tot
    mx = (mask.sum(axis=0) * c).sum() / tot
    vy = (mask.sum(axis=1) * (c - my) ** 2).sum() / tot
    vx = (mask.sum(axis=0) * (c - mx) ** 2).sum() / tot / (ratio * ratio)
    return float(0.5 * (vy + vx))


def _far_edges(c_far: float, n_far: int) -> np.ndarray:
    if n_far <= 1 or c_far <= 0.5:
        return np.zeros(0, dtype=np.float64)
    ratio = c_far / 0.5
    return 0.5 * ratio ** (np.arange(1, n_far, dtype=np.float64) / n_far)


def _build_sources(cnt: np.ndarray, rmax: int):
    """CSR offsets from per-row, per-reach counts (sorted largest reach first)."""
    reach_ge = np.zeros((cnt.shape[0], rmax + 2), dtype=np.int64)
    reach_ge[:, :rmax + 1] = np.cumsum(cnt[:, ::-1], axis=1)[:, ::-1]
    row_start = np.zeros(cnt.shape[0] + 1, dtype=np.int64)
    np.cumsum(reach_ge[:, 0], out=row_start[1:])
    return row_start, reach_ge


def _source_arrays(n: int, nc: int):
    """Per source: x (pixel), layer, quantised radius, colour / area (last: 1 / area). The
    value stays float32 like the colour it scales; the spans add it into float64 rows."""
    return (np.empty(n, dtype=np.int32), np.empty(n, dtype=np.int8),
            np.empty(n, dtype=np.int16), np.empty((n, nc), dtype=np.float32))


def _push_pull(p1, w1):
    """Push-pull from the half-resolution level (p1 premultiplied, w1 weights <= 1, float64)
    down to 1 x 1 and back: level l+1 = 2x2 sums of level l, renormalised to weight <= 1;
    filled_l = p_l + (1 - w_l) * bilinear(filled_{l+1}). Returns the filled half-resolution
    level (weight 1 everywhere), written into p1."""
    ps, ws = [p1], [w1]
    while ps[-1].shape[0] > 1 or ps[-1].shape[1] > 1:
        hc, wc = (ws[-1].shape[0] + 1) // 2, (ws[-1].shape[1] + 1) // 2
        pc = np.empty((hc, wc, p1.shape[2]))
        wcn = np.empty((hc, wc))
        _k.pull_level(ps[-1], ws[-1], pc, wcn)
        ps.append(pc)
        ws.append(wcn)
    filled = ps[-1].copy()
    if ws[-1][0, 0] > 0.0:
        filled[0, 0] /= ws[-1][0, 0]
    for lev in range(len(ps) - 2, -1, -1):
        # the half-resolution level is filled in place (saves a float64 frame / 4)
        dst = ps[lev] if lev == 0 else np.empty(ps[lev].shape)
        _k.push_level(ps[lev], ws[lev], filled, dst)
        filled = dst
    return filled


#: A pixel bound for a coarse level whose brightness is at least this many times the mean
#: brightness around it (over about its blur disc) is a highlight: a source smaller than its
#: bokeh, whose edge the levels would soften by a level pixel, so it is scattered at full
#: resolution. A uniform or smoothly varying region has ratios near 1, a high-contrast texture
#: under 2-3; a lamp of 7 px before a dark wall at a 30 px CoC about 6 (refscene bokeh_lights).
HIGHLIGHT_MIN_RATIO = 3.0
#: Full-resolution spans the highlights may add, per frame pixel: the cost stays flat in the
#: blur (a highlight of diameter d costs d + 1 spans); beyond it only the highest ratios are
#: taken (a threshold from a histogram of the ratios). bokeh_lights' lamps take 0.17; with
#: 0.5, stairs opened to 64 px took 1.57x its time at 4 px (0.25: 1.42x; 8721e54: 1.44x),
#: one-thread CPU time, benchmarks/dof_blur_cost_cpu.py.
HIGHLIGHT_SPAN_BUDGET = 0.25
#: Span tables are built for radii rounded up to a multiple of this (px), so a few tables
#: serve every frame of a sequence (the tables cache by radius).
TABLE_RADIUS_STEP = 8.0


def brightness_pyramid(col, cmax: float):
    """Mean brightness (largest colour channel) from half resolution up to 2^nmip ~ the
    largest blur diameter, for :func:`_k.highlight_histogram`: (data, offsets, heights, widths,
    nmip), the levels packed in one float32 array."""
    h, w = col.shape[:2]
    nmip = max(1, int(math.floor(math.log2(max(cmax, 2.0)))))
    shapes, off = [], [0]
    hl, wl = h, w
    for _ in range(nmip):
        hl, wl = (hl + 1) // 2, (wl + 1) // 2
        shapes.append((hl, wl))
        off.append(off[-1] + hl * wl)
    data = np.empty(off[-1], dtype=np.float32)
    views = [data[off[i]:off[i + 1]].reshape(shapes[i]) for i in range(nmip)]
    _k.brightness_half(col, views[0])
    for i in range(1, nmip):
        _k.mean_half(views[i - 1], views[i])
    return (data, np.asarray(off[:-1], dtype=np.int64),
            np.asarray([s[0] for s in shapes], dtype=np.int64),
            np.asarray([s[1] for s in shapes], dtype=np.int64), nmip)


def select_highlights(col, coc, base: float, mip, lev0, levf) -> float:
    """Move the colour of the highlights among the pixels bound for a coarse level to level 0
    (in lev0, ``_k.HIGHLIGHT_LEV0``'s encoding: their coverage stays on their levels, so the
    layer's normalisation keeps their light whatever the aperture), within the span budget.
    Returns the span-table radius that their CoCs need (0 if none). ``mip``:
    :func:`brightness_pyramid`."""
    h, w = coc.shape
    hist = np.empty((h, _k.HIGHLIGHT_BINS), dtype=np.float64)
    bins = np.empty((h, w), dtype=np.uint8)
    _k.highlight_histogram(col, coc, base, *mip, HIGHLIGHT_MIN_RATIO, bins, hist)
    cost = hist.sum(axis=0)
    if not cost.any():
        return 0.0
    # the lowest ratio bin whose pixels and all brighter ones fit the budget
    above = np.cumsum(cost[::-1])[::-1]
    fits = np.flatnonzero(above <= HIGHLIGHT_SPAN_BUDGET * h * w)
    if fits.size == 0:
        return 0.0
    row_max = np.empty(h, dtype=np.float32)
    _k.mark_highlights(bins, coc, int(fits[0]), lev0, levf, row_max)
    need = 0.5 * float(row_max.max())
    return TABLE_RADIUS_STEP * math.ceil(need / TABLE_RADIUS_STEP) if need > 0 else 0.0


def apply_lens_dof(color: np.ndarray, depth_view: np.ndarray, coc_px: np.ndarray,
                   settings: DOFSettings, *, overwrite_input: bool = False) -> np.ndarray:
    """Thin-lens depth of field of a pinhole frame.

    color (H, W, C) float32 linear, C = 3 or 4 (alpha is blurred like colour); depth_view
    (H, W) planar depth (+inf sky), used only for its sky: the signed CoC orders the layers;
    coc_px (H, W) signed blur-disc diameter in pixels, already clamped. Returns a new
    (H, W, C) float32 array; the inputs are not modified, except with ``overwrite_input``:
    then ``color`` (when it is float32 and C-contiguous) may be reused for the result (the
    returned array), saving a frame-sized buffer.

    The steps: clean the inputs and grow the foreground over its silhouettes
    (:func:`_prepare_inputs`); plan the layers, levels and aperture tables (:func:`_plan`);
    scatter each coarse level and gather the level-0 sources (:func:`_scatter_level`,
    :func:`_full_sources`); cascade the coarse levels into level 1; the full-resolution
    scatter and composite (``composite_full``); fill and composite the layers
    (:func:`finish_layers`). Frame-sized buffers are freed as soon as the next step no longer
    needs them.
    """
    col, coc, stats, cmax = _prepare_inputs(color, depth_view, coc_px, settings)
    if cmax < 0.5:
        return col.copy() if col is color and not overwrite_input else col
    h, w = coc.shape
    plan = _plan(col, stats, cmax, settings)
    lev0, levf, row_mask, table_radius = _level_split(col, coc, cmax, plan)
    plan = plan._replace(tables=_highlight_bins(
        _lens_tables(settings, table_radius, plan.base, w, h), lev0))
    levels = _LevelBuffers(h, w, plan.nlev, plan.nlayers, plan.nc,
                           coarse_margin(plan.tables, plan.base) if plan.nlev > 1 else 0)

    tasks = [functools.partial(_scatter_level, plan, levels, col, coc, lev0, levf, row_mask, lev)
             for lev in range(1, plan.nlev)]
    full = functools.partial(_full_sources, plan, col, coc, lev0, levf)
    sources = None
    if h * w <= TASK_PARALLEL_MAX_PIXELS:
        # levels and sources side by side: each pass is too small for row bands to pay (the
        # sources, the second-largest task, queued right after level 1)
        sources = run_tasks(tasks[:1] + [full] + tasks[1:])[min(1, len(tasks))]
    else:
        # one after the other in row bands (each level's buffers freed before the next, the
        # sources made once the coarse levels are freed)
        for task in tasks:
            task()
    del tasks
    levels.cascade()
    if sources is None:
        sources = full()
    del full, lev0, levf, row_mask   # frame-sized: freed before the composite's buffers

    # full resolution: level-0 scatter, copy of in-focus pixels, composite
    nchan = plan.nchan
    near = np.empty((h, w, nchan), dtype=np.float32)
    tn = np.empty((h, w), dtype=np.float32)
    bgp = np.empty((h, w, nchan), dtype=np.float32)
    bgw = np.empty((h, w), dtype=np.float32)
    t = plan.tables
    _k.composite_full(col, coc, plan.far_edges, t.q_map, sources, (t.lut_off, t.lut_len),
                      levels.composite_args(),
                      _k.composite_constants(RADIUS_STEPS_PER_PX, t.nq, t.q_self, t.rmax,
                                             plan.nlayers, min(plan.nlev, 2),
                                             FILL_FULL_COVERAGE),
                      (near, tn, bgp, bgw))
    del levels, sources

    # finish_layers reads only the layers, never the colour: it may write into it
    out = col if overwrite_input and col is color else np.empty((h, w, plan.nout), np.float32)
    return finish_layers(near, tn, bgp, bgw, plan.const_alpha, out)


def _prepare_inputs(color, depth_view, coc_px, settings: DOFSettings):
    """The colour and CoC the kernels read: float32, C-contiguous, finite (non-finite CoC
    clamped to the bound, non-finite colour 0 with a warning), the foreground's CoC grown over
    the anti-aliased pixels beside its silhouettes where that helps (``dilate_foreground``:
    before a near field, on a transparent film, against sky). Returns (col, coc, stats, cmax):
    stats (H, 5) per row |CoC| max, CoC max, alpha min and max, non-finite count."""
    color = np.asarray(color)
    if color.ndim != 3 or color.shape[2] not in (3, 4):
        raise ValueError(f"bug: lens DOF needs an (H, W, 3|4) colour array, got {color.shape}")
    h, w, nchan = color.shape
    if np.shape(coc_px) != (h, w) or np.shape(depth_view) != (h, w):
        raise ValueError(f"bug: lens DOF: depth {np.shape(depth_view)} and CoC {np.shape(coc_px)} "
                         f"must match the colour's {(h, w)}")
    col = np.ascontiguousarray(color, dtype=np.float32)
    coc = np.ascontiguousarray(coc_px, dtype=np.float32)
    if not np.isfinite(coc).all():
        finite = np.abs(coc[np.isfinite(coc)])
        limit = settings.max_coc_px if settings.max_coc_px is not None else \
            float(finite.max()) if finite.size else 0.0
        coc = np.nan_to_num(coc, nan=0.0, posinf=limit, neginf=-limit)
    stats = np.empty((h, 5), dtype=np.float64)
    _k.scan_inputs(col, coc, stats)
    if stats[:, 4].any():
        warnings.warn(f"lens DOF: {int(stats[:, 4].sum())} non-finite colour values treated as 0",
                      SsaoPostWarning, stacklevel=3)
        col = np.nan_to_num(col, nan=0.0, posinf=0.0, neginf=0.0)
        _k.scan_inputs(col, coc, stats)
    cmax = float(stats[:, 0].max()) if h else 0.0
    if cmax < 0.5:
        return col, coc, stats, cmax
    # the CoC's range is taken again from the grown CoC
    sky = np.isposinf(np.asarray(depth_view))
    sky = sky.view(np.uint8) if sky.any() else np.zeros((0, 0), dtype=np.uint8)
    if float(coc.min()) <= -0.5 or (nchan == 4 and stats[:, 2].min() < 1.0) or sky.size:
        grown = np.empty_like(coc)
        cstats = np.empty((h, 2), dtype=np.float64)
        _k.dilate_foreground(col, coc, np.ascontiguousarray(sky), grown, cstats)
        coc = grown
        stats[:, :2] = cstats
        cmax = float(stats[:, 0].max())
    return col, coc, stats, cmax


class _Tables(NamedTuple):
    """The aperture's span tables (:func:`lens_tables`, :func:`cats_eye_tables`) and the
    level-0 radius map of one frame's lens."""
    rmax: int
    nq: int
    lut_off: np.ndarray
    lut_len: np.ndarray
    lut_reach: np.ndarray
    lut_area: np.ndarray
    q_bin: np.ndarray       # (H, W) table bin per pixel (cat's eye), else (0, 0)
    q_self: int
    q_map: np.ndarray


class _Plan(NamedTuple):
    """What one frame's lens DOF runs: channels, levels, far layers and the tables."""
    nchan: int              # colour channels scattered (3 when a constant alpha is left out)
    nout: int               # channels of the result
    nc: int                 # scattered channels + coverage
    const_alpha: float      # the constant alpha put back at the end (0: none left out)
    base: float             # lens_base_coc_px: the largest CoC scattered at full resolution
    nlev: int               # pyramid levels (1: full resolution only)
    far_edges: np.ndarray
    nlayers: int
    tables: _Tables | None  # built once the highlights are known (their radius may pass base)


def _plan(col, stats, cmax, settings: DOFSettings) -> _Plan:
    """Channels, pyramid levels and far layers of one frame (the tables come later)."""
    nchan = col.shape[2]
    # a constant alpha channel stays constant (every pixel's coverage is normalised to 1), so
    # it is left out of the scatter: RGB + coverage is the kernels' unrolled fast path.
    const_alpha = 0.0
    nout = nchan
    if nchan == 4 and stats[:, 2].min() == stats[:, 3].max():
        const_alpha = float(stats[0, 2])
        nchan = 3
    base = float(settings.lens_base_coc_px)
    # A frame whose largest CoC is under 2 base gains nothing from the levels: they would add
    # their passes (and their approximated discs) for few pixels. Measured
    # on a 640x360 frame (one-octave blend): uniform CoC 7-11 px, 42-59
    # ms with the level, 28-40 ms without; with the half-octave blend, a threshold of base *
    # 2^0.5 instead (the most level 0 holds then) made grazing_floor 16.4 -> 21.5 ms and
    # sky_objects 34.6 -> 50.1 ms, PSNR 43.94 -> 43.73 dB on sky_objects.
    nlev = 1 if cmax < 2.0 * base else int(math.floor(math.log2(cmax / base))) + 2
    far_edges = _far_edges(float(stats[:, 1].max()), settings.lens_far_layers)
    return _Plan(nchan, nout, nchan + 1, const_alpha, base, nlev, far_edges,
                 2 + far_edges.shape[0] + 1, None)


def _level_split(col, coc, cmax: float, plan: _Plan):
    """Each pixel's share of level 0 and of its coarse level (``level_prep``), with the
    highlights bound for a coarse level moved to level 0 (:func:`select_highlights`).
    Returns (lev0, levf, row_mask, table_radius): table_radius the largest level-0 radius
    (base, or a highlight's)."""
    h, w = coc.shape
    if plan.nlev == 1:
        # no coarse level: every level-0 share is 1
        return (np.zeros((0, 0), dtype=np.int8), np.zeros((0, 0), dtype=np.float32), None,
                plan.base)
    lev0 = np.empty((h, w), dtype=np.int8)
    levf = np.empty((h, w), dtype=np.float32)
    row_mask = np.empty((h, plan.nlev), dtype=np.int8)
    _k.level_prep(coc, plan.base, plan.nlev, lev0, levf, row_mask)
    table_radius = max(plan.base, select_highlights(col, coc, plan.base,
                                                    brightness_pyramid(col, cmax), lev0, levf))
    return lev0, levf, row_mask, table_radius


def coarse_margin(t: _Tables, base: float) -> int:
    """Level pixels that a coarse level holds past the frame's right and bottom edges: the
    reach of its largest source (radius under base * 2^LEVEL_BLEND_OCTAVES / 2 level px, any
    cat's-eye bin) and 2 more (its last pixel and the bilinear tap). The levels' cells there
    hold the frame mirrored about its own edges (``_k.downsample_level``), so wherever that
    edge falls inside a level pixel, the scatter near it is the interior's (the level's own
    edge, mirrored by the scatter, lies past the frame's: a highlight there gained up to 50 %
    of its light, tests/test_lens_dof_edges.py)."""
    nq = t.nq
    qc = min(nq - 1, int(math.ceil(0.5 * base * 2.0 ** _k.LEVEL_BLEND_OCTAVES
                                   * RADIUS_STEPS_PER_PX)) + 1)
    rows = (np.arange(t.lut_len.shape[1] // nq)[:, None] * nq + np.arange(qc + 1)).ravel()
    off, ln = t.lut_off[:, rows], t.lut_len[:, rows]
    used = ln > 0.0
    ext = max(float(t.lut_reach[:, rows].max()),
              float(np.where(used, off + ln - 1.0, 0.0).max()), float(np.where(used, -off, 0.0).max()))
    return int(math.ceil(ext)) + 2


class _LevelBuffers:
    """The coarse levels' layers (block sums scattered at level resolution) and their row
    flags. Level 1 and the coarser levels live in separate buffers: the full-resolution pass
    reads level 1 only, so the coarser ones are freed (:meth:`cascade`) before it. A level
    holds ``margin`` pixels past the frame's right or bottom edge where that side is not a
    multiple of its pixel (:func:`coarse_margin`)."""

    def __init__(self, h: int, w: int, nlev: int, nlayers: int, nc: int, margin: int = 0):
        self.nlev, self.nlayers, self.nc = nlev, nlayers, nc
        self.up_h = np.zeros(nlev, dtype=np.int64)
        self.up_w = np.zeros(nlev, dtype=np.int64)
        self.up_off = np.zeros(nlev, dtype=np.int64)
        self.flag_off = np.zeros(nlev, dtype=np.int64)
        sizes, fsizes = 0, 0
        for lev in range(1, nlev):
            s = 1 << lev
            # a side that is a multiple of the level's pixel needs no margin (its mirror at the
            # level's edge is the frame's)
            self.up_h[lev] = -(-h // s) + (margin if h % s else 0)
            self.up_w[lev] = -(-w // s) + (margin if w % s else 0)
            self.up_off[lev] = sizes
            self.flag_off[lev] = fsizes
            sizes += nlayers * self.up_h[lev] * self.up_w[lev] * nc
            fsizes += nlayers * self.up_h[lev]
        self.size1 = int(nlayers * self.up_h[1] * self.up_w[1] * nc) if nlev > 1 else 0
        self.up_data = np.zeros(max(self.size1, 1), dtype=np.float32)
        self.up_coarse = np.zeros(max(sizes - self.size1, 1), dtype=np.float32)
        self.up_flag = np.zeros(max(fsizes, 1), dtype=np.int8)

    def view(self, lev: int) -> np.ndarray:
        """Level ``lev``'s layers, (nlayers, h_l, w_l, nc)."""
        hl, wl = int(self.up_h[lev]), int(self.up_w[lev])
        buf, off = ((self.up_data, 0) if lev == 1
                    else (self.up_coarse, int(self.up_off[lev]) - self.size1))
        return buf[off:off + self.nlayers * hl * wl * self.nc].reshape(self.nlayers, hl, wl,
                                                                        self.nc)

    def flag(self, lev: int) -> np.ndarray:
        """Level ``lev``'s row flags (nlayers, h_l): rows any source reached."""
        hl = int(self.up_h[lev])
        off = int(self.flag_off[lev])
        return self.up_flag[off:off + self.nlayers * hl].reshape(self.nlayers, hl)

    def cascade(self) -> None:
        """Add the coarse levels into level 1 (coarse to fine), so the full-resolution pass
        upsamples one level only; then free the coarser levels."""
        views = {lev: (self.view(lev), self.flag(lev)) for lev in range(1, self.nlev)}
        for lev in range(self.nlev - 1, 1, -1):
            _k.upsample_add(views[lev][0], views[lev][1], views[lev - 1][0], views[lev - 1][1])
        del views
        self.up_coarse = None

    def composite_args(self) -> tuple:
        """Level 1 as ``composite_full`` reads it."""
        return (self.up_data, self.up_off, self.up_h, self.up_w, self.up_flag, self.flag_off)


def _scatter_level(plan: _Plan, levels: _LevelBuffers, col, coc, lev0, levf, row_mask,
                   lev: int) -> None:
    """Coarse level ``lev``: block sums of each layer's share, its sources and their spans,
    scattered into ``levels.view(lev)``."""
    t = plan.tables
    hl, wl = int(levels.up_h[lev]), int(levels.up_w[lev])
    nlayers, nc = plan.nlayers, plan.nc
    acc = np.zeros((nlayers, hl, wl, nc), dtype=np.float32)
    coc_acc = np.zeros((nlayers, hl, wl), dtype=np.float32)
    span = np.empty((nlayers, hl, 2), dtype=np.int32)
    _k.downsample_level(col, coc, lev0, levf, row_mask, plan.far_edges, lev, acc, coc_acc, span)
    cnt = np.zeros((hl, t.rmax + 1), dtype=np.int64)
    scale = float(1 << lev)
    rq = float(RADIUS_STEPS_PER_PX)
    # the cat's eye: the level's own dithered bins (the full-resolution ones, read at the
    # cells' centre pixels, would alias the dither)
    q_bin = t.q_bin if t.q_bin.shape[0] == 0 else cats_eye_q_bin(coc.shape[1], coc.shape[0],
                                                                   t.nq, lev)
    _k.count_sources_level(acc, coc_acc, span, scale, rq, t.nq, t.lut_reach, q_bin, cnt)
    row_start, reach_ge = _build_sources(cnt, t.rmax)
    sx, sk, sq, sv = _source_arrays(int(row_start[-1]), nc)
    _k.fill_sources_level(acc, coc_acc, span, scale, t.rmax, rq, t.nq, t.lut_reach, t.lut_area,
                          q_bin, row_start, reach_ge, sx, sk, sq, sv)
    _k.spread_level(row_start, reach_ge, t.rmax, sx, sk, sq, sv, t.lut_off, t.lut_len,
                    levels.view(lev), levels.flag(lev))


def _full_sources(plan: _Plan, col, coc, lev0, levf) -> tuple:
    """The level-0 sources of the full-resolution pass (they read only coc, lev0, levf):
    (row_start, reach_ge, x, layer, radius index, value) as ``composite_full`` reads them."""
    t = plan.tables
    h = coc.shape[0]
    rq = float(RADIUS_STEPS_PER_PX)
    cnt = np.zeros((h, t.rmax + 1), dtype=np.int64)
    _k.count_sources_full(coc, lev0, levf, rq, t.nq, t.q_map, t.q_self, t.lut_reach, t.q_bin,
                          cnt)
    row_start, reach_ge = _build_sources(cnt, t.rmax)
    sources = _source_arrays(int(row_start[-1]), plan.nc)
    _k.fill_sources_full(col, coc, plan.far_edges, lev0, levf, t.rmax, rq, t.nq, t.q_map,
                         t.q_self, t.lut_reach, t.lut_area, t.q_bin, row_start, reach_ge,
                         *sources)
    return (row_start, reach_ge, *sources)


def _lens_tables(settings: DOFSettings, table_radius: float, base: float, w: int,
                 h: int) -> _Tables:
    """The span tables reaching ``table_radius`` (the largest level-0 radius: a highlight's
    may pass base) for the settings' aperture, and the level-0 radius map."""
    ratio = float(settings.aperture_ratio)
    blades, rot = int(settings.blades), float(settings.blade_rotation_deg)
    image = aperture_image_key(settings.aperture_image) if settings.aperture_image else None
    rmax, nq, lut_off, lut_len, lut_reach, lut_area = lens_tables(blades, rot, table_radius,
                                                                  ratio, image)
    q_bin = np.zeros((0, 0), dtype=np.int16)       # no position bins: one table per radius
    if settings.cats_eye > 0.0 and image is None:
        rmax, nq, lut_off, lut_len, lut_reach, lut_area, q_bin = cats_eye_tables(
            blades, rot, table_radius, ratio, float(settings.cats_eye), w, h)
    q_self = _own_pixel_q(blades, rot, base, ratio, image)
    q_map = level0_radius_map(blades, rot, table_radius, ratio, image)
    return _Tables(rmax, nq, lut_off, lut_len, lut_reach, lut_area, q_bin, q_self, q_map)


def _highlight_bins(t: _Tables, lev0) -> _Tables:
    """The cat's eye: the highlights (``_k.HIGHLIGHT_LEV0``) take the bin that holds them, not
    a dithered one, so their level-0 bokeh keep one crisp shape (dithered, a lamp's pixels mix
    two barrel positions: bokeh_lamps_cats_eye 27.49 -> 27.31 dB tone-mapped); the rest stay
    dithered, so the layer's coverage that normalises them has no seams."""
    if t.q_bin.shape[0] == 0 or lev0.shape[0] == 0:
        return t
    hi = lev0 <= _k.HIGHLIGHT_LEV0
    if not hi.any():
        return t
    h, w = lev0.shape
    return t._replace(q_bin=np.where(hi, cats_eye_q_bin(w, h, t.nq, 0, False), t.q_bin))


def finish_layers(near, tn, bgp, bgw, const_alpha: float, out):
    """The last passes: fill the hidden background (push-pull from half resolution where the
    far layers left holes) and composite near over far into ``out`` (H, W, nout) float32.
    near, bgp: (H, W, nchan) float32; tn, bgw: (H, W) float32."""
    h, w, nchan = bgp.shape
    has_background = bool(bgw.max() > 0.0)
    if has_background and h * w > 1 and bgw.min() < 1.0:
        p1 = np.empty(((h + 1) // 2, (w + 1) // 2, nchan), dtype=np.float64)
        w1 = np.empty(((h + 1) // 2, (w + 1) // 2), dtype=np.float64)
        _k.pull_level(bgp, bgw, p1, w1)
        filled_half = _push_pull(p1, w1)   # p1 is overwritten (filled in place)
        del p1, w1
    else:
        filled_half = np.zeros((1, 1, nchan))   # float64 like push-pull's: one signature
    _k.final_composite(near, tn, bgp, bgw, filled_half, has_background, float(const_alpha), out)
    return out
