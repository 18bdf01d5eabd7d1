"""The paper's gather DOF: each pixel averages a square window whose half size follows its own
circle of confusion (section 2.2), with the colour-bleed fix of section 4.2.4.

Colour-bleed fix, as the paper does it: a sample that must not contribute is replaced by the
sample on the opposite side of the current pixel, so the blur keeps its width right up to the
edge of an in-focus object. The paper's test is a fixed depth threshold; we use the equivalent
test in CoC terms (a sample nearer than the centre whose own blur disc does not reach the centre
cannot be seen there). The paper's unsolved artefact 4.2.5 remains by design: a blurred
foreground does not spread over a sharp background, because sharp pixels gather nothing.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import row_parallel, rows_of


@row_parallel(rows_of(0, 0, weight=64))  # rows of color
def gather_dof(y0, y1, color, depth_view, coc_px, stride, out):
    """color (H, W, C) float32; depth_view (H, W) float32 (+inf sky); coc_px (H, W) float32
    signed diameter in pixels; stride: take every stride-th offset of the square (1 = all, the
    paper; larger is the cheaper quality level used by the benchmark); out (H, W, C) float32."""
    h, w, nc = color.shape
    for yp in range(y0, y1):
        y = np.int64(yp)
        acc = np.empty(nc, np.float64)  # float64 sums, one buffer per row
        for x in range(w):
            c0 = abs(coc_px[y, x])
            half = int(math.floor(c0 * 0.5 + 0.5))
            if half < 1:
                for c in range(nc):
                    out[y, x, c] = color[y, x, c]
                continue
            z0 = depth_view[y, x]
            for c in range(nc):
                acc[c] = 0.0
            count = 0.0
            k = half // stride
            for ky in range(-k, k + 1):
                dy = ky * stride
                for kx in range(-k, k + 1):
                    dx = kx * stride
                    dist = math.sqrt(dx * dx + dy * dy)
                    ox = dx
                    oy = dy
                    sx = min(max(x + ox, 0), w - 1)
                    sy = min(max(y + oy, 0), h - 1)
                    if depth_view[sy, sx] < z0 and abs(coc_px[sy, sx]) * 0.5 < dist:
                        # bleed fix: take the mirrored sample instead
                        ox = -dx
                        oy = -dy
                        sx = min(max(x + ox, 0), w - 1)
                        sy = min(max(y + oy, 0), h - 1)
                        if depth_view[sy, sx] < z0 and abs(coc_px[sy, sx]) * 0.5 < dist:
                            sx = min(max(x, 0), w - 1)
                            sy = min(max(y, 0), h - 1)
                    for c in range(nc):
                        acc[c] += color[sy, sx, c]
                    count += 1.0
            inv = 1.0 / count
            for c in range(nc):
                out[y, x, c] = acc[c] * inv
