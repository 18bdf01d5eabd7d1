"""Depth of field method 'gather': the paper's square CoC gather (section 2.2).

The kernel is :func:`ssaopost._kernels.gather.gather_dof`.
"""

from __future__ import annotations

import numpy as np

from .._kernels.gather import gather_dof


def apply_gather_dof(color: np.ndarray, depth_view: np.ndarray, coc: np.ndarray, *,
                     stride: int = 1) -> np.ndarray:
    """The paper's gather DOF (see :mod:`ssaopost._kernels.gather`). ``stride`` > 1 samples
    every stride-th offset of the square window (a cheaper, noisier quality level)."""
    if not (isinstance(stride, int) and stride >= 1):
        raise ValueError(f"bug: stride must be a positive integer, got {stride!r}")
    color = np.ascontiguousarray(color, dtype=np.float32)
    out = np.empty_like(color)
    gather_dof(color, np.ascontiguousarray(depth_view, np.float32),
               np.ascontiguousarray(coc, np.float32), int(stride), out)
    return out
