"""The cold-start helper's synthetic frame must take every code path of the lens DOF (else
the helper leaves kernels for the main process to compile)."""

import numpy as np

from ssaopost import warmup
from ssaopost.dof import compute_coc


def test_synthetic_frame_reaches_near_far_and_three_pyramid_levels():
    colour, depth, camera, s = warmup.synthetic_dof_inputs()
    coc, _lens = compute_coc(depth, camera, s, s.focus_distance, s.fstop)
    base = s.lens_base_coc_px
    assert colour.dtype == depth.dtype == np.float32 and colour.flags.c_contiguous
    assert np.nanmin(coc) <= -2 * base          # near field on coarse levels (nlev >= 3)
    assert np.nanmax(coc) > 0.5                 # a far field
    assert (np.abs(coc) < 0.5).any()            # in-focus pixels (the copy path)
    assert np.isinf(depth).any()                # sky


def test_warm_up_runs_and_no_helper_when_the_cache_is_warm(monkeypatch):
    warmup.warm_up_dof()
    import ssaopost._kernels as kernels

    monkeypatch.setattr(kernels, "cache_is_warm", lambda: True)
    assert warmup.start_background_compile() is None
    warmup.finish(None)
