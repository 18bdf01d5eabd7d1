"""Private numba kernels. The only package that imports numba.

Every kernel is called from a public wrapper in :mod:`ssaopost` that validates inputs, applies the
dtype policy (float32 images, float64 accumulators) and preallocates outputs. Kernels receive
plain arrays and scalars only, never settings objects.
"""

import os as _os


def cache_is_warm() -> bool:
    """Whether numba's on-disk cache already holds compiled kernels (cheap: no numba import).

    Looks in ``NUMBA_CACHE_DIR`` when set, else in this package's ``__pycache__`` (numba's
    default cache location for ``cache=True`` functions).
    """
    root = _os.environ.get("NUMBA_CACHE_DIR")
    folder = root if root else _os.path.join(_os.path.dirname(__file__), "__pycache__")
    try:
        for _dirpath, _dirs, files in _os.walk(folder):
            if any(f.endswith(".nbi") for f in files):
                return True
    except OSError:
        return False
    return False


def jit_disabled() -> bool:
    """Whether ``NUMBA_DISABLE_JIT`` turns the JIT off (the kernels then run as Python; nothing
    compiles). Read as numba reads it: an integer, anything else leaves the JIT on."""
    try:
        return bool(int(_os.environ.get("NUMBA_DISABLE_JIT", "0") or "0"))
    except ValueError:
        return False


def needs_compiling() -> bool:
    """Whether a run will compile kernels: the JIT is on and numba's cache is empty."""
    return not jit_disabled() and not cache_is_warm()
