"""Cold start: compile the depth-of-field kernels in a helper process.

numba compiles one kernel at a time per process (a global compiler lock), and a first run
compiles two independent sets: the AO kernels and the DOF kernels.
:func:`start_background_compile` starts a helper interpreter on this same package
(:func:`helper_argv`) running :func:`warm_up_dof`: the DOF on a small synthetic frame built to
take every code path of the lens method (near and far field, coarse pyramid levels, hidden
background for the push-pull fill) with the array types the pipeline uses, then the write-back
of the composite that follows it. Its compiled kernels land in numba's on-disk cache, where the
main process finds them when it gets to its own DOF (a kernel compiled meanwhile by both is
harmless: numba writes cache entries atomically); see :func:`before_dof` for the main process's
share. On a machine with two or more cores a cold run then costs about the longer of the two
compiles instead of their sum.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

#: Side of the synthetic frame (pixels): small, but its blur reaches 3 pyramid levels.
WARM_SIZE = 48


def synthetic_dof_inputs():
    """(colour (H, W, 4) float32, depth_view (H, W) float32, camera, DOFSettings): a tilted
    floor from 0.3 to 40 units with a near bar, focused at 2 units, f/1.4."""
    from .camera import Camera
    from .settings import DOFSettings

    n = WARM_SIZE
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
    depth = (0.3 * (40.0 / 0.3) ** (yy / (n - 1))).astype(np.float32)[::-1].copy()
    depth[:, n // 3:n // 3 + 3] = 0.4          # a near bar over the floor
    depth[:4, :] = np.inf                      # a strip of sky
    colour = np.empty((n, n, 4), np.float32)
    colour[..., 0] = (xx % 7) / 7.0
    colour[..., 1] = (yy % 5) / 5.0
    colour[..., 2] = 0.5
    colour[..., 3] = 1.0
    colour[n // 2, n // 2, :3] = 50.0          # an HDR highlight
    camera = Camera(n, n, 400.0, n / 2, n / 2, 35.0, 36.0)
    settings = DOFSettings(method="lens", focus_distance=2.0, fstop=1.4, max_coc_px=30.0)
    return colour, depth, camera, settings


def warm_up_dof() -> None:
    """Compile (or load) every DOF kernel the pipeline uses, and the pass that follows the DOF
    (the composite written back into the part's pixels, about 0.2 s to compile)."""
    from ._kernels.image import put_channels
    from .dof import apply_dof

    colour, depth, camera, settings = synthetic_dof_inputs()
    apply_dof(colour, depth, camera, settings, overwrite_input=True)
    pixels = np.zeros(colour.shape[:2] + (6,), np.float32)
    put_channels(pixels, np.arange(4, dtype=np.int64), colour)


def warm_up_dof_tail() -> None:
    """Compile (or load) the DOF's last passes, :func:`ssaopost.dof_lens.finish_layers` (the
    push-pull fill of the hidden background and the final composite), with the pipeline's
    array types; see :func:`before_dof`."""
    from .dof_lens import finish_layers

    n, nchan = 8, 4
    near = np.zeros((n, n, nchan), np.float32)
    tn = np.ones((n, n), np.float32)
    bgp = np.full((n, n, nchan), 0.25, np.float32)
    bgw = np.full((n, n), 0.5, np.float32)
    bgw[:2] = 0.0                                   # holes: the push-pull path
    finish_layers(near, tn, bgp, bgw, 1.0, np.empty((n, n, nchan), np.float32))


def before_dof(helper) -> None:
    """Called by the main process when it reaches the DOF on a cold start. The helper compiles
    the DOF kernels in the order the DOF calls them; while it is still at it, this process
    compiles the last passes (:func:`warm_up_dof_tail`), so the two meet in the middle instead
    of this one idling (measured: the main process reached the DOF 8.4-8.9 s into a cold run
    and waited 2.7-5.0 s; those passes take about 1.8 s to compile). Then it waits."""
    if helper is not None and helper.poll() is None:
        warm_up_dof_tail()
    finish(helper)


def start_background_compile():
    """Start the DOF warm-up in a helper process when numba's cache is cold, there is a spare
    core and the JIT is on; returns the process (``wait()`` on it before exiting) or None."""
    from ._kernels import needs_compiling

    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    if cores < 2 or not needs_compiling():
        return None
    try:
        return subprocess.Popen(helper_argv("from ssaopost.warmup import warm_up_dof; "
                                            "warm_up_dof()"),
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    except OSError:
        return None


def helper_argv(code: str) -> list[str]:
    """A command running ``code`` in a fresh interpreter that imports this very ``ssaopost``.

    numba files a kernel's cache under its source file's folder, so a helper that imported
    another copy compiles for nobody. ``python -m ssaopost.warmup`` did: it puts the working
    folder first on ``sys.path``, and the README's ``pip install . && ssaopost apply ...`` runs
    in the checkout, beside the installed copy (a cold run took 19-21 s instead of 10.5-12 s).
    """
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    return [sys.executable, "-c", f"import sys; sys.path.insert(0, {root!r}); {code}"]


def finish(helper, timeout: float = 120.0, stop: bool = False) -> None:
    """Wait for a helper from :func:`start_background_compile` (None: nothing to do).
    ``stop``: end it now instead (the run failed; numba writes each cache entry atomically, so
    what it finished stays cached)."""
    if helper is None:
        return
    if stop:
        helper.kill()
        helper.wait()
        return
    try:
        helper.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        helper.kill()
        helper.wait()


if __name__ == "__main__":
    warm_up_dof()
