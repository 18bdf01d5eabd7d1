"""Depth of field of one frame.

- :mod:`ssaopost.dof.dispatch`: :func:`apply_dof` (focus, CoC and the method dispatch).
- :mod:`ssaopost.dof.optics`: the thin lens: circle of confusion, CoC bounds, focus distance.
- :mod:`ssaopost.dof.lens`: the default method, a layered scatter that matches a thin-lens render.
- :mod:`ssaopost.dof.gather`: the paper's square gather (the baseline).

Kernels are in :mod:`ssaopost._kernels.dof_lens` and :mod:`ssaopost._kernels.gather`.
"""

from .dispatch import DOFResult, apply_dof

__all__ = ["DOFResult", "apply_dof"]
