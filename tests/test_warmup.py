"""The cold-start helper's synthetic frame must take every code path of the lens DOF (else
the helper leaves kernels for the main process to compile)."""

import numba
import numpy as np
import pytest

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


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="no compiled signatures without the JIT")
def test_warm_up_compiles_the_write_back_with_the_pipeline_types(tmp_path, frame_file):
    """The helper compiles put_channels for the types the pipeline passes: after both ran in
    one process the kernel has one signature (a second one would be compiled by the main
    process on a cold start)."""
    from ssaopost._kernels.image import put_channels
    from ssaopost.pipeline import process_file
    from ssaopost.settings import Settings

    warmup.warm_up_dof()
    process_file(frame_file, tmp_path / "out.exr", Settings())
    assert len(put_channels.rows.signatures) == 1, put_channels.rows.signatures
