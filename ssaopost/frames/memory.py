"""A process-wide allocator setting for frame-sized buffers (``ssaopost batch`` applies it).

glibc's malloc maps every block above its mmap threshold afresh and unmaps it on free; the
threshold cannot be raised above 32 MiB, and a 4K frame's planes and layers are 30-330 MB. So
every 4K frame faulted in (and had the kernel zero) gigabytes of new pages, and those faults
serialise across threads. Serving large blocks from the heap instead, and keeping freed heap
memory, lets the next frame reuse the same pages. It pays off from the second frame of a
process on, and costs on the first (the heap grows in small pages where fresh mappings get
huge ones), so the batch command, its worker processes and ``bench --perf`` (whose per-frame
figures are batch frames) turn it on and ``apply`` does not. Measured
(4K frames, fresh processes, two runs each): first frame 4.1-4.8 s with mappings, 5.1-6.0 s
with the heap; the next frames 4.3-5.4 s against 3.5-4.8 s (system time 0.9-1.6 s against
0.1-0.3 s). Peak resident memory grows with it, as freed blocks stay with the process: 1.05 ->
1.15 GiB at 4K, 3.57 -> 3.98 GiB for one 8K frame (``/proc/self/status`` sampled every 20 ms).
"""

from __future__ import annotations

import ctypes
import sys

# mallopt parameters (glibc malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
#: Heap memory above this many free bytes at the top would be returned to the system: the
#: largest value mallopt takes, i.e. keep it.
_KEEP_FREED_BYTES = 2**31 - 1


def reuse_large_blocks() -> bool:
    """Make glibc's malloc serve large blocks from its heap and keep freed memory (see the
    module's docstring). Affects the whole process; returns whether it applied (Linux with
    glibc; elsewhere nothing changes)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version          # glibc only (musl has a mallopt that does nothing)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return mallopt(_M_MMAP_MAX, 0) == 1 and mallopt(_M_TRIM_THRESHOLD, _KEEP_FREED_BYTES) == 1
