"""A compute-bound loop for ``bench --perf``: how much a second core gives on this machine at
the moment (a VM's second vCPU may be shared with another guest), measured beside the frames."""

from __future__ import annotations

import math

from ._jit import row_parallel, rows_of


@row_parallel(rows_of(0, 0, weight=1e6))  # rows of out (each a long serial loop)
def spin_rows(y0, y1, out, n_iter):
    """out[y] = a recurrence of n_iter sines (no memory traffic: the cores alone)."""
    for y in range(y0, y1):
        x = 0.0
        for k in range(n_iter):
            x = x * 0.999999 + math.sin(k * 1e-3 + y)
        out[y] = x
