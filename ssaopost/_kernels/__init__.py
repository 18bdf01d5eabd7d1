"""Private numba kernels. The only package that imports numba.

Every kernel is called from a public wrapper in :mod:`ssaopost` that validates inputs, applies the
dtype policy (float32 images, float64 accumulators) and preallocates outputs. Kernels receive
plain arrays and scalars only, never settings objects.

The kernels' numba cache lives in one folder named for the content of this package's sources
(:func:`kernel_cache_dir`), not for where the sources are: numba's own locators key it by
the source folder's path, so the installed copy (the ``ssaopost`` command) and a checkout's
copy (``python`` started in the checkout imports that one) never found each other's entries
and each entry point compiled everything again. This module imports no numba.
"""

import contextlib as _contextlib
import hashlib as _hashlib
import os as _os
import sys as _sys
import threading as _threading

_HERE = _os.path.dirname(_os.path.abspath(__file__))
_source_key = None


def source_key() -> str:
    """A digest of every kernel source file of this package (names and contents) and of the
    package's import name: copies of the same code share it; an edit to any of them (a helper
    inlined into another file's kernels included, which numba's per-file check misses) gives
    a new one, and so does the same code imported under another name (a benchmark's copy of
    another checkout: the cached signatures name the kernels' tuple types by module, which
    that copy could not import)."""
    global _source_key
    if _source_key is None:
        h = _hashlib.sha256(__name__.encode() + b"\0")
        for name in sorted(f for f in _os.listdir(_HERE) if f.endswith(".py")):
            with open(_os.path.join(_HERE, name), "rb") as fh:
                h.update(name.encode() + b"\0" + fh.read() + b"\0")
        _source_key = h.hexdigest()[:20]
    return _source_key


def _user_cache_root() -> str:
    """The user-wide cache folder numba itself falls back to (``appdirs``' user cache dir)."""
    if _sys.platform.startswith("win"):
        base = _os.environ.get("LOCALAPPDATA") or _os.path.expanduser("~")
        return _os.path.join(base, "numba", "Cache")
    if _sys.platform == "darwin":
        return _os.path.expanduser("~/Library/Caches/numba")
    return _os.path.join(_os.environ.get("XDG_CACHE_HOME") or _os.path.expanduser("~/.cache"),
                         "numba")


def kernel_cache_dir() -> str:
    """Where the kernels' numba cache goes: ``NUMBA_CACHE_DIR`` when set, else numba's
    user-wide cache folder, in a subfolder named for :func:`source_key`."""
    root = _os.environ.get("NUMBA_CACHE_DIR") or _user_cache_root()
    return _os.path.join(root, f"ssaopost_kernels_{source_key()}")


def _marker(stage: str) -> str:
    return _os.path.join(kernel_cache_dir(), f"ssaopost-warm-{stage}")


def mark_warm(stage: str) -> None:
    """Record that the kernels of ``stage`` are in the cache (every kernel that stage's passes
    call, compiled or loaded by the process that ran them). A read-only cache: no record."""
    path = _marker(stage)
    if not _os.path.exists(path):
        try:
            _os.makedirs(_os.path.dirname(path), exist_ok=True)
            with open(path, "a"):
                pass
        except OSError:
            pass


def cache_is_warm(stages=("frame",)) -> bool:
    """Whether numba's cache holds the kernels of every one of ``stages`` (cheap: no numba
    import). A stage is warm once a run through it finished (:func:`mark_warm`): a cache
    that only holds some entries (another entry point's run with other effects, a killed cold
    run) is not warm for the stages it lacks."""
    return all(_os.path.exists(_marker(s)) for s in stages)


def jit_disabled() -> bool:
    """Whether ``NUMBA_DISABLE_JIT`` turns the JIT off (the kernels then run as Python; nothing
    compiles). Read as numba reads it: an integer, anything else leaves the JIT on."""
    try:
        return bool(int(_os.environ.get("NUMBA_DISABLE_JIT", "0") or "0"))
    except ValueError:
        return False


def needs_compiling(stages=("frame",)) -> bool:
    """Whether a run through ``stages`` will compile kernels: the JIT is on and the cache is
    not warm for all of them."""
    return not jit_disabled() and not cache_is_warm(stages)


_local = _threading.local()


@_contextlib.contextmanager
def numpy_only():
    """Within it (on this thread) the wrappers that have a NumPy form use it instead of their
    kernel: ``ssaopost info`` describes a file without compiling anything on a cold cache
    (the passes it needs are a channel gather, the depth clean-up and depth-derived normals
    on a decimated grid, cheap in NumPy)."""
    previous = getattr(_local, "numpy_only", False)
    _local.numpy_only = True
    try:
        yield
    finally:
        _local.numpy_only = previous


def use_kernels() -> bool:
    """False inside :func:`numpy_only`."""
    return not getattr(_local, "numpy_only", False)
