"""Generic image passes: frame-sized copies that would otherwise run single-threaded in numpy."""

from __future__ import annotations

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
