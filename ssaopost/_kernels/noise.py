"""Deterministic per-pixel noise: a value depends only on (x, y, index, seed).

Output therefore never depends on the thread count or on the order rows are processed.
"""

from __future__ import annotations

from ._jit import kernel

_MASK32 = 0xFFFFFFFF
_INV_2_32 = 1.0 / 4294967296.0


@kernel
def hash_u32(v):
    """A 32-bit integer mixer (lowbias32 by Chris Wellons); ``v`` is an int64 holding 32 bits."""
    v &= _MASK32
    v ^= v >> 16
    v = (v * 0x7FEB352D) & _MASK32
    v ^= v >> 15
    v = (v * 0x846CA68B) & _MASK32
    v ^= v >> 16
    return v


@kernel
def pixel_random(x, y, index, seed):
    """Uniform float64 in [0, 1) from pixel coordinates, a stream index and a seed."""
    h = hash_u32(x + hash_u32(y + hash_u32(index + hash_u32(seed))))
    return h * _INV_2_32


@kernel
def interleaved_gradient(x, y):
    """Jimenez' interleaved gradient noise in [0, 1): low-discrepancy across neighbouring pixels."""
    v = 52.9829189 * ((0.06711056 * x + 0.00583715 * y) % 1.0)
    return v % 1.0
