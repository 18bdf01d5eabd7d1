"""Ambient occlusion of one frame.

- :mod:`ssaopost.ao.dispatch`: :func:`compute_ao` (the method dispatch) and :func:`shape_ao`.
- :mod:`ssaopost.ao.gtao`: the default method, horizon-based AO with a visibility bitmask.
- :mod:`ssaopost.ao.hemisphere`: the paper's hemisphere SSAO (the baseline).

Kernels are in :mod:`ssaopost._kernels.gtao` and :mod:`ssaopost._kernels.hemisphere`.
"""

from .dispatch import AOResult, compute_ao, shape_ao

__all__ = ["AOResult", "compute_ao", "shape_ao"]
