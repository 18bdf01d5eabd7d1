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

Every entry point gets this help, because :func:`ssaopost.frames.pipeline.process_file` (which
``apply``, ``batch``, its worker processes and the Python API all run) starts the helper
itself. One helper at a time per cache: it holds a lock file in the cache folder while it
compiles, and a frame that finds the lock held (a concurrent frame of a batch, another worker
process or program) waits for that helper at its DOF instead of starting a second one. The
helper marks the DOF stage warm when it is done (:func:`ssaopost._kernels.mark_warm`), so an
interrupted warm-up, or a cache holding only other runs' kernels, does not stop the next cold
run from starting one.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np

#: Side of the synthetic frame (pixels): small, but its blur reaches 3 pyramid levels.
WARM_SIZE = 48


def synthetic_dof_inputs():
    """(colour (H, W, 4) float32, depth_view (H, W) float32, camera, DOFSettings): a tilted
    floor from 0.3 to 40 units with a near bar, focused at 2 units, f/1.4."""
    from ..geometry.camera import Camera
    from ..settings import DOFSettings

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


#: The stage the helper warms up (see :func:`ssaopost._kernels.cache_is_warm`).
DOF_STAGE = "dof-lens"
#: Lock file (in the kernel cache folder) held by the helper while it compiles.
LOCK_NAME = "ssaopost-dof-warmup.lock"


def stages(settings) -> tuple[str, ...]:
    """The kernel stages one frame under ``settings`` runs: marked warm by
    :func:`ssaopost.frames.pipeline.process_file` once it has run them (the reading and writing
    passes are the stage "frame")."""
    out = ["frame"]
    if settings.ao is not None:
        out.append(f"ao-{settings.ao.method}")
    if settings.dof is not None:
        out.append(f"dof-{settings.dof.method}")
    return tuple(out)


def warm_up_dof() -> None:
    """Compile (or load) every DOF kernel the pipeline uses, and the pass that follows the DOF
    (the composite written back into the part's pixels, about 0.2 s to compile); then mark
    the DOF stage warm."""
    from .._kernels import jit_disabled, mark_warm
    from .._kernels.image import put_channels
    from ..dof.dispatch import apply_dof

    colour, depth, camera, settings = synthetic_dof_inputs()
    apply_dof(colour, depth, camera, settings, overwrite_input=True)
    pixels = np.zeros(colour.shape[:2] + (6,), np.float32)
    put_channels(pixels, np.arange(4, dtype=np.int64), colour)
    if not jit_disabled():
        mark_warm(DOF_STAGE)


def warm_up_dof_tail() -> None:
    """Compile (or load) the DOF's last passes, :func:`ssaopost.dof.lens.finish_layers` (the
    push-pull fill of the hidden background and the final composite), with the pipeline's
    array types; see :func:`before_dof`."""
    from ..dof.lens import finish_layers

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
    and waited 2.7-5.0 s; those passes take about 1.8 s to compile). Then it waits.
    ``helper`` None: the same with a helper another frame or process started, if one is
    compiling now (its lock is held)."""
    if helper is not None:
        if helper.poll() is None:
            warm_up_dof_tail()
        finish(helper)
    elif _other_helper_running():
        warm_up_dof_tail()
        _wait_for_other_helper()


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _lock_path() -> str:
    from .._kernels import kernel_cache_dir

    return os.path.join(kernel_cache_dir(), LOCK_NAME)


def _try_lock(shared: bool = False):
    """An open file holding the warm-up lock (exclusive, or ``shared`` to test whether a helper
    holds it), or None when it is held elsewhere. Without ``fcntl`` (Windows) or a writable
    cache folder there is no lock: an open null device stands in (never held elsewhere)."""
    try:
        import fcntl
    except ImportError:
        return open(os.devnull, "rb")
    try:
        os.makedirs(os.path.dirname(_lock_path()), exist_ok=True)
        fh = open(_lock_path(), "ab")
    except OSError:
        return open(os.devnull, "rb")
    try:
        fcntl.flock(fh.fileno(), (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
    except OSError:
        fh.close()
        return None
    return fh


def _other_helper_running() -> bool:
    fh = _try_lock(shared=True)
    if fh is None:
        return True
    fh.close()
    return False


def _wait_for_other_helper(timeout: float = 120.0) -> None:
    """Wait until no helper holds the lock (at most ``timeout``: then compile here)."""
    end = time.monotonic() + timeout
    while _other_helper_running() and time.monotonic() < end:
        time.sleep(0.05)


def start_background_compile():
    """Start the DOF warm-up in a helper process when the cache is not warm for the lens DOF,
    there is a spare core, the JIT is on and no other helper is compiling for this cache now;
    returns the process (``finish()`` it before exiting) or None. The helper inherits the lock
    and holds it until it exits."""
    from .._kernels import cache_is_warm, jit_disabled

    if _cores() < 2 or jit_disabled() or cache_is_warm((DOF_STAGE,)):
        return None
    lock = _try_lock()
    if lock is None:
        return None     # another helper is compiling: before_dof waits for it
    try:
        with lock:
            return subprocess.Popen(helper_argv("from ssaopost.frames.warmup import warm_up_dof; "
                                                "warm_up_dof()"),
                                    stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL,
                                    pass_fds=(lock.fileno(),) if os.name == "posix" else ())
    except OSError:
        return None


def helper_argv(code: str) -> list[str]:
    """A command running ``code`` in a fresh interpreter that imports this very ``ssaopost``.

    numba files a kernel's cache under its source file's folder, so a helper that imported
    another copy compiles for nobody. ``python -m ssaopost.frames.warmup`` did: it puts the working
    folder first on ``sys.path``, and the README's ``pip install . && ssaopost apply ...`` runs
    in the checkout, beside the installed copy (a cold run took 19-21 s instead of 10.5-12 s).
    """
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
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
