"""Kernels of the layered thin-lens depth of field (``ssaopost.dof.lens``).

The estimator (see the wrapper's docstring for the model):

* every defocused pixel *scatters* its premultiplied colour over its own blur disc (or aperture
  polygon), normalised to unit mass, into the depth layer its signed CoC belongs to. The scatter
  is written as a gather over rows (each output row visits the source rows its sources reach,
  sources sorted by reach so only those that reach are visited), so rows are independent and the
  row loop writes only its own rows (bands run in parallel: ``_jit.row_parallel``);
* one source row contributes to an output row with one horizontal *span* whose length is the
  exact area of the shape inside that one-pixel band (tables per quantised radius and row
  offset, built by the wrapper); spans go into a per-row difference buffer (fractional,
  anti-aliased ends) and a float64 prefix sum turns them into coverage. A span costs the same
  whatever its length, so a source of diameter d costs about d + 1 span adds;
* big discs are scattered on a coarser pyramid level: the level's share of every pixel is
  tent-splatted onto the 2^L coarser grid (mass and centroid kept), scattered with a disc shrunk
  to keep the total variance, and upsampled bilinearly. Each level holds diameters of base/2 to
  base * 2^LEVEL_BLEND_OCTAVES of its own pixels, so the frame cost stays nearly flat as the
  blur grows; highlights (pixels much brighter than their surroundings) stay at full
  resolution within a span budget, so their bokeh keep the aperture's edge;
* the layers are composited front to back (near field additive, background layers with the
  over operator, each layer's coverage capped at 1), the background is normalised by its
  coverage and its holes (hidden behind the near field) are filled by push-pull.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ._jit import inline_kernel, kernel, row_parallel, rows_of

#: Layer index of the near field (signed CoC <= -0.5 px) and of the in-focus pixels.
NEAR_LAYER = 0
FOCUS_LAYER = 1

#: Variance per axis (level px^2) that the tent splat (1/6) plus the bilinear upsampling (1/6)
#: add to a coarse level's scatter; the disc is shrunk to keep the total variance.
COARSE_VARIANCE_PX2 = 1.0 / 3.0
#: Smallest disc radius on a coarse level (level px) after that shrinking.
MIN_COARSE_RADIUS = 0.3

# WEIGHTS: the ``weight`` of each row launcher below (rows_of) scales the swept array's size to
# the work compared with _jit.MIN_PARALLEL_ELEMENTS; they are set so that a pass taking under
# about 0.5 ms on one thread stays on one (a second thread's wake-up and join cost 0.1-0.2 ms
# per launch on this 2-core VM).
# Calibrated on the 640x360 bench frames at 4 and 64 px (each launch timed
# on one and on two threads): the count, fill, spread and upsampling passes of the coarse
# levels, the full-resolution source count, the push-pull levels and the downsample took
# 0.02-0.6 ms and ran no faster, most slower, on two threads (1.1-1.4 ms lost per frame at
# 64 px, 0.2-0.6 ms at 4 px). At 1080p each is 9x the work and runs in row bands (frames up
# to ssaopost.dof.lens.TASK_PARALLEL_MAX_PIXELS run the levels' passes as one-thread tasks).

#: Width (octaves of CoC) of the blend between two pyramid levels, at the start of each
#: octave: a CoC of base * 2^(L + u), 0 <= u < 1, puts min(u / blend, 1) of its weight on level
#: L + 1, so level L holds diameters base/2 .. base * 2^blend of its own pixels. Pixels in a
#: blend are scattered twice, and the finer copy pays the larger disc's spans. Measured on the
#: 8 bench scenes (aperture opened to a 64 px CoC, one thread):
#: one octave 64/4 px cost 1.00-1.64x, 0.75: 0.82-1.34x, 0.5: 0.79-1.30x, for a PSNR change
#: against the path-traced DOF of 0, -0.11 and -0.27 dB at most (sphere_plane 38.36 -> 38.09).
LEVEL_BLEND_OCTAVES = 0.5


@inline_kernel
def layer_of(c, far_edges):
    """Depth layer of a signed CoC: 0 near (c <= -0.5), 1 in focus, 2.. far by ``far_edges``."""
    if c <= -0.5:
        return NEAR_LAYER
    if c < 0.5:
        return FOCUS_LAYER
    k = 2
    for j in range(far_edges.shape[0]):
        if c >= far_edges[j]:
            k += 1
    return k


@kernel
def level_split(abs_coc, base, nlev):
    """Pyramid level L0 and the weight that goes one level down (to L0 + 1).

    Level L carries diameters base * 2^(L-1) .. base * 2^(L + LEVEL_BLEND_OCTAVES), the
    weight moving linearly in log2(diameter) across each blend, so neighbouring CoCs never jump
    between levels.
    """
    if abs_coc <= base:
        return 0, 0.0
    u = math.log2(abs_coc / base)
    l0 = int(u)
    f = min((u - l0) / LEVEL_BLEND_OCTAVES, 1.0)
    if l0 >= nlev - 1:
        return nlev - 1, 0.0
    return l0, f


@kernel
def level0_share(l0, f):
    """Level-0 weight of a defocused pixel from :func:`level_prep`'s level L0 and share f."""
    return 1.0 - f if l0 == 0 else 0.0


#: ``lev0`` of a highlight (:func:`mark_highlights`) is HIGHLIGHT_LEV0 - L0 (L0 its level from
#: :func:`level_prep`, its share f kept): its colour goes to level 0 alone, its coverage stays
#: on L0 and L0 + 1 as any pixel's. The coverage only normalises the layer, so a highlight then
#: leaves neither a hole nor a surplus of coverage where its exact level-0 shape and the coarse
#: approximation of that shape differ: the layer's coverage is what it would be without the
#: highlight path, and the highlight keeps its light for every aperture (the hole of the coarse
#: shape under the exact shape took up to 1.9 % of a ratio-2 highlight's light at 16 px and
#: 3.4 % with an aperture image; ``benchmarks/lens_energy.py``).
HIGHLIGHT_LEV0 = -2


@kernel
def level0_weights(l0, f):
    """(colour, coverage) weights on level 0 of a defocused pixel (``level_prep``'s L0 and
    share f; a highlight's colour weight is 1, its coverage is its level's split)."""
    if l0 <= HIGHLIGHT_LEV0:
        return 1.0, level0_share(HIGHLIGHT_LEV0 - l0, f)
    wt = level0_share(l0, f)
    return wt, wt


@kernel
def quantise_radius(r, rq_per_px, nq):
    """The table index of radius r, clamped to 1 .. nq - 1 (before the conversion to an
    integer: a radius over 2^58 px would overflow it)."""
    v = r * rq_per_px + 0.5
    if not (v < nq - 1.0):
        return nq - 1
    q = int(v)
    if q < 1:
        q = 1
    return q


@kernel
def level0_radius(a, rq_per_px, nq, q_map):
    """The table index of the level-0 disc of a CoC diameter a (>= 0): the quantised radius
    a / 2 through ``q_map``, the wrapper's variance match (``ssaopost.dof.lens.
    level0_radius_map``: the spans' area sampling adds a 1 px box to the disc)."""
    return q_map[quantise_radius(0.5 * a, rq_per_px, nq)]


# --------------------------------------------------------------------------------------------
# Source lists (CSR per row, sorted by reach, largest first)
# --------------------------------------------------------------------------------------------

@row_parallel(rows_of(0, 0, weight=0.25))  # rows of coc (cheap per pixel, see WEIGHTS)
def count_sources_full(y0, y1, coc, lev0, levf, rq_per_px, nq, q_map, q_self, lut_reach, q_bin,
                       cnt):
    """Level-0 sources per row and reach: defocused pixels (|c| >= 0.5) with level-0 weight
    (from :func:`level_prep`'s lev0 and levf; empty arrays: no coarse level, all weights 1),
    except discs that stay in their own pixel (quantised radius <= q_self, see
    :func:`composite_full`)."""
    h, w = coc.shape
    has_levels = lev0.shape[0] != 0
    for y in range(y0, y1):
        for x in range(w):
            c = coc[y, x]
            a = abs(c)
            if a < 0.5:
                continue
            if has_levels and level0_weights(lev0[y, x], levf[y, x])[0] <= 0.0:
                continue
            q = level0_radius(a, rq_per_px, nq, q_map)
            if q <= q_self:
                continue
            if q_bin.shape[0] != 0:
                q += q_bin[y, x]          # the cat's eye: the tables of the pixel's position bin
            cnt[y, lut_reach[1 if c <= -0.5 else 0, q]] += 1


@row_parallel(rows_of(1, 0))  # rows of coc
def fill_sources_full(y0, y1, color, coc, far_edges, lev0, levf, rmax, rq_per_px, nq, q_map, q_self, lut_reach,
                      lut_area, q_bin, row_start, reach_ge, src_x, src_k, src_q, src_v):
    """Write the level-0 sources counted by :func:`count_sources_full`: position, layer,
    radius and colour/area (last channel: 1/area)."""
    h, w = coc.shape
    nchan = src_v.shape[1] - 1            # colour channels used (an alpha may be left out)
    has_levels = lev0.shape[0] != 0
    for y in range(y0, y1):
        pos = np.empty(rmax + 1, dtype=np.int64)
        for j in range(rmax + 1):
            pos[j] = row_start[y] + (reach_ge[y, j + 1] if j + 1 <= rmax else 0)
        for x in range(w):
            c = coc[y, x]
            a = abs(c)
            if a < 0.5:
                continue
            wt = 1.0
            high = False            # a highlight: colour weight 1, coverage its level's split
            if has_levels:
                l0 = lev0[y, x]
                if l0 <= HIGHLIGHT_LEV0:
                    high = True
                else:
                    wt = level0_share(l0, levf[y, x])
                    if wt <= 0.0:
                        continue
            q = level0_radius(a, rq_per_px, nq, q_map)
            if q <= q_self:
                continue
            if q_bin.shape[0] != 0:
                q += q_bin[y, x]
            k = layer_of(c, far_edges)
            shape = 1 if k == NEAR_LAYER else 0
            j = lut_reach[shape, q]
            i = pos[j]
            pos[j] += 1
            src_x[i] = x
            src_k[i] = k
            src_q[i] = q
            s = wt / lut_area[shape, q]
            for ch in range(nchan):
                src_v[i, ch] = color[y, x, ch] * s
            src_v[i, nchan] = s
            if high:
                src_v[i, nchan] = level0_weights(lev0[y, x], levf[y, x])[1] / lut_area[shape, q]


@row_parallel(rows_of(0, 0))  # rows of coc
def level_prep(y0, y1, coc, base, nlev, lev0, levf, row_mask):
    """Per pixel: pyramid level L0 and the share f going to L0 + 1 (-1 for in-focus pixels);
    per row: row_mask[y, L] = 1 where some pixel of the row has weight on level L."""
    h, w = coc.shape
    for y in range(y0, y1):
        for lev in range(nlev):
            row_mask[y, lev] = 0
        for x in range(w):
            a = abs(coc[y, x])
            if a < 0.5:
                lev0[y, x] = -1
                levf[y, x] = 0.0
                continue
            l0, f = level_split(a, base, nlev)
            lev0[y, x] = l0
            levf[y, x] = f
            f = levf[y, x]      # the mask follows the stored (float32) share, as its readers do
            if f < 1.0:
                row_mask[y, l0] = 1
            if f > 0.0:
                row_mask[y, l0 + 1] = 1


# --------------------------------------------------------------------------------------------
# Highlights: pixels of a coarse level's CoC that stand out of their surroundings are scattered
# at full resolution (their bokeh keeps its edge; the levels would soften it by a level pixel)
# --------------------------------------------------------------------------------------------

#: Bins per octave of the brightness ratio in the highlight budget's histogram, and bins in all
#: (20 octaves above the smallest ratio; brighter pixels share the last bin).
HIGHLIGHT_BINS_PER_OCTAVE = 8
HIGHLIGHT_BINS = 160


@inline_kernel
def brightness(color, y, x):
    """A pixel's brightness for the highlight test: its largest colour channel (>= 0)."""
    return max(color[y, x, 0], color[y, x, 1], color[y, x, 2], 0.0)


@row_parallel(rows_of(1, 0, weight=1))  # rows of out
def brightness_half(y0, y1, color, out):
    """out (ceil(H/2), ceil(W/2)) float32: mean brightness of each 2x2 block (of the pixels
    the frame has, at an odd edge)."""
    h, w = color.shape[0], color.shape[1]
    wc = out.shape[1]
    for yc in range(y0, y1):
        ya = 2 * yc
        yb = min(ya + 1, h - 1)
        for xc in range(wc):
            xa = 2 * xc
            xb = min(xa + 1, w - 1)
            v = brightness(color, ya, xa) + brightness(color, ya, xb) \
                + brightness(color, yb, xa) + brightness(color, yb, xb)
            out[yc, xc] = 0.25 * v


@row_parallel(rows_of(1, 0, weight=0.5))  # rows of out
def mean_half(y0, y1, src, out):
    """out = 2x2 block means of src (edge pixels repeated at an odd edge)."""
    h, w = src.shape
    wc = out.shape[1]
    for yc in range(y0, y1):
        ya = 2 * yc
        yb = min(ya + 1, h - 1)
        for xc in range(wc):
            xa = 2 * xc
            xb = min(xa + 1, w - 1)
            out[yc, xc] = 0.25 * (src[ya, xa] + src[ya, xb] + src[yb, xa] + src[yb, xb])


#: :func:`highlight_histogram`'s bin for a pixel that is no highlight candidate.
NO_BIN = 255


@row_parallel(rows_of(1, 0, weight=0.25))  # rows of coc
def highlight_histogram(y0, y1, color, coc, base, mip_data, mip_off, mip_h, mip_w, nmip,
                        min_ratio, bins, hist):
    """Per pixel bound for a coarse level (|c| > base): its highlight ratio, its brightness
    over the mean brightness around it, over about its blur disc (the bilinear lookup of the
    brightness pyramid at 2^L ~ |c| / 2 .. |c|: a footprint of about the disc). Where that
    is at least min_ratio: its bin log2(ratio / min_ratio) in 1 / HIGHLIGHT_BINS_PER_OCTAVE
    octaves (bins (H, W) uint8; NO_BIN for every other pixel), and per row the
    full-resolution scatter cost (|c| + 1 spans) of each bin (hist (H, HIGHLIGHT_BINS)
    float64)."""
    h, w = coc.shape
    # the bilinear taps of each pyramid level along x (per column) and y (per row),
    # precomputed (this pass visits most pixels of a strong blur)
    tx0 = np.empty((nmip, w), dtype=np.int64)
    tx1 = np.empty((nmip, w), dtype=np.int64)
    tfx = np.empty((nmip, w), dtype=np.float32)
    for li in range(nmip):
        inv = 1.0 / (2 << li)
        wl = mip_w[li]
        for x in range(w):
            u = (x + 0.5) * inv - 0.5
            uf = math.floor(u)
            tx0[li, x] = mip_off[li] + min(max(int(uf), 0), wl - 1)
            tx1[li, x] = mip_off[li] + min(max(int(uf) + 1, 0), wl - 1)
            tfx[li, x] = u - uf
    ty0 = np.empty(nmip, dtype=np.int64)
    ty1 = np.empty(nmip, dtype=np.int64)
    tfy = np.empty(nmip, dtype=np.float32)
    for y in range(y0, y1):
        for j in range(hist.shape[1]):
            hist[y, j] = 0.0
        for li in range(nmip):
            inv = 1.0 / (2 << li)
            hl = mip_h[li]
            v = (y + 0.5) * inv - 0.5
            vf = math.floor(v)
            ty0[li] = min(max(int(vf), 0), hl - 1) * mip_w[li]
            ty1[li] = min(max(int(vf) + 1, 0), hl - 1) * mip_w[li]
            tfy[li] = v - vf
        for x in range(w):
            bins[y, x] = NO_BIN
            a = abs(coc[y, x])
            if not (a > base):
                continue
            b = brightness(color, y, x)
            if b <= 0.0:
                continue
            li = 0                  # level floor(log2(a)) - 1 of the packed levels
            while li < nmip - 1 and float(4 << li) <= a:
                li += 1
            fx = tfx[li, x]
            fy = tfy[li]
            m = bilerp(mip_data[ty0[li] + tx0[li, x]], mip_data[ty0[li] + tx1[li, x]],
                       mip_data[ty1[li] + tx0[li, x]], mip_data[ty1[li] + tx1[li, x]], fx, fy)
            if b < min_ratio * m:
                continue
            r = b / m if m > 0.0 else 1e30
            j = min(int(math.log2(r / min_ratio) * HIGHLIGHT_BINS_PER_OCTAVE), HIGHLIGHT_BINS - 1)
            bins[y, x] = j
            hist[y, j] += a + 1.0


@row_parallel(rows_of(0, 0, weight=0.25))  # rows of bins
def mark_highlights(y0, y1, bins, coc, first_bin, lev0, levf, row_max):
    """Pixels whose :func:`highlight_histogram` bin is at least first_bin put their colour on
    level 0 only (lev0 HIGHLIGHT_LEV0 - L0, share kept: their coverage stays on their levels);
    row_max[y] = the largest |c| among them (0 if none)."""
    h, w = coc.shape
    for y in range(y0, y1):
        row_max[y] = 0.0
        for x in range(w):
            j = bins[y, x]
            if j == NO_BIN or j < first_bin:
                continue
            lev0[y, x] = HIGHLIGHT_LEV0 - lev0[y, x]
            row_max[y] = max(row_max[y], abs(coc[y, x]))


# The stages of downsample_level (inlined by numba: one kernel body, as before the split).

@inline_kernel
def mirrored(x, n):
    """The frame's pixel that virtual pixel x (>= 0) shows: the frame mirrored about its far
    edge n (and about 0 past 2 n)."""
    if x < n:
        return x
    x = x % (2 * n)
    return x if x < n else 2 * n - 1 - x


@inline_kernel
def _tent_columns(inv_s, xas, xbs, fxs, wl):
    """The tent along x, per full-resolution column x (virtual past the frame's width): its
    two level columns (clamped) and the second one's weight."""
    for x in range(xas.shape[0]):
        u = (x + 0.5) * inv_s - 0.5
        x0f = math.floor(u)
        xas[x] = min(max(int(x0f), 0), wl - 1)
        xbs[x] = min(max(int(x0f) + 1, 0), wl - 1)
        fxs[x] = u - x0f


@inline_kernel
def _band_source_rows(y0, y1, s, h, hh):
    """The full-resolution rows [y_lo, y_hi) whose tent reaches level rows [y0, y1) (of h;
    the band at an edge also takes the rows whose tent folds onto that edge row)."""
    y_lo = max(0, int(math.floor((y0 - 1.0) * s + 0.5 * s - 0.5)))
    y_hi = min(hh, int(math.ceil(y1 * s + 0.5 * s - 0.5)) + 1)
    if y0 == 0:
        y_lo = 0
    if y1 == h:
        y_hi = hh
    return y_lo, y_hi


@inline_kernel
def _tent_rows(y, inv_s, h, y0, y1):
    """The tent along y of full-resolution row y: its two level rows (ya, yb) and their
    weights, a weight 0 for a row outside this band [y0, y1) (mass beyond a border folds onto
    the edge row)."""
    v = (y + 0.5) * inv_s - 0.5
    v0f = math.floor(v)
    fy = v - v0f
    ya = min(max(int(v0f), 0), h - 1)
    yb = min(max(int(v0f) + 1, 0), h - 1)
    wya = 1.0 - fy
    wyb = fy
    if ya == yb:            # folded at the border: one row takes the whole weight
        wya = 1.0
        wyb = 0.0
    if not (ya >= y0 and ya < y1 and wya > 0.0):
        wya = 0.0
    if not (yb >= y0 and yb < y1 and wyb > 0.0):
        wyb = 0.0
    return ya, yb, wya, wyb


@inline_kernel
def _flush_run(hrow, lo, hi, k, xa, xb, a, b):
    """Add a run's sums to cells xa and xb of layer k's level row (a, b: colour (3 or 4
    channels, a[3] unused for 3), coverage, weight times |c|), widening its written range."""
    nchan = hrow.shape[2] - 2
    lo[k] = min(lo[k], xa)
    hi[k] = max(hi[k], xb)
    hrow[k, xa, 0] += a[0]
    hrow[k, xa, 1] += a[1]
    hrow[k, xa, 2] += a[2]
    hrow[k, xb, 0] += b[0]
    hrow[k, xb, 1] += b[1]
    hrow[k, xb, 2] += b[2]
    if nchan == 4:
        hrow[k, xa, 3] += a[3]
        hrow[k, xb, 3] += b[3]
    hrow[k, xa, nchan] += a[4]
    hrow[k, xb, nchan] += b[4]
    hrow[k, xa, nchan + 1] += a[5]
    hrow[k, xb, nchan + 1] += b[5]


@inline_kernel
def _splat_row_x(y, color, coc, lev0, levf, far_edges, level, xas, xbs, fxs, hrow, lo, hi):
    """Splat full-resolution row y along x into one level-wide row per layer (hrow: colour,
    coverage, weight times |c|; lo, hi: each layer's written cells). Consecutive pixels of one
    layer that feed the same two cells (runs of about 2^level) are summed in registers and
    added to the row once per run."""
    ww = coc.shape[1]
    nx = xas.shape[0]           # the frame's columns, then virtual ones (mirrored, ``mirrored``)
    nchan = hrow.shape[2] - 2
    run_k = -1
    run_xa = -1
    run_xb = -1
    a0 = a1 = a2 = a3 = a_cov = a_coc = 0.0
    b0 = b1 = b2 = b3 = b_cov = b_coc = 0.0
    # x indexes the frame unsigned: numba adds a negative-index wrap-around to a signed index
    # it cannot prove non-negative (the mirrored one), 8 array reads per pixel here
    x = np.uint64(0)
    for xv in range(nx + 1):
        if xv == nx and run_k < 0:
            break               # the row's end, no run open
        k = -1
        xa = run_xa
        xb = run_xb
        if xv < nx:
            x = np.uint64(xv if xv < ww else mirrored(xv, ww))
            # the pixel's share of this level (1 - levf on its own level, levf on the next);
            # a highlight's colour is on level 0 (paint 0), its coverage here
            l0 = lev0[y, x]
            paint = True
            if l0 == level:
                wt = 1.0 - levf[y, x]
            elif l0 + 1 == level and l0 >= 0:
                wt = levf[y, x]
            elif l0 <= HIGHLIGHT_LEV0:
                paint = False
                l0 = HIGHLIGHT_LEV0 - l0
                if l0 == level:
                    wt = 1.0 - levf[y, x]
                elif l0 + 1 == level:
                    wt = levf[y, x]
                else:
                    continue
            else:
                continue
            if wt <= 0.0:
                continue
            c = coc[y, x]
            k = layer_of(c, far_edges)
            xa = xas[xv]
            xb = xbs[xv]
        if k != run_k or xa != run_xa or xb != run_xb:   # a new run (k = -1: the row's end)
            if run_k >= 0:
                _flush_run(hrow, lo, hi, run_k, run_xa, run_xb,
                           (a0, a1, a2, a3, a_cov, a_coc), (b0, b1, b2, b3, b_cov, b_coc))
            run_k = k
            run_xa = xa
            run_xb = xb
            if k < 0:
                continue
            a0 = a1 = a2 = a3 = a_cov = a_coc = 0.0
            b0 = b1 = b2 = b3 = b_cov = b_coc = 0.0
        fx = fxs[xv]
        wa = wt * (1.0 - fx)
        wb = wt * fx
        a = abs(c)
        a_cov += wa
        b_cov += wb
        a_coc += a * wa
        b_coc += a * wb
        if not paint:
            continue
        cv = color[y, x, 0]
        a0 += cv * wa
        b0 += cv * wb
        cv = color[y, x, 1]
        a1 += cv * wa
        b1 += cv * wb
        cv = color[y, x, 2]
        a2 += cv * wa
        b2 += cv * wb
        if nchan == 4:
            cv = color[y, x, 3]
            a3 += cv * wa
            b3 += cv * wb


@inline_kernel
def _add_row_to_level(hrow, lo, hi, ya, yb, wya, wyb, inv, acc, coc_acc, row_span):
    """Add each layer's level row to level rows ya and yb with their tent weights (times inv =
    1/4^L), widen those rows' spans, and clear the row's written cells for the next row."""
    nk = acc.shape[0]
    nchan = acc.shape[3] - 1
    wl = acc.shape[2]
    for k in range(nk):
        if hi[k] < lo[k]:
            continue
        for row in range(2):
            yl = ya if row == 0 else yb
            wy = (wya if row == 0 else wyb) * inv
            if wy <= 0.0:
                continue
            row_span[k, yl, 0] = min(row_span[k, yl, 0], lo[k])
            row_span[k, yl, 1] = max(row_span[k, yl, 1], hi[k] + 1)
            for xl in range(lo[k], hi[k] + 1):
                for ch in range(nchan + 1):
                    acc[k, yl, xl, ch] += hrow[k, xl, ch] * wy
                coc_acc[k, yl, xl] += hrow[k, xl, nchan + 1] * wy
        for xl in range(lo[k], hi[k] + 1):
            for ch in range(nchan + 2):
                hrow[k, xl, ch] = 0.0
        lo[k] = wl
        hi[k] = -1


# rows of acc; it reads every pixel of coc, and a band of b level rows reads the full-resolution
# rows of b + 1 (its edge rows are shared with the next band): 4 rows keep that under 1.25x
@row_parallel(rows_of(7, 1, weight=0.5, work_index=1, min_band_rows=4))
def downsample_level(y0, y1, color, coc, lev0, levf, row_mask, far_edges, level, acc, coc_acc,
                     row_span):
    """Tent-splatted sums (scaled by 1/4^L) of the level's share of every pixel, per layer.

    acc (K, h, w, C + 1): premultiplied colour and coverage; coc_acc (K, h, w): weight times |c|
    (for the mean CoC); row_span (K, h, 2) int32: the columns [start, stop) of each layer row
    that may be non-zero (stop <= start: an empty row). The splat, the scatter and the bilinear
    upsampling are all linear, so the mass and its centroid (a highlight's position) are kept
    exactly away from the borders.

    The tent is separable: a full-resolution row is first splatted along x into one level-wide
    row per layer (two cells per pixel, :func:`_splat_row_x`), which is then added to the two
    level rows the row's tent spans (:func:`_add_row_to_level`; mass beyond a border folds
    onto the edge row or column). Only the level rows of this band [y0, y1) are written (a row
    on a band edge is read by both bands); every level cell sums its rows in row order,
    whatever the banding.

    The level may extend past the frame's right and bottom edges (a margin, h * 2^L > H):
    its cells there sum the frame mirrored about those edges (virtual rows and columns,
    :func:`mirrored`), so the scatter sees the frame's own mirror wherever its edge falls
    in a level pixel (the level's own edge, past the frame's, would mirror there).
    """
    hh_f, ww = coc.shape
    nk = acc.shape[0]
    nchan = acc.shape[3] - 1
    s = 1 << level
    inv_s = 1.0 / s
    inv = inv_s * inv_s
    h = acc.shape[1]
    wl = acc.shape[2]
    # rows and columns of the frame, then virtual ones where the level has a margin (without
    # one, the edge pixel's tent folds onto the edge cell)
    hh = hh_f if h * s < hh_f + s else h * s
    nxv = ww if wl * s < ww + s else wl * s
    # one level row per layer: colour, coverage, weight times |c|
    # (kept zero between rows: a row clears the cells it flushed, [lo[k], hi[k]] per layer)
    hrow = np.zeros((nk, wl, nchan + 2), dtype=np.float32)
    lo = np.full(nk, wl, dtype=np.int64)
    hi = np.full(nk, -1, dtype=np.int64)
    xas = np.empty(nxv, dtype=np.int64)
    xbs = np.empty(nxv, dtype=np.int64)
    fxs = np.empty(nxv, dtype=np.float64)
    _tent_columns(inv_s, xas, xbs, fxs, wl)
    for k in range(nk):
        for yl in range(y0, y1):
            row_span[k, yl, 0] = wl
            row_span[k, yl, 1] = 0
    y_lo, y_hi = _band_source_rows(y0, y1, s, h, hh)
    for yv in range(y_lo, y_hi):
        y = np.uint64(yv if yv < hh_f else mirrored(yv, hh_f))   # unsigned: see _splat_row_x
        if row_mask[y, level] == 0:
            continue
        ya, yb, wya, wyb = _tent_rows(yv, inv_s, h, y0, y1)
        if wya == 0.0 and wyb == 0.0:
            continue
        _splat_row_x(y, color, coc, lev0, levf, far_edges, level, xas, xbs, fxs, hrow, lo, hi)
        _add_row_to_level(hrow, lo, hi, ya, yb, wya, wyb, inv, acc, coc_acc, row_span)


@kernel
def level_source(coc_acc, k, y, x, wt, scale, rq_per_px, nq):
    """Quantised radius of a coarse source from its mean CoC, shrunk for the coarse path."""
    r = 0.5 * coc_acc[k, y, x] / wt / scale
    # the tent splat and the bilinear upsampling each add a variance of 1/6 level px^2 per
    # axis, the cascade of upsamplings through the finer levels (1/18)(1 - 4^(1-L)); a disc of
    # radius r has r^2 / 4: shrink the disc so the total blur keeps its variance
    var = COARSE_VARIANCE_PX2 + (1.0 - 4.0 / (scale * scale)) / 18.0
    r2 = r * r - var * 4.0
    r = math.sqrt(r2) if r2 > MIN_COARSE_RADIUS * MIN_COARSE_RADIUS else MIN_COARSE_RADIUS
    return quantise_radius(r, rq_per_px, nq)


@kernel
def level_bin(q_bin, y, x, scale):
    """The cat's-eye table offset of coarse pixel (y, x) at ``scale``: its centre's full-resolution
    pixel's."""
    yy = min(int((y + 0.5) * scale), q_bin.shape[0] - 1)
    xx = min(int((x + 0.5) * scale), q_bin.shape[1] - 1)
    return q_bin[yy, xx]


@row_parallel(rows_of(0, 1, weight=1 / 16))  # rows of acc
def count_sources_level(y0, y1, acc, coc_acc, row_span, scale, rq_per_px, nq, lut_reach, q_bin,
                        cnt):
    nk, h, w, nc = acc.shape
    for y in range(y0, y1):
        for k in range(nk):
            for x in range(row_span[k, y, 0], row_span[k, y, 1]):
                wt = acc[k, y, x, nc - 1]
                if wt <= 0.0:
                    continue
                q = level_source(coc_acc, k, y, x, wt, scale, rq_per_px, nq)
                if q_bin.shape[0] != 0:
                    q += level_bin(q_bin, y, x, scale)
                cnt[y, lut_reach[1 if k == NEAR_LAYER else 0, q]] += 1


@row_parallel(rows_of(0, 1, weight=1 / 8))  # rows of acc
def fill_sources_level(y0, y1, acc, coc_acc, row_span, scale, rmax, rq_per_px, nq, lut_reach,
                       lut_area, q_bin, row_start, reach_ge, src_x, src_k, src_q, src_v):
    nk, h, w, nc = acc.shape
    for y in range(y0, y1):
        pos = np.empty(rmax + 1, dtype=np.int64)
        for j in range(rmax + 1):
            pos[j] = row_start[y] + (reach_ge[y, j + 1] if j + 1 <= rmax else 0)
        for k in range(nk):
            for x in range(row_span[k, y, 0], row_span[k, y, 1]):
                wt = acc[k, y, x, nc - 1]
                if wt <= 0.0:
                    continue
                shape = 1 if k == NEAR_LAYER else 0
                q = level_source(coc_acc, k, y, x, wt, scale, rq_per_px, nq)
                if q_bin.shape[0] != 0:
                    q += level_bin(q_bin, y, x, scale)
                j = lut_reach[shape, q]
                i = pos[j]
                pos[j] += 1
                src_x[i] = x
                src_k[i] = k
                src_q[i] = q
                s = 1.0 / lut_area[shape, q]
                for ch in range(nc):
                    src_v[i, ch] = acc[k, y, x, ch] * s


# --------------------------------------------------------------------------------------------
# Scatter-as-gather of one output row
# --------------------------------------------------------------------------------------------

@kernel
def clear_layer(diff, k):
    for x in range(diff.shape[1]):
        for ch in range(diff.shape[2]):
            diff[k, x, ch] = 0.0


@kernel
def splat_span(diff, k, ia0, ia1, ib0, ib1, wa0, fa, wb0, fb, src_v, i):
    """The four difference-array updates of one anti-aliased span (indices already in range):
    +wa0 at ia0, +fa at ia1, +wb0 at ib0, -fb at ib1, times source i's value. (The hot loop of
    :func:`spread_row` writes the RGB + coverage case out; this serves the rest.)"""
    for ch in range(diff.shape[2]):
        v = src_v[i, ch]
        diff[k, ia0, ch] += v * wa0
        diff[k, ia1, ch] += v * fa
        diff[k, ib0, ch] += v * wb0
        diff[k, ib1, ch] -= v * fb


@kernel
def add_span(diff, k, a, b, src_v, i):
    """Add source i's value times the coverage of [a, b] (pixel j spans [j, j + 1])."""
    width2 = diff.shape[1]
    fa_floor = math.floor(a)
    fb_floor = math.floor(b)
    fa = a - fa_floor
    fb = b - fb_floor
    ia = int(fa_floor)
    ib = int(fb_floor)
    ia0 = min(max(ia, 0), width2 - 1)
    ia1 = min(max(ia + 1, 0), width2 - 1)
    ib0 = min(max(ib, 0), width2 - 1)
    ib1 = min(max(ib + 1, 0), width2 - 1)
    wa0 = 1.0 - fa
    wb0 = fb - 1.0
    splat_span(diff, k, ia0, ia1, ib0, ib1, wa0, fa, wb0, fb, src_v, i)


@kernel
def spread_source_row(yq, dy, row_start, reach_ge, rmax, src_x, src_k, src_q, src_v, lut_off,
                      lut_len, diff, used):
    """Spans of the sources of row yq on the row dy below them; the parts beyond the left and
    right image edges are mirrored back inside (so borders keep energy and coverage)."""
    width = diff.shape[1] - 2
    n = reach_ge[yq, abs(dy)]
    s0 = row_start[yq]
    nseg = lut_len.shape[2] // (2 * rmax + 1)
    col0 = (dy + rmax) * nseg
    for i in range(s0, s0 + n):
        k = np.int64(src_k[i])
        shape = 1 if k == NEAR_LAYER else 0
        q = src_q[i]
        for col in range(col0, col0 + nseg):
            length = lut_len[shape, q, col]
            if length <= 0.0:
                break
            a = src_x[i] + lut_off[shape, q, col]
            b = a + length
            if used[k] == 0:
                clear_layer(diff, k)
                used[k] = 1
            add_span(diff, k, a, b, src_v, i)
            if a < 0.0:
                add_span(diff, k, -min(b, 0.0), -a, src_v, i)
            if b > width:
                add_span(diff, k, 2.0 * width - b, 2.0 * width - max(a, width), src_v, i)


@kernel
def spread_row(y, nrows, row_start, reach_ge, rmax, src_x, src_k, src_q, src_v, lut_off,
               lut_len, diff, used):
    """Add every source's span on output row ``y`` to ``diff`` (K, W + 2, C + 1) differences.

    A source of quantised radius q covers, on the row dy below it, the pixel interval
    [x + lut_off, x + lut_off + lut_len] (in coordinates where pixel i spans [i, i + 1]);
    its value per unit length is src_v. Bands beyond the top and bottom image edges are
    mirrored back (row -1 - y lands on row y). ``used[k]`` is set (and the layer zeroed) the
    first time layer k gets a span.

    The hot loop indexes flat views with unsigned integers: numba adds a negative-index
    wrap-around (compare, mask, add) to every signed index, and this loop makes 20 array
    accesses per span (composite_full on grazing_floor -15..-17 %, corner_contact -17..-18 %,
    one thread, two runs; same values).
    """
    width = diff.shape[1] - 2
    width2 = diff.shape[1]
    nc = diff.shape[2]
    diff_flat = diff.reshape(diff.size)
    off_flat = lut_off.reshape(lut_off.size)      # [shape, q, col] -> (shape nq + q) ncol + col
    len_flat = lut_len.reshape(lut_len.size)
    ncol = lut_len.shape[2]
    near_base = lut_len.shape[1] * ncol
    # spans per band: 1 for a convex aperture, several for an aperture image (lut_len's last
    # axis holds (dy + rmax) * nseg + segment)
    nseg = ncol // (2 * rmax + 1)
    nseg_u = np.uint64(nseg)
    u1 = np.uint64(1)
    u2 = np.uint64(2)
    u3 = np.uint64(3)
    u4 = np.uint64(4)
    u5 = np.uint64(5)
    u6 = np.uint64(6)
    u7 = np.uint64(7)
    for yq in range(max(0, y - rmax), min(nrows, y + rmax + 1)):
        # the hot loop, written out (spread_source_row does the same for mirrored rows)
        dy = y - yq
        n = reach_ge[yq, abs(dy)]
        s0 = row_start[yq]
        col = (dy + rmax) * nseg
        for i in range(np.uint64(s0), np.uint64(s0 + n)):
            k = np.int64(src_k[i])
            t0 = np.uint64((near_base if k == NEAR_LAYER else 0) + np.int64(src_q[i]) * ncol + col)
            for t in range(t0, t0 + nseg_u):
                length = len_flat[t]
                if length <= 0.0:
                    break           # a band's spans come first, the unused ones are 0
                a = src_x[i] + off_flat[t]
                b = a + length
                if used[k] == 0:
                    clear_layer(diff, k)
                    used[k] = 1
                if a < 0.0 or b > width:
                    si = np.int64(i)     # the helpers' signed signature (one compiled version)
                    add_span(diff, k, a, b, src_v, si)
                    if a < 0.0:
                        add_span(diff, k, -min(b, 0.0), -a, src_v, si)
                    if b > width:
                        add_span(diff, k, 2.0 * width - b, 2.0 * width - max(a, width), src_v, si)
                    continue
                fa_floor = math.floor(a)
                fb_floor = math.floor(b)
                fa = a - fa_floor
                fb = b - fb_floor
                ia0 = int(fa_floor)
                ib0 = int(fb_floor)
                ia1 = ia0 + 1
                ib1 = min(ib0 + 1, width2 - 1)
                wa0 = 1.0 - fa
                wb0 = fb - 1.0
                if nc != 4:
                    si = np.int64(i)
                    splat_span(diff, k, ia0, ia1, ib0, ib1, wa0, fa, wb0, fb, src_v, si)
                    continue
                # splat_span's RGB + coverage case written out: LLVM does not inline the helper
                # (its array arguments travel as structs), and this is the hottest loop of the
                # lens DOF (composite_full on stairs: 65 -> 39 ms on one thread, same values)
                v0 = src_v[i, 0]
                v1 = src_v[i, 1]
                v2 = src_v[i, 2]
                v3 = src_v[i, 3]
                row = k * width2 * 4
                pa = np.uint64(row + ia0 * 4)       # pixel ia0, then ia1 = ia0 + 1 at pa + 4
                pb = np.uint64(row + ib0 * 4)
                pc = np.uint64(row + ib1 * 4)
                diff_flat[pa] += v0 * wa0
                diff_flat[pa + u1] += v1 * wa0
                diff_flat[pa + u2] += v2 * wa0
                diff_flat[pa + u3] += v3 * wa0
                diff_flat[pa + u4] += v0 * fa
                diff_flat[pa + u5] += v1 * fa
                diff_flat[pa + u6] += v2 * fa
                diff_flat[pa + u7] += v3 * fa
                diff_flat[pb] += v0 * wb0
                diff_flat[pb + u1] += v1 * wb0
                diff_flat[pb + u2] += v2 * wb0
                diff_flat[pb + u3] += v3 * wb0
                diff_flat[pc] -= v0 * fb
                diff_flat[pc + u1] -= v1 * fb
                diff_flat[pc + u2] -= v2 * fb
                diff_flat[pc + u3] -= v3 * fb
    # mirrored rows: virtual row -1 - y above the top, 2 nrows - 1 - y below the bottom
    for yq in range(0, min(nrows, rmax - y)):
        spread_source_row(yq, -1 - y - yq, row_start, reach_ge, rmax, src_x, src_k, src_q,
                          src_v, lut_off, lut_len, diff, used)
    for yq in range(max(0, 2 * nrows - 1 - y - rmax), nrows):
        spread_source_row(yq, 2 * nrows - 1 - y - yq, row_start, reach_ge, rmax, src_x, src_k,
                          src_q, src_v, lut_off, lut_len, diff, used)


@kernel
def prefix_row(diff, used, width):
    """In-place running sums along x of every used layer (differences -> coverage)."""
    nk = diff.shape[0]
    nc = diff.shape[2]
    for k in range(nk):
        if used[k] == 0:
            continue
        for x in range(1, width):
            for ch in range(nc):
                diff[k, x, ch] += diff[k, x - 1, ch]


@row_parallel(rows_of(9, 1, weight=0.5))  # rows of out
def spread_level(y0, y1, row_start, reach_ge, rmax, src_x, src_k, src_q, src_v, lut_off, lut_len,
                 out, row_flag):
    """Scatter a coarse level: out (K, h, w, C + 1) float32, zero on entry (rows of a layer
    that gets no span stay so), row_flag (K, h) 1 where non-zero."""
    nk, h, w, nc = out.shape
    diff = np.empty((nk, w + 2, nc))
    used = np.zeros(nk, dtype=np.int8)
    for y in range(y0, y1):
        for k in range(nk):
            used[k] = 0
        spread_row(np.int64(y), h, row_start, reach_ge, rmax, src_x, src_k, src_q, src_v, lut_off, lut_len,
                   diff, used)
        for k in range(nk):
            row_flag[k, y] = used[k]
            if used[k] == 0:
                continue
            for ch in range(nc):        # the running sum along x, written out
                run = 0.0
                for x in range(w):
                    run += diff[k, x, ch]
                    out[k, y, x, ch] = run


@row_parallel(rows_of(2, 1, weight=1 / 8))  # rows of fine
def upsample_add(y0, y1, coarse, coarse_flag, fine, fine_flag):
    """fine += bilinear 2x upsampling of coarse, per layer (K, h, w, C + 1); flags are ORed."""
    nk, hc, wc, nc = coarse.shape
    hf, wf = fine.shape[1], fine.shape[2]
    for y in range(y0, y1):
        v = (y + 0.5) * 0.5 - 0.5
        y0f = math.floor(v)
        fy = v - y0f
        y0 = min(max(int(y0f), 0), hc - 1)
        y1 = min(max(int(y0f) + 1, 0), hc - 1)
        for k in range(nk):
            if coarse_flag[k, y0] == 0 and coarse_flag[k, y1] == 0:
                continue
            fine_flag[k, y] = 1
            for x in range(wf):
                u = (x + 0.5) * 0.5 - 0.5
                x0f = math.floor(u)
                fx = u - x0f
                x0 = min(max(int(x0f), 0), wc - 1)
                x1 = min(max(int(x0f) + 1, 0), wc - 1)
                for ch in range(nc):
                    fine[k, y, x, ch] += ((1.0 - fy) * ((1.0 - fx) * coarse[k, y0, x0, ch]
                                                        + fx * coarse[k, y0, x1, ch])
                                          + fy * ((1.0 - fx) * coarse[k, y1, x0, ch]
                                                  + fx * coarse[k, y1, x1, ch]))


# --------------------------------------------------------------------------------------------
# Full-resolution pass: level-0 scatter, in-focus copy, coarse levels, layer composite
# --------------------------------------------------------------------------------------------

#: The scalars of :func:`composite_full`, built once per frame by ``ssaopost.dof.lens``:
#: ``rq_per_px``, ``nq`` (the quantised radii, :func:`quantise_radius`), ``q_self`` (the
#: largest quantised radius whose disc stays inside its own pixel), ``rmax`` (the span
#: tables' reach), ``nlayers``, ``nlev`` (levels read: 1, or 2 with the cascaded coarse
#: levels in level 1) and ``fill_tau`` (the background coverage of push-pull weight 1).
CompositeConstants = namedtuple("CompositeConstants", [
    "rq_per_px", "nq", "q_self", "rmax", "nlayers", "nlev", "fill_tau"])


def composite_constants(rq_per_px, nq, q_self, rmax, nlayers, nlev, fill_tau) -> CompositeConstants:
    """The :class:`CompositeConstants` of a frame, each field of one type (one compile)."""
    return CompositeConstants(float(rq_per_px), int(nq), int(q_self), int(rmax), int(nlayers),
                              int(nlev), float(fill_tau))


# The stages of one row of composite_full (inlined by numba: one kernel body, as before).

@inline_kernel
def _add_own_pixels(y, color, coc, far_edges, q_map, cst, acc, used):
    """Own-pixel discs of row y, added directly to their layer's cell: an in-focus pixel
    (|c| < 0.5) in the focus layer, a defocused one whose quantised radius is at most
    ``q_self`` (its disc lies inside its own pixel) in its depth layer."""
    nchan = acc.shape[2] - 1
    for x in range(coc.shape[1]):
        c = coc[y, x]
        a = abs(c)
        if a < 0.5:
            k = np.int64(FOCUS_LAYER)
        elif level0_radius(a, cst.rq_per_px, cst.nq, q_map) <= cst.q_self:
            k = np.int64(layer_of(c, far_edges))
        else:
            continue
        if used[k] == 0:
            clear_layer(acc, k)
            used[k] = 1
        for ch in range(nchan):
            acc[k, x, ch] += color[y, x, ch]
        acc[k, x, nchan] += 1.0


@inline_kernel
def _add_coarse_levels(y, w, levels, cst, acc, used, tmp, fxs, x0s, x1s):
    """Row y of each coarse level (1 .. nlev - 1) upsampled bilinearly into its layers: the
    two level rows blended into tmp, then along x (fxs, x0s, x1s: the column taps)."""
    up_data, up_off, up_h, up_w, up_flag, up_flag_off = levels
    nc = acc.shape[2]
    for lev in range(1, cst.nlev):
        s = 1 << lev
        hl = up_h[lev]
        wl = up_w[lev]
        v = (y + 0.5) / s - 0.5
        y0f = math.floor(v)
        fy = v - y0f
        y0 = min(max(int(y0f), 0), hl - 1)
        y1 = min(max(int(y0f) + 1, 0), hl - 1)
        for x in range(w):
            u = (x + 0.5) / s - 0.5
            x0f = math.floor(u)
            fxs[x] = u - x0f
            x0s[x] = min(max(int(x0f), 0), wl - 1)
            x1s[x] = min(max(int(x0f) + 1, 0), wl - 1)
        for k in range(cst.nlayers):
            fo = up_flag_off[lev] + k * hl
            if up_flag[fo + y0] == 0 and up_flag[fo + y1] == 0:
                continue
            if used[k] == 0:
                clear_layer(acc, k)
                used[k] = 1
            base0 = up_off[lev] + (k * hl + y0) * wl * nc
            base1 = up_off[lev] + (k * hl + y1) * wl * nc
            for j in range(wl * nc):
                tmp[j] = (1.0 - fy) * up_data[base0 + j] + fy * up_data[base1 + j]
            for x in range(w):
                fx = fxs[x]
                o0 = x0s[x] * nc
                o1 = x1s[x] * nc
                for ch in range(nc):
                    acc[k, x, ch] += tmp[o0 + ch] + fx * (tmp[o1 + ch] - tmp[o0 + ch])


@inline_kernel
def _composite_row(y, w, acc, used, cst, out):
    """Row y's layers composited: the near field (one additive layer, coverage capped at 1)
    premultiplied with its transmittance, and the background (in-focus then far layers, front
    to back, over operator) normalised by its coverage times its push-pull weight
    min(1, coverage / fill_tau)."""
    out_near, out_tn, out_bgp, out_bgw = out
    nchan = out_near.shape[2]
    fill_tau = cst.fill_tau
    for x in range(w):
        # near field: one additive layer, coverage capped at 1
        a = acc[NEAR_LAYER, x, nchan] if used[NEAR_LAYER] else 0.0
        if a > 1.0:
            sc = 1.0 / a
            a = 1.0
        elif a > 0.0:
            sc = 1.0
        else:
            sc = 0.0
            a = 0.0
        for ch in range(nchan):
            out_near[y, x, ch] = acc[NEAR_LAYER, x, ch] * sc if sc != 0.0 else 0.0
        out_tn[y, x] = 1.0 - a
        # background: in-focus then far layers, front to back (nchan is 3 or 4: the sums
        # stay in registers)
        trans = 1.0
        p0 = p1 = p2 = p3 = 0.0
        for k in range(FOCUS_LAYER, cst.nlayers):
            if used[k] == 0:
                continue
            ak = acc[k, x, nchan]
            if ak <= 1e-12:
                continue
            if ak < 1.0:            # the layer's coverage as is: its sums unscaled
                sk = trans
                trans *= 1.0 - ak
            else:                   # coverage capped at 1: the layer hides what is behind
                sk = trans / ak
                trans = 0.0
            p0 += acc[k, x, 0] * sk
            p1 += acc[k, x, 1] * sk
            p2 += acc[k, x, 2] * sk
            if nchan == 4:
                p3 += acc[k, x, 3] * sk
            if trans <= 0.0:
                break
        cov = 1.0 - trans
        if cov > 1e-9:
            # weight min(1, cov / fill_tau); the colour is normalised by cov, times it
            if cov < fill_tau:
                wgt = cov / fill_tau
                sc = 1.0 / fill_tau
            else:
                wgt = 1.0
                sc = 1.0 / cov
            out_bgw[y, x] = wgt
        else:
            sc = 0.0
            out_bgw[y, x] = 0.0
        out_bgp[y, x, 0] = p0 * sc
        out_bgp[y, x, 1] = p1 * sc
        out_bgp[y, x, 2] = p2 * sc
        if nchan == 4:
            out_bgp[y, x, 3] = p3 * sc


@row_parallel(rows_of(1, 0, weight=64))  # rows of coc
def composite_full(y0, y1, color, coc, far_edges, q_map, sources, luts, levels, cst, out):
    """Per row: layers = level-0 spans + own-pixel discs + upsampled coarse levels; composite.

    sources: (row_start, reach_ge, src_x, src_k, src_q, src_v), the level-0 sources sorted by
    row and reach; luts: (lut_off, lut_len), the span tables; levels: (up_data, up_off, up_h,
    up_w, up_flag, up_flag_off), the scattered coarse levels and their row flags; cst: the
    frame's :class:`CompositeConstants`; out: (near, tn, bgp, bgw).

    Own-pixel discs (:func:`_add_own_pixels`) are added directly instead of as a span, since
    their one span would put all of the disc in its own pixel (half the defocused pixels of
    grazing_floor: filling its source list then took 2.48 -> 1.14 ms, one thread).

    Writes the near field premultiplied (near) and its transmittance (tn), and the
    background (in-focus and far layers, over operator) normalised by its coverage, times
    its push-pull weight min(1, coverage / fill_tau) (bgp, bgw): :func:`_composite_row`.
    """
    h, w = coc.shape
    row_start, reach_ge, src_x, src_k, src_q, src_v = sources
    lut_off, lut_len = luts
    nlayers = cst.nlayers
    nc = out[0].shape[2] + 1
    acc = np.empty((nlayers, w + 2, nc))      # row buffers, reused (a layer is cleared on
    used = np.zeros(nlayers, dtype=np.int8)   # its first use in each row)
    tmp = np.empty((levels[3].max() + 2) * nc)    # level 1's row (its margin included)
    fxs = np.empty(w)
    x0s = np.empty(w, dtype=np.int64)
    x1s = np.empty(w, dtype=np.int64)
    for y in range(y0, y1):
        for k in range(nlayers):
            used[k] = 0
        # 1. the level-0 spans of every source reaching this row, as coverage
        spread_row(np.int64(y), h, row_start, reach_ge, cst.rmax, src_x, src_k, src_q, src_v,
                   lut_off, lut_len, acc, used)
        prefix_row(acc, used, w)
        # 2. the own-pixel discs, 3. the coarse levels, 4. the layers composited
        _add_own_pixels(y, color, coc, far_edges, q_map, cst, acc, used)
        _add_coarse_levels(y, w, levels, cst, acc, used, tmp, fxs, x0s, x1s)
        _composite_row(y, w, acc, used, cst, out)


# --------------------------------------------------------------------------------------------
# Push-pull hole filling of the background and the final composite
# --------------------------------------------------------------------------------------------

@row_parallel(rows_of(3, 0, weight=2))  # rows of w1
def pull_level(y0, y1, p0, w0, p1, w1):
    """One push-pull level down: 2x2 sums of (premultiplied, weight), renormalised to weight
    <= 1; 3 or 4 channels, summed in registers in float64. A tap beyond the last row or column
    is multiplied by 0, and a zero-weight pixel adds its zero colour, without a branch (all
    levels of grazing_floor 1.34 -> 0.44 ms on one thread against a loop over the channels
    that skipped zero weights)."""
    hf, wf, nchan = p0.shape
    wc = w1.shape[1]
    four = nchan == 4
    for yc in range(y0, y1):
        ya = 2 * yc
        yb = min(ya + 1, hf - 1)
        my = 1.0 if ya + 1 < hf else 0.0
        for xc in range(wc):
            xa = 2 * xc
            xb = min(xa + 1, wf - 1)
            mx = 1.0 if xa + 1 < wf else 0.0
            mxy = mx * my
            ws = np.float64(w0[ya, xa]) + mx * w0[ya, xb] + my * w0[yb, xa] + mxy * w0[yb, xb]
            s0 = np.float64(p0[ya, xa, 0]) + mx * p0[ya, xb, 0] + my * p0[yb, xa, 0] \
                + mxy * p0[yb, xb, 0]
            s1 = np.float64(p0[ya, xa, 1]) + mx * p0[ya, xb, 1] + my * p0[yb, xa, 1] \
                + mxy * p0[yb, xb, 1]
            s2 = np.float64(p0[ya, xa, 2]) + mx * p0[ya, xb, 2] + my * p0[yb, xa, 2] \
                + mxy * p0[yb, xb, 2]
            s3 = 0.0
            if four:
                s3 = np.float64(p0[ya, xa, 3]) + mx * p0[ya, xb, 3] + my * p0[yb, xa, 3] \
                    + mxy * p0[yb, xb, 3]
            if ws > 1.0:
                sc = 1.0 / ws
                s0 *= sc
                s1 *= sc
                s2 *= sc
                s3 *= sc
                ws = 1.0
            p1[yc, xc, 0] = s0
            p1[yc, xc, 1] = s1
            p1[yc, xc, 2] = s2
            if four:
                p1[yc, xc, 3] = s3
            w1[yc, xc] = ws


@kernel
def half_taps(i, n):
    """The two taps (clamped indices) and the weight of the second along one axis, for the
    bilinear lookup of a half-resolution axis of n samples at full-resolution index i."""
    v = (i + 0.5) * 0.5 - 0.5
    v0f = math.floor(v)
    i0 = min(max(int(v0f), 0), n - 1)
    i1 = min(max(int(v0f) + 1, 0), n - 1)
    return i0, i1, v - v0f


@kernel
def bilerp(v00, v01, v10, v11, fx, fy):
    """Bilinear mix of four samples (rows 0/1, columns 0/1) at fractions fx, fy."""
    return (1.0 - fy) * ((1.0 - fx) * v00 + fx * v01) + fy * ((1.0 - fx) * v10 + fx * v11)


@row_parallel(rows_of(0, 0, weight=0.5))  # rows of p
def push_level(y0, y1, p, wt, filled_coarse, out):
    """One push-pull level up: out = p + (1 - wt) * bilinear(filled_coarse); ``out`` may be
    ``p`` (each pixel reads only its own)."""
    h, w, nchan = p.shape
    hc, wc = filled_coarse.shape[0], filled_coarse.shape[1]
    for y in range(y0, y1):
        for x in range(w):
            rest = 1.0 - wt[y, x]
            if rest > 0.0:
                # the bilinear lookup written out once for all channels (a helper taking the
                # array is not inlined by LLVM, and was called per channel)
                ya, yb, fy = half_taps(y, hc)
                xa, xb, fx = half_taps(x, wc)
                for ch in range(nchan):
                    f = bilerp(filled_coarse[ya, xa, ch], filled_coarse[ya, xb, ch],
                               filled_coarse[yb, xa, ch], filled_coarse[yb, xb, ch], fx, fy)
                    out[y, x, ch] = p[y, x, ch] + rest * f
            else:
                for ch in range(nchan):
                    out[y, x, ch] = p[y, x, ch]


@row_parallel(rows_of(0, 0))  # rows of near
def final_composite(y0, y1, near, tn, bgp, bgw, filled_half, has_background, const_alpha, out):
    """out = near + T_near * background, the background push-pull filled where bgw < 1.

    Without any background the near field is normalised by its coverage instead. Channels of
    ``out`` beyond those of ``near`` (a constant alpha left out of the scatter) get const_alpha.
    With a background the 3 or 4 channels are written out in registers (grazing_floor 1.58 ->
    1.31 ms on one thread against a loop over the channels).
    """
    h, w, nchan = near.shape
    nout = out.shape[2]
    hc, wc = filled_half.shape[0], filled_half.shape[1]
    four = nchan == 4
    for y in range(y0, y1):
        if not has_background:
            for x in range(w):
                cov = 1.0 - tn[y, x]
                sc = 1.0 / cov if cov > 1e-9 else 0.0
                for ch in range(nchan):
                    out[y, x, ch] = near[y, x, ch] * sc
                for ch in range(nchan, nout):
                    out[y, x, ch] = const_alpha
            continue
        ya, yb, fy = half_taps(np.int64(y), hc)
        for x in range(w):
            t = tn[y, x]
            rest = 1.0 - bgw[y, x]
            b0 = bgp[y, x, 0]
            b1 = bgp[y, x, 1]
            b2 = bgp[y, x, 2]
            b3 = bgp[y, x, 3] if four else 0.0
            if rest > 0.0:
                xa, xb, fx = half_taps(x, wc)
                b0 += rest * bilerp(filled_half[ya, xa, 0], filled_half[ya, xb, 0],
                                    filled_half[yb, xa, 0], filled_half[yb, xb, 0], fx, fy)
                b1 += rest * bilerp(filled_half[ya, xa, 1], filled_half[ya, xb, 1],
                                    filled_half[yb, xa, 1], filled_half[yb, xb, 1], fx, fy)
                b2 += rest * bilerp(filled_half[ya, xa, 2], filled_half[ya, xb, 2],
                                    filled_half[yb, xa, 2], filled_half[yb, xb, 2], fx, fy)
                if four:
                    b3 += rest * bilerp(filled_half[ya, xa, 3], filled_half[ya, xb, 3],
                                        filled_half[yb, xa, 3], filled_half[yb, xb, 3], fx, fy)
            out[y, x, 0] = near[y, x, 0] + t * b0
            out[y, x, 1] = near[y, x, 1] + t * b1
            out[y, x, 2] = near[y, x, 2] + t * b2
            if four:
                out[y, x, 3] = near[y, x, 3] + t * b3
            elif nout == 4:
                out[y, x, 3] = const_alpha


#: Two neighbours lie across a depth discontinuity when their signed CoCs differ by more than
#: max(EDGE_JUMP_MIN_PX, EDGE_JUMP_FRACTION * the larger |CoC|); a smooth depth ramp changes
#: the CoC far less from one pixel to the next.
EDGE_JUMP_MIN_PX = 1.0
EDGE_JUMP_FRACTION = 0.5
#: A pixel before a near object takes the near object's CoC when its colour is at least this
#: share of the way from the background's colour to the near object's (see
#: :func:`dilate_foreground`).
EDGE_NEAR_SHARE = 0.25


@inline_kernel
def across_jump(c_back, c_front):
    """Whether c_front lies in front of c_back across a depth discontinuity."""
    return c_back - c_front > max(EDGE_JUMP_MIN_PX,
                                  EDGE_JUMP_FRACTION * max(abs(c_back), abs(c_front)))


@row_parallel(rows_of(1, 0, weight=0.5))  # rows of coc
def dilate_foreground(y0, y1, color, coc, sky, out, row_stats):
    """The signed CoC with the foreground grown by one pixel over the anti-aliased pixels
    beside its silhouettes, where that is known to help.

    A renderer's depth is one sample at the pixel centre, its colour the average over the
    pixel: the pixel beside a silhouette holds part of the foreground under the background's
    depth. Such a pixel may take the CoC of its nearest neighbour in front across the jump
    (the smallest signed CoC; its opposite neighbour, across the same jump, stands for the
    background):

    * beside the empty background of a transparent film (RGBA, the opposite neighbour all
      zero, the pixel's alpha under 1) its whole content is foreground, which the
      background's CoC would blur away (an object's anti-aliased rim and alpha: refscene
      cg_element 41.5 -> 45.5 dB, alpha 35.2 -> 41.0 dB);
    * beside the sky (``sky`` (H, W) uint8 1 where the depth is +inf, or (0, 0): none; the
      pixel and its opposite neighbour sky): the sky's part of the pixel is smooth under its
      blur, its foreground part would be blurred away (a sharp sphere against a blurred sky:
      refscene sphere_plane 37.1 -> 37.7 dB, cg_element +0.4, stairs +0.1);
    * before a near object (the pixel in focus or behind, the neighbour in the near field),
      when its colour is at least EDGE_NEAR_SHARE of the way from the background's colour to
      the near object's: kept sharp, that part is a ghost outline of a blurred pole or wire
      (generated scene poles 31.3 -> 31.9 dB, organic +0.2, cg_element +0.3; fence -0.1).

    Beside a sharper foreground over an opaque blurred background the pixel keeps its CoC:
    the same move (for pixels mostly of the foreground's colour) lost 0.05-0.25 dB on four of
    the eight opaque refscenes (it keeps the background's part sharp and hides the
    background's blur there). row_stats (H, 2): per row, the largest |c| and the largest c
    of ``out``.
    """
    h, w = coc.shape
    nch = color.shape[2]
    has_sky = sky.shape[0] != 0
    vmin = np.empty(w + 2, dtype=np.float32)      # column minima of rows y - 1 .. y + 1
    for y in range(y0, y1):
        amax = 0.0
        cmax = -np.inf
        ya = max(y - 1, 0)
        yb = min(y + 1, h - 1)
        for x in range(w):
            vmin[x + 1] = min(coc[ya, x], coc[y, x], coc[yb, x])
        vmin[0] = vmin[1]
        vmin[w + 1] = vmin[w]
        for x in range(w):
            c = coc[y, x]
            # the nearest neighbour (smallest signed CoC): c - cn minus the jump threshold
            # only grows as cn falls, so if it is not across a jump, none is; an opaque pixel
            # adopts only a near-field neighbour's CoC (a cheap test first: most pixels)
            m = min(vmin[x], vmin[x + 1], vmin[x + 2])
            if not ((m <= -0.5 or (nch == 4 and color[y, x, 3] < 1.0)
                     or (has_sky and sky[y, x] != 0)) and across_jump(c, m)):
                out[y, x] = c
                amax = max(amax, abs(c))
                cmax = max(cmax, c)
                continue
            best = c
            by = 0
            bx = 0
            for dy in range(-1, 2):
                yy = y + dy
                if yy < 0 or yy >= h:
                    continue
                for dx in range(-1, 2):
                    xx = x + dx
                    if xx < 0 or xx >= w:
                        continue
                    cn = coc[yy, xx]
                    if cn < best:
                        best = cn
                        by = dy
                        bx = dx
            adopt = False
            if best != c and across_jump(c, best):
                yo = y - by
                xo = x - bx
                if yo >= 0 and yo < h and xo >= 0 and xo < w and across_jump(coc[yo, xo], best):
                    if nch == 4 and color[y, x, 3] < 1.0 and color[yo, xo, 0] == 0.0 \
                            and color[yo, xo, 1] == 0.0 and color[yo, xo, 2] == 0.0 \
                            and color[yo, xo, 3] == 0.0:
                        adopt = True            # beside an empty background: all foreground
                    elif has_sky and sky[y, x] != 0 and sky[yo, xo] != 0:
                        adopt = True            # beside the sky: smooth under its blur
                    elif best <= -0.5 and c > -0.5:
                        # before a near object: the pixel's share of it, its colour projected
                        # on the line from the background's colour (the opposite neighbour's)
                        # to the near object's
                        num = 0.0
                        den = 0.0
                        for ch in range(nch):
                            b = color[yo, xo, ch]
                            fb = color[y + by, x + bx, ch] - b
                            num += (color[y, x, ch] - b) * fb
                            den += fb * fb
                        adopt = den > 1e-12 and num >= EDGE_NEAR_SHARE * den
            if not adopt:
                best = c
            out[y, x] = best
            amax = max(amax, abs(best))
            cmax = max(cmax, best)
        row_stats[y, 0] = amax
        row_stats[y, 1] = cmax


@row_parallel(rows_of(0, 0))  # rows of color
def scan_inputs(y0, y1, color, coc, stats):
    """Per row: max |c|, max c, alpha min, alpha max (last channel), non-finite colour count.

    stats (H, 5) float64.
    """
    h, w, nchan = color.shape
    for y in range(y0, y1):
        amax = 0.0
        cmax = -np.inf
        lo = np.inf
        hi = -np.inf
        bad = 0
        for x in range(w):
            c = coc[y, x]
            amax = max(amax, abs(c))
            cmax = max(cmax, c)
            a = color[y, x, nchan - 1]
            lo = min(lo, a)
            hi = max(hi, a)
            # written out for 3 and 4 channels (a runtime-length inner loop is not unrolled)
            v0 = color[y, x, 0]
            v1 = color[y, x, 1]
            v2 = color[y, x, 2]
            bad += (not (v0 > -np.inf and v0 < np.inf)) + (not (v1 > -np.inf and v1 < np.inf)) \
                + (not (v2 > -np.inf and v2 < np.inf))
            if nchan == 4:
                bad += not (a > -np.inf and a < np.inf)
        stats[y, 0] = amax
        stats[y, 1] = cmax
        stats[y, 2] = lo
        stats[y, 3] = hi
        stats[y, 4] = bad
