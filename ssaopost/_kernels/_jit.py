"""One numba configuration shared by every kernel.

FASTMATH deliberately omits ``nnan`` and ``ninf``: EXR depth holds +inf (or huge sentinels) for
sky, and the kernels test for it with ``x < inf`` comparisons that those flags would let LLVM
fold away. ``error_model='numpy'`` makes a division by zero give inf/NaN instead of raising, so
kernels need no Python-level exception machinery in their inner loops.
"""

from __future__ import annotations

import contextlib

import numba

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

_COMMON = dict(cache=True, fastmath=set(FASTMATH), error_model="numpy", nogil=True)


def kernel(fn):
    """Serial kernel (helpers inlined into parallel kernels, or small passes)."""
    return numba.njit(**_COMMON)(fn)


def parallel_kernel(fn):
    """Kernel whose outer ``prange`` loop runs over image rows."""
    return numba.njit(parallel=True, **_COMMON)(fn)


prange = numba.prange


def get_num_threads() -> int:
    return numba.get_num_threads()


@contextlib.contextmanager
def threads(n: int | None):
    """Run the enclosed kernels on ``n`` threads (None: leave as is); always restores."""
    if n is None:
        yield
        return
    previous = numba.get_num_threads()
    numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
    try:
        yield
    finally:
        numba.set_num_threads(previous)


def threading_info() -> dict:
    """numba's thread count and threading layer (for bug reports)."""
    try:
        layer = numba.threading_layer()
    except ValueError:  # no parallel kernel has run yet in this process
        layer = "not yet initialised"
    return {"numba threads": numba.get_num_threads(), "numba threading layer": layer}
