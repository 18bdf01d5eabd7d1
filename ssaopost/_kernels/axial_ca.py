"""Axial chromatic aberration (``ssaopost.dof.axial_ca``): the half-resolution pass helpers."""

from __future__ import annotations

import math

from ._jit import row_parallel, rows_of


@row_parallel(rows_of(0, 0, weight=0.5))  # rows of out
def downsample_half(y0, y1, out, color, coc, depth, out_coc, out_depth):
    """2x2 box means of the first C colour channels (H, W, >= C) and of the CoC into out (h, w,
    C) and out_coc (h, w) (the CoC halved: half-resolution pixels), with the edge pixel
    repeated where H or W is odd, non-finite colour values as 0 (as the lens DOF takes them);
    out_depth gets the blocks' largest depth (+inf where a block shows sky)."""
    h, w = out_coc.shape
    hh, ww = coc.shape
    nch = out.shape[2]
    inf = math.inf
    for y in range(y0, y1):
        ya = min(2 * y, hh - 1)
        yb = min(2 * y + 1, hh - 1)
        for x in range(w):
            xa = min(2 * x, ww - 1)
            xb = min(2 * x + 1, ww - 1)
            for ch in range(nch):
                acc = 0.0
                for v in (color[ya, xa, ch], color[ya, xb, ch], color[yb, xa, ch],
                          color[yb, xb, ch]):
                    if abs(v) < inf:
                        acc += v
                out[y, x, ch] = 0.25 * acc
            out_coc[y, x] = 0.125 * (coc[ya, xa] + coc[ya, xb] + coc[yb, xa] + coc[yb, xb])
            out_depth[y, x] = max(max(depth[ya, xa], depth[ya, xb]),
                                  max(depth[yb, xa], depth[yb, xb]))


@row_parallel(rows_of(0, 0, weight=0.25))  # rows of out
def add_half_difference(y0, y1, out, diff, ch_a, scale_a, ch_b, scale_b):
    """out[..., ch_a] += scale_a * d[..., ch_a] and the same for ch_b, where d is the
    half-resolution ``diff`` bilinearly upsampled (pixel centres aligned, edges clamped)."""
    ww = out.shape[1]
    h, w = diff.shape[0], diff.shape[1]
    for y in range(y0, y1):
        v = (y + 0.5) * 0.5 - 0.5
        fy0 = math.floor(v)
        fy = v - fy0
        ya = min(max(int(fy0), 0), h - 1)
        yb = min(max(int(fy0) + 1, 0), h - 1)
        for x in range(ww):
            # x = 2 j + 1 lies at j + 1/4, x = 2 j + 2 at j + 3/4 (u = x / 2 - 1/4)
            j = (x - 1) >> 1
            fx = 0.25 if (x & 1) == 1 else 0.75
            xa = min(max(j, 0), w - 1)
            xb = min(max(j + 1, 0), w - 1)
            ra = (1.0 - fx) * diff[ya, xa, ch_a] + fx * diff[ya, xb, ch_a]
            rb = (1.0 - fx) * diff[yb, xa, ch_a] + fx * diff[yb, xb, ch_a]
            out[y, x, ch_a] += scale_a * ((1.0 - fy) * ra + fy * rb)
            ba = (1.0 - fx) * diff[ya, xa, ch_b] + fx * diff[ya, xb, ch_b]
            bb = (1.0 - fx) * diff[yb, xa, ch_b] + fx * diff[yb, xb, ch_b]
            out[y, x, ch_b] += scale_b * ((1.0 - fy) * ba + fy * bb)
