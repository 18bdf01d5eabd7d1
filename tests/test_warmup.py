"""The cold-start helper's synthetic frame must take every code path of the lens DOF (else
the helper leaves kernels for the main process to compile)."""

import numba
import numpy as np
import pytest

from ssaopost.dof.optics import compute_coc
from ssaopost.frames import warmup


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

    monkeypatch.setattr(kernels, "cache_is_warm", lambda stages=(): True)
    assert warmup.start_background_compile() is None
    warmup.finish(None)


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="no compiled signatures without the JIT")
def test_warm_up_compiles_the_write_back_with_the_pipeline_types(tmp_path, frame_file):
    """The helper compiles put_channels for the types the pipeline passes: after both ran in
    one process the kernel has one signature (a second one would be compiled by the main
    process on a cold start)."""
    from ssaopost._kernels.image import put_channels
    from ssaopost.frames.pipeline import process_file
    from ssaopost.settings import Settings

    warmup.warm_up_dof()
    process_file(frame_file, tmp_path / "out.exr", Settings())
    assert len(put_channels.rows.signatures) == 1, put_channels.rows.signatures


_SIGNATURES = r"""
import json, numpy as np
from ssaopost.frames import warmup
from ssaopost._kernels import dof_lens as K
from ssaopost.dof.dispatch import apply_dof
warmup.warm_up_dof_tail()
tail = {k: len(getattr(K, k).rows.signatures) for k in ("pull_level", "push_level", "final_composite")}
warmup.warm_up_dof()
# and a frame with no hidden background (no push-pull) through the lens DOF
colour, depth, camera, s = warmup.synthetic_dof_inputs()
apply_dof(colour, np.full_like(depth, 0.5), camera, s, overwrite_input=True)   # all near
after = {k: len(getattr(K, k).rows.signatures) for k in tail}
print(json.dumps([tail, after]))
"""


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="no compiled signatures without the JIT")
def test_main_process_tail_warm_up_uses_the_helpers_signatures():
    """On a cold start the main process compiles the DOF's last passes while the helper
    compiles from the start: that only helps if both compile the same signatures. In a fresh
    process (kernels loaded from the suite's cache), the tail warm-up, the helper's warm-up and
    a frame without background holes must not add signatures to each other."""
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _SIGNATURES], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    tail, after = json.loads(out.stdout.strip().splitlines()[-1])
    assert tail == after == {"pull_level": 2, "push_level": 1, "final_composite": 1}


def test_the_helper_imports_this_very_package_whatever_the_working_folder(tmp_path):
    # From a checkout beside an installed copy (the README's `pip install . && ssaopost apply`),
    # `python -m` put the checkout first and the helper compiled the other copy's cache.
    import os
    import subprocess

    import ssaopost
    from ssaopost.frames.warmup import helper_argv

    decoy = tmp_path / "ssaopost"
    decoy.mkdir()
    (decoy / "__init__.py").write_text("")
    argv = helper_argv("import ssaopost; print(ssaopost.__file__)")
    out = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, check=True)
    assert os.path.samefile(out.stdout.strip(), ssaopost.__file__)
    naive = subprocess.run([argv[0], "-c", "import ssaopost; print(ssaopost.__file__)"],
                           cwd=tmp_path, capture_output=True, text=True, check=True)
    assert os.path.samefile(naive.stdout.strip(), decoy / "__init__.py")   # what -m/-c do
