"""Generic image passes: frame-sized copies that would otherwise run single-threaded in numpy."""

from __future__ import annotations

import numpy as np

from ._jit import row_parallel, rows_of


@row_parallel(rows_of(0, 0))  # rows of src
def take_channels(y0, y1, src, index, out):
    """out[y, x, k] = src[y, x, index[k]] for the rows y0..y1 (a gather of the channel axis)."""
    w = src.shape[1]
    nk = index.shape[0]
    for y in range(y0, y1):
        for x in range(w):
            for k in range(nk):
                out[y, x, k] = src[y, x, index[k]]


@row_parallel(rows_of(0, 0))  # rows of dst
def put_channels(y0, y1, dst, index, src):
    """dst[y, x, index[k]] = src[y, x, k] for the rows y0..y1 (a scatter into the channel
    axis: the composite written back into the part's interleaved pixels)."""
    w = dst.shape[1]
    nk = index.shape[0]
    for y in range(y0, y1):
        for x in range(w):
            for k in range(nk):
                dst[y, x, index[k]] = src[y, x, k]


@row_parallel(rows_of(0, 0))  # rows of arr
def zero_nonfinite(y0, y1, arr, bad_per_row):
    """In place: NaN and infinite values of (H, W, C) ``arr`` become 0; bad_per_row[y] = the
    number of pixels of row y that had one."""
    w = arr.shape[1]
    nc = arr.shape[2]
    inf = np.inf
    for y in range(y0, y1):
        n = 0
        for x in range(w):
            bad = False
            for c in range(nc):
                if not (abs(arr[y, x, c]) < inf):   # NaN compares false too
                    arr[y, x, c] = 0.0
                    bad = True
            if bad:
                n += 1
        bad_per_row[y] = n


@row_parallel(rows_of(0, 0))  # rows of raw
def planar_depth(y0, y1, raw, sky_depth, out, row_min):
    """out = raw where it is a real depth (finite, > 0, < sky_depth), else +inf (sky);
    row_min[y] = the row's nearest real depth (+inf: none)."""
    w = raw.shape[1]
    inf = np.inf
    for y in range(y0, y1):
        m = inf
        for x in range(w):
            z = raw[y, x]
            if z > 0.0 and z < sky_depth and z < inf:
                out[y, x] = z
                if z < m:
                    m = z
            else:
                out[y, x] = inf
        row_min[y] = m


@row_parallel(rows_of(0, 0))  # rows of depth
def signed_coc(y0, y1, depth, gain, inv_focus, max_coc, out):
    """out = clamp(gain * (inv_focus - 1/Z), -max_coc, max_coc) in float64, stored float32;
    Z <= 0 or NaN count as infinitely far (1/Z = inf: the near limit, as the numpy form)."""
    w = depth.shape[1]
    inf = np.inf
    for y in range(y0, y1):
        for x in range(w):
            z = np.float64(depth[y, x])
            inv_z = 1.0 / z if z > 0.0 else inf
            c = gain * (inv_focus - inv_z)
            if c != c:          # NaN
                c = 0.0
            if c > max_coc:
                c = max_coc
            elif c < -max_coc:
                c = -max_coc
            out[y, x] = c


@row_parallel(rows_of(0, 0))  # rows of ao
def finish_ao(y0, y1, ao, depth):
    """In place: NaN -> 1, clamp to [0, 1], 1 where the depth is not finite (sky)."""
    w = ao.shape[1]
    inf = np.inf
    for y in range(y0, y1):
        for x in range(w):
            v = ao[y, x]
            if not (abs(depth[y, x]) < inf) or v != v:
                ao[y, x] = 1.0
            elif v < 0.0:
                ao[y, x] = 0.0
            elif v > 1.0:
                ao[y, x] = 1.0


@row_parallel(rows_of(0, 0))  # rows of color
def multiply_ao(y0, y1, color, ao, strength, power):
    """In place: colour channels 0..2 times 1 - strength (1 - ao^power)."""
    w = color.shape[1]
    linear = power == 1.0
    for y in range(y0, y1):
        for x in range(w):
            a = np.float32(ao[y, x])
            if a == np.float32(1.0):
                continue            # unoccluded (and sky): the factor is exactly 1
            if not linear:
                a = a ** np.float32(power)
            f = np.float32(1.0) - np.float32(strength) * (np.float32(1.0) - a)
            for c in range(3):
                color[y, x, c] *= f

