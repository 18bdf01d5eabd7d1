"""One numba configuration shared by every kernel, and the row-parallel launcher.

FASTMATH deliberately omits ``nnan`` and ``ninf``: EXR depth holds +inf (or huge sentinels) for
sky, and the kernels test for it with ``x < inf`` comparisons that those flags would let LLVM
fold away. ``error_model='numpy'`` makes a division by zero give inf/NaN instead of raising, so
kernels need no Python-level exception machinery in their inner loops.

Parallelism. Every kernel is a serial, GIL-free (``nogil``) numba function. A *row kernel*
takes a row range ``(y0, y1)`` as its first two arguments and writes only those rows of its
outputs; :func:`row_parallel` turns it into a function of the remaining arguments that runs the
rows in bands on a thread pool. Compared with numba's ``parallel=True``/``prange`` this compiles
far faster (numba's parallel lowering added about 2.5 s per kernel to a cold start, measured on
this package's largest kernels: 8.5 -> 6.1 s and 9.6 -> 4.6 s), the thread count is a plain
per-thread setting (:func:`threads`), and concurrent callers (frames processed in parallel
threads of a batch) share one pool without oversubscription. Rows are independent, so results
do not depend on the thread count or the banding.

Cache. ``cache=True`` kernels are filed by :class:`_PackageCacheLocator` in one folder per
content of the kernel sources (:func:`ssaopost._kernels.kernel_cache_dir`) instead of numba's
folder per source path: the CLI (the installed copy) and the Python API started in a checkout
(that copy) compiled every kernel each, with identical signatures (tests/test_kernel_cache.py).
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numba
from numba.core import caching, types
from numba.extending import intrinsic
from numba.core.dispatcher import Dispatcher

from . import kernel_cache_dir, source_key

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

_COMMON = dict(cache=True, fastmath=set(FASTMATH), error_model="numpy", nogil=True)

#: Bands per thread of one launch: more bands balance uneven rows (sky, in-focus regions) and
#: a pool thread that wakes late (the calling thread takes the bands meanwhile), at the cost
#: of one dispatcher call per band (microseconds). 4 -> 16: lens DOF on 640x360 -20 %.
BANDS_PER_THREAD = 16

#: A launch whose work (swept elements times the kernel's weight, see rows_of) is below this
#: runs on the calling thread alone: waking a
#: pool thread and waiting for it costs 0.1-1 ms on a busy 2-core VM, more than such a pass
#: (coarse pyramid levels, small frames' side passes) gains from a second core.
MIN_PARALLEL_ELEMENTS = 150_000


class _PackageCacheLocator(caching._CacheLocator):
    """numba cache locator: every kernel in :func:`ssaopost._kernels.kernel_cache_dir` (one
    folder per content of the kernel sources, whichever copy of them is imported), stamped
    with that content's digest instead of the file's path and modification time."""

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = kernel_cache_dir()

    def get_cache_path(self):
        return self._cache_path

    def get_source_stamp(self):
        return source_key()

    def get_disambiguator(self):
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        self = cls(py_func, py_file)
        try:
            self.ensure_cache_path()
        except OSError:     # not writable: numba's own locators (in-tree, user-wide) decide
            return None
        return self


class _PackageImpl(caching.CompileResultCacheImpl):
    _locator_classes = [_PackageCacheLocator] + list(caching.CompileResultCacheImpl._locator_classes)


class _PackageCache(caching.FunctionCache):
    _impl_class = _PackageImpl


def _shared_cache(dispatcher):
    """Give a ``cache=True`` dispatcher the package's cache folder (numba's ``enable_caching``
    with our locator). With the JIT disabled ``njit`` returns the Python function: unchanged."""
    if isinstance(dispatcher, Dispatcher):
        dispatcher._cache = _PackageCache(dispatcher.py_func)
    return dispatcher


def kernel(fn):
    """A serial kernel (also the helpers inlined into other kernels)."""
    return _shared_cache(numba.njit(**_COMMON)(fn))


def inline_kernel(fn):
    """A small per-pixel helper that takes an array: inlined by numba itself (LLVM does not
    inline helpers with array arguments, and the call costs more than their body)."""
    return _shared_cache(numba.njit(inline="always", **_COMMON)(fn))


@intrinsic
def borrowed(typingctx, ary):
    """A view of array ``ary`` (same data, shape and strides) that holds no reference to it,
    for a kernel to hand to the helpers and inlined stages it calls while ``ary`` itself
    stays alive (an argument of the kernel). Never return it or store it beyond that.

    numba counts the references of every array a function or an inlined stage receives: an
    atomic increment and decrement per array and call (NRT_incref / NRT_decref, out of line).
    A view without a meminfo makes them no-ops, or removes them where the view is made in the
    same function. In the GTAO sample pass, whose stages take 7 arrays per slice side, they
    were 11 % of its CPU time (perf samples in the two functions); without them the pass
    took 0.91 of the time (benchmarks/kernel_cpu_ab.py, one thread)."""
    if not isinstance(ary, types.Array):
        return None

    def codegen(context, builder, signature, args):
        src = context.make_array(ary)(context, builder, value=args[0])
        out = context.make_array(ary)(context, builder)
        out.data = src.data
        out.shape = src.shape
        out.strides = src.strides
        out.itemsize = src.itemsize
        out.nitems = src.nitems
        out.meminfo = context.get_constant_null(types.MemInfoPointer(types.voidptr))
        out.parent = context.get_constant_null(types.pyobject)
        return out._getvalue()
    return ary(ary), codegen


if numba.config.DISABLE_JIT:            # the kernels run as Python: the array itself
    def borrowed(ary):                  # noqa: F811
        return ary


def _max_threads() -> int:
    # numba's setting honours NUMBA_NUM_THREADS; it defaults to the machine's cores
    return max(1, int(numba.config.NUMBA_NUM_THREADS or os.cpu_count() or 1))


_local = threading.local()
_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()


def get_num_threads() -> int:
    """Threads the calling thread's kernel launches may use."""
    return getattr(_local, "n", None) or _max_threads()


@contextlib.contextmanager
def threads(n: int | None):
    """Run the enclosed kernels on ``n`` threads (None: leave as is); per calling thread."""
    if n is None:
        yield
        return
    previous = getattr(_local, "n", None)
    _local.n = max(1, min(int(n), _max_threads()))
    try:
        yield
    finally:
        _local.n = previous


def _get_pool() -> ThreadPoolExecutor:
    global _pool
    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(max_workers=_max_threads(), thread_name_prefix="ssaopost")
        return _pool


def launch_rows(fn, n_rows: int, args: tuple, elements: int | None = None,
                min_band_rows: int = 1) -> None:
    """Run ``fn(y0, y1, *args)`` over the rows 0..n_rows in bands of at least
    ``min_band_rows`` rows on up to :func:`get_num_threads` threads (the calling thread is one
    of them); serially when the swept array has fewer than :data:`MIN_PARALLEL_ELEMENTS`
    ``elements``."""
    n_rows = int(n_rows)
    n_threads = min(get_num_threads(), n_rows)
    if (elements is not None and elements < MIN_PARALLEL_ELEMENTS) or numba.config.DISABLE_JIT:
        n_threads = 1   # (with the JIT off the kernels are Python: threads only fight for the GIL)
    if n_threads <= 1:
        if n_rows > 0:
            fn(0, n_rows, *args)
        return
    n_bands = max(1, min(n_rows // max(1, int(min_band_rows)), n_threads * BANDS_PER_THREAD))
    edges = [n_rows * b // n_bands for b in range(n_bands + 1)]
    counter = itertools.count()   # next() is atomic under the GIL: bands are taken dynamically

    def work():
        while True:
            b = next(counter)
            if b >= n_bands:
                return
            fn(edges[b], edges[b + 1], *args)
    _run_on_threads(work, n_threads)


def _run_on_threads(work, n_threads: int) -> None:
    """``work()`` on the calling thread and on n_threads - 1 pool threads; waits for all of
    them, and an exception raised in any of them reaches the caller."""
    pool = _get_pool()
    futures = [pool.submit(work) for _ in range(n_threads - 1)]
    try:
        work()
    finally:
        for f in futures:
            f.result()


def run_tasks(tasks) -> list:
    """Run independent callables on up to :func:`get_num_threads` threads (the calling thread
    is one of them), each with its kernels on one thread; return their results in order.

    For passes too small to gain from row bands (each launch on two threads costs a wake-up
    and a join) but independent of each other, such as the pyramid levels of a small frame.
    A task's result does not depend on which thread runs it or when. With one task, one
    thread, or the JIT disabled, the tasks run in turn on the calling thread with its own
    thread setting (a single task's launches may then still use row bands).
    """
    tasks = list(tasks)
    n_threads = min(get_num_threads(), len(tasks))
    if n_threads <= 1 or numba.config.DISABLE_JIT:
        return [task() for task in tasks]
    results = [None] * len(tasks)
    counter = itertools.count()

    def work():
        with threads(1):
            while True:
                i = next(counter)
                if i >= len(tasks):
                    return
                results[i] = tasks[i]()
    _run_on_threads(work, n_threads)
    return results


def row_parallel(rows):
    """Decorator: compile ``fn(y0, y1, *args)`` as a serial kernel and return a launcher
    ``launch(*args)`` that runs it over ``rows(*args)`` rows in parallel bands.

    The compiled kernel is available as ``launch.rows`` (for tests and for serial use)."""
    def decorate(fn):
        compiled = kernel(fn)

        @functools.wraps(fn)
        def launch(*args):
            n_rows, elements, min_band_rows = rows(*args)
            launch_rows(compiled, n_rows, args, elements, min_band_rows)

        launch.rows = compiled
        return launch
    return decorate


def rows_of(arg_index: int, axis: int = 0, weight: float = 1, work_index: int | None = None,
            min_band_rows: int = 1):
    """``rows`` for :func:`row_parallel`: the launch covers ``args[arg_index].shape[axis]``
    rows of that array (the one the kernel's row loop sweeps); its work is that array's size
    times ``weight`` (the kernel's relative cost per element, a float: many samples per pixel
    count for many elements in the serial-launch threshold, a cheap pass for few).
    ``work_index``: the array whose size measures the work instead (a pass that writes a
    small array but reads a large one, such as a pyramid level made from the full-resolution
    frame). ``min_band_rows``: the fewest rows per band (a kernel that reads a margin of input
    rows around its band does that extra work once per band). Returns (rows, work,
    min_band_rows)."""
    def rows(*args):
        a = args[arg_index]
        b = a if work_index is None else args[work_index]
        return a.shape[axis], b.size * weight, min_band_rows
    return rows


def threading_info() -> dict:
    """Kernel threads of the calling thread (for bug reports)."""
    return {"kernel threads": get_num_threads(), "kernel threading": "ssaopost row bands"}
