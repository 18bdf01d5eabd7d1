"""Many frames: input expansion, frame ranges, farm chunks, focus over a sequence, workers.

The CLI's ``batch`` is a thin layer over this module:

1. :func:`plan_jobs` turns INPUT arguments (files, folders, globs, sequence patterns such as
   ``shot.####.exr`` or ``shot.%04d.exr``) and a ``--frames`` selection into
   :class:`FrameJob` s whose outputs mirror the input names inside the output folder;
   :func:`select_chunk` keeps the K-th of N equal parts (one render-farm task).
2. :func:`assign_focus` fixes each frame's focus distance for ``--focus-smoothing`` (a cheap
   first pass reads every needed frame's autofocus distance, then a temporal filter) or a
   ``--focus-curve`` (keyed distances, interpolated).
3. :func:`process_frames` runs :func:`ssaopost.frames.pipeline.process_file` per frame, serially,
   in threads of this process (:class:`ThreadWorkers`, the default for several jobs: no
   start-up per worker, one kernel cache, and one frame's reading or writing overlaps another
   frame's kernels) or in spawned worker processes (:class:`WorkerPool`, ``--isolate``: a
   crash in native code then fails only its frame), and yields one
   :class:`~ssaopost.frames.pipeline.FrameResult` per frame: written, skipped (the output exists) or
   failed (``error`` set). An :class:`~ssaopost.errors.SsaoPostError` fails only its frame; a
   dead worker process fails only the frame it was running
   (:class:`~ssaopost.errors.WorkerCrashError`); any other exception is a bug and propagates.

Outputs are written to hidden temporaries (``.<stem>.XXXXXXXX.tmp.exr``), verified and renamed
(never over an existing output without ``--overwrite``), so a killed batch leaves only complete
frames. A writer holds a lock on its temporary; a temporary whose writer is gone (unlocked) and
that was last modified before the current batch started is deleted when its frame comes up
(see :func:`process_frames`).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import functools
import multiprocessing
import os
import re
import signal
import time
from collections import deque
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

from ..errors import InputError, OutputExistsError, SsaoPostError, WorkerCrashError
from ..settings import Settings
from .pipeline import FrameResult, prepare_folder, process_file
from .sequence import _expand

_TEMP_NAME = re.compile(r"^\.(?P<stem>.+)\.[A-Za-z0-9_]+\.tmp\.(?:exr|png)$")


# --------------------------------------------------------------------------- frame selection


# --------------------------------------------------------------------------- inputs


# --------------------------------------------------------------------------- jobs

@dataclass(frozen=True)
class FrameJob:
    """One frame to make. ``focus_distance`` overrides the settings' focus (smoothing/curve)."""

    input: str
    output: str
    frame: int | None = None
    focus_distance: float | None = None
    focus_source: str | None = None
    named_view: str | None = None   # the view its file name was chosen by (%V): a one-view file


def plan_jobs(inputs: Iterable, output_dir, *, frames: Sequence[int] | None = None,
              view: str | None = None) -> list[FrameJob]:
    """Every frame of the batch, outputs named like the inputs inside ``output_dir``.

    ``view`` fills ``%V`` / ``%v`` in the inputs; a file so named holds that one view (as
    oiiotool writes stereo sets, one file per view), so it is read as a single-view file.

    Raises :class:`InputError` when nothing matches, when two inputs share a name (their
    outputs would collide) or when an input lies in ``output_dir`` itself.
    """
    output_dir = os.fspath(output_dir)
    jobs = []
    by_name: dict[str, str] = {}
    out_real = os.path.realpath(output_dir)
    for path, frame, named in _expand(inputs, frames, view):
        name = os.path.basename(path)
        if name in by_name:
            raise InputError(path, f"has the same name as {by_name[name]}; their outputs in "
                             f"{output_dir} would collide (run them as two batches)")
        by_name[name] = path
        if os.path.realpath(os.path.dirname(os.path.abspath(path))) == out_real:
            raise InputError(path, f"is inside the output folder {output_dir}; outputs keep the "
                             "input names, so choose another output folder")
        jobs.append(FrameJob(path, os.path.join(output_dir, name), frame,
                             named_view=view if named else None))
    return jobs


def prepare_output_dir(output_dir) -> None:
    """Create the output folder (and parents). Raises :class:`OutputError`."""
    prepare_folder(output_dir, "output folder")


def check_outputs_are_not_inputs(jobs: Sequence[FrameJob], settings: Settings) -> None:
    """Refuse a batch where a frame's debug file would be one of its inputs (``--debug-dir``
    pointing at the renders): raises :class:`InputError` before any frame."""
    if not settings.output.debug_dir:
        return
    from .pipeline import frame_outputs

    inputs = {os.path.realpath(j.input): j.input for j in jobs}
    for job in jobs:
        for path in frame_outputs(job.output, settings)[1:]:
            hit = inputs.get(os.path.realpath(path))
            if hit is not None:
                raise InputError(hit, f"would be overwritten by the debug image of {job.input}; "
                                 "choose a --debug-dir that holds no inputs")


def expected_outputs(job: FrameJob, settings: Settings) -> list[str]:
    """Every file a finished frame has: the output and, with a debug folder, its debug images."""
    paths = [job.output]
    if settings.output.debug_dir:
        stem = Path(job.output).stem
        kinds = (["ao"] if settings.ao is not None else []) + (["coc"] if settings.dof is not None else [])
        for kind in kinds:
            for ext in ("exr", "png"):
                paths.append(os.path.join(settings.output.debug_dir, f"{stem}.{kind}.{ext}"))
    return paths


def job_settings(job: FrameJob, settings: Settings, *, overwrite: bool | None = None) -> Settings:
    """The settings for one frame: its focus distance, if the batch fixed one; no view
    selection inside a file whose name already selected the view (%V)."""
    if job.named_view is not None and settings.channels.view == job.named_view:
        settings = dataclasses.replace(
            settings, channels=dataclasses.replace(settings.channels, view=None))
    if job.focus_distance is not None and settings.dof is not None:
        settings = dataclasses.replace(
            settings, dof=dataclasses.replace(settings.dof, focus_distance=float(job.focus_distance)))
    if overwrite is not None and overwrite != settings.output.overwrite:
        settings = dataclasses.replace(
            settings, output=dataclasses.replace(settings.output, overwrite=overwrite))
    return settings


# --------------------------------------------------------------------------- workers

def machine_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def plan_workers(n_frames: int, jobs: int | None = None, threads: int | None = None) -> tuple[int, int]:
    """(worker processes, kernel threads per worker): ``jobs`` (default: every core) but no
    more than there are frames, and the cores shared among them (at least one each)."""
    cores = machine_cores()
    jobs_n = max(1, min(jobs or cores, max(1, n_frames)))
    return jobs_n, threads or max(1, cores // jobs_n)


def _init_worker(threads_per_job: int) -> None:
    # Ctrl-C goes to the whole process group: the parent stops handing out frames and the
    # workers finish (and atomically write) the frame they are on instead of dying mid-frame.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Before numba is imported, so its thread pool is created at this size.
    os.environ["NUMBA_NUM_THREADS"] = str(max(1, int(threads_per_job)))
    from ..io.exr import set_io_threads
    from .memory import reuse_large_blocks

    set_io_threads(threads_per_job)
    reuse_large_blocks()   # a worker processes many frames (see ssaopost.frames.memory)


def _portable(exc: SsaoPostError) -> SsaoPostError:
    """The error itself if it survives pickling (to cross the process boundary), else a copy."""
    import pickle

    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return SsaoPostError(str(exc))


def _run_frame(job: FrameJob, settings: Settings, threads_per_job: int | None,
               keep_existing: bool | None = None) -> FrameResult:
    """Process one frame (in a worker or in-process). SsaoPostError -> FrameResult.error; so
    is any other exception (a bug, reported with its type): one frame never stops a batch.
    ``keep_existing``: finish a frame whose output exists, writing only its missing files."""
    from .._kernels._jit import threads

    s = job_settings(job, settings)
    try:
        with threads(threads_per_job):
            result = process_file(job.input, job.output, s, keep_existing=bool(keep_existing))
    except OutputExistsError as exc:
        if os.path.abspath(exc.path) != os.path.abspath(job.output):
            result = FrameResult(job.input, job.output, error=_portable(exc))
        else:  # another process (a concurrent farm task) finished this frame meanwhile
            result = FrameResult(job.input, job.output, skipped=True)
    except SsaoPostError as exc:
        result = FrameResult(job.input, job.output, error=_portable(exc))
    except Exception as exc:   # noqa: BLE001 - a bug must fail its frame, not the batch
        msg = " ".join(str(exc).split())[:300]
        err = SsaoPostError(f"{job.input}: internal error ({type(exc).__name__}: {msg}); please "
                            "report it, with the output of `ssaopost -vv apply` on this frame")
        result = FrameResult(job.input, job.output, error=err)
    result.info["frame"] = job.frame
    if job.focus_source:
        result.info["focus_source"] = job.focus_source
    return result


class _Workers:
    """A lazily created executor of ``jobs_n`` frame workers, each running its kernels on
    ``threads_per_job`` threads; subclasses say which executor. Restartable, a context manager."""

    def __init__(self, jobs_n: int, threads_per_job: int):
        self.jobs_n = jobs_n
        self.threads_per_job = threads_per_job
        self._executor = None

    def _create(self) -> cf.Executor:
        raise NotImplementedError

    @property
    def executor(self) -> cf.Executor:
        if self._executor is None:
            self._executor = self._create()
        return self._executor

    def restart(self) -> None:
        """Drop a broken executor without waiting for it (the next use makes a fresh one)."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class ThreadWorkers(_Workers):
    """Frames in threads of this process. The kernels and OpenImageIO's reads and writes
    release the GIL, so frames overlap (one frame's I/O beside another's kernels) without the
    start-up of a worker process."""

    def _create(self) -> cf.ThreadPoolExecutor:
        return cf.ThreadPoolExecutor(max_workers=self.jobs_n, thread_name_prefix="ssaopost-frame")


class WorkerPool(_Workers):
    """Spawned worker processes (crash isolation: a native crash fails only its frame).
    Spawned, not forked: numba and OpenImageIO hold threads and locks."""

    def _create(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(
            max_workers=self.jobs_n, mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker, initargs=(self.threads_per_job,))


def make_workers(jobs_n: int, threads_per_job: int, *, isolate: bool = False) -> _Workers:
    """The frame workers for ``jobs_n`` > 1: threads, or worker processes with ``isolate``."""
    return (WorkerPool if isolate else ThreadWorkers)(jobs_n, threads_per_job)


def _pool_map(pool: WorkerPool, task: Callable, items: Sequence, on_crash: Callable,
              stop: Callable = lambda r: False, first_alone: bool = False
              ) -> Iterator[tuple[int, object]]:
    """Yield (index, task(item)) in completion order, at most ``pool.jobs_n`` at a time.

    ``first_alone``: one at a time until a result without ``error`` comes back (a cold kernel
    cache: that frame compiles the kernels, with its DOF helper on a second core, and the
    others then load them instead of every worker compiling the same kernels at once).

    A dead worker breaks the pool and every frame then in flight: those are retried in a
    fresh pool one at a time, so only the frame that really kills its worker gets
    ``on_crash(item)``. Once ``stop(result)`` is true nothing new starts; frames in flight
    finish. Exceptions other than a broken pool (bugs) propagate.
    """
    pending = deque(range(len(items)))
    suspects: deque[int] = deque()
    in_flight: dict[cf.Future, int] = {}
    stopping = False

    def submit(queue: deque) -> bool:
        i = queue.popleft()
        try:
            in_flight[pool.executor.submit(task, items[i])] = i
            return True
        except BrokenProcessPool:  # broke since the last wait; its futures say which frames
            queue.appendleft(i)
            if not in_flight:
                pool.restart()
            return False

    while in_flight or (not stopping and (pending or suspects)):
        if not stopping:
            if suspects:
                if not in_flight:
                    submit(suspects)
            else:
                limit = 1 if first_alone else pool.jobs_n
                while pending and len(in_flight) < limit and submit(pending):
                    pass
        if not in_flight:
            continue
        done, _ = cf.wait(list(in_flight), return_when=cf.FIRST_COMPLETED)
        broken = []
        collect = list(done)
        for fut in collect:
            i = in_flight.pop(fut)
            try:
                res = fut.result()
            except BrokenProcessPool:
                if not broken:  # every future still in flight ends with the pool: collect them too
                    collect.extend(f for f in in_flight if f not in done)
                broken.append(i)
                continue
            yield i, res
            first_alone = first_alone and getattr(res, "error", None) is not None
            if stop(res):
                stopping = True
        if broken:
            pool.restart()
            if len(broken) == 1:
                res = on_crash(items[broken[0]])
                yield broken[0], res
                if stop(res):
                    stopping = True
            else:
                suspects.extend(sorted(broken))


def _crash_result(job: FrameJob) -> FrameResult:
    err = WorkerCrashError(job.input, "the worker process died on this frame (killed, out of "
                           "memory, or a crash in native code); try it alone with `ssaopost apply`")
    return FrameResult(job.input, job.output, error=err, info={"frame": job.frame})


# --------------------------------------------------------------------------- temporaries

def _temp_files(folders: Iterable[str]) -> dict[str, list[str]]:
    """Hidden batch temporaries per output stem (a debug image's stem ``x.ao`` counts as ``x``)."""
    found: dict[str, list[str]] = {}
    for folder in dict.fromkeys(folders):
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        for name in names:
            m = _TEMP_NAME.match(name)
            if m:
                stem = m.group("stem")
                path = os.path.join(folder, name)
                found.setdefault(stem, []).append(path)
                if stem.endswith((".ao", ".coc")):
                    found.setdefault(stem.rsplit(".", 1)[0], []).append(path)
    return found


def _remove_stale(paths: Iterable[str], started: float) -> list[str]:
    """Delete temporaries whose writer is gone (:func:`ssaopost.io.exr.temp_in_use`: a live
    writer, even a stopped one, holds a lock on its temporary; age alone says nothing) and
    that were last modified before ``started``."""
    from ..io.exr import temp_in_use

    removed = []
    for p in paths:
        try:
            if os.stat(p).st_mtime < started and not temp_in_use(p):
                os.unlink(p)
                removed.append(p)
        except FileNotFoundError:
            pass
        except OSError:  # not ours to remove (permissions): leave it, it is hidden and harmless
            pass
    return removed


# --------------------------------------------------------------------------- processing

def process_frames(jobs: Sequence[FrameJob], settings: Settings, *, jobs_n: int = 1,
                   threads_per_job: int | None = None, fail_fast: bool = False,
                   pool: WorkerPool | ThreadWorkers | None = None,
                   isolate: bool = False) -> Iterator[FrameResult]:
    """Process ``jobs``; yield one FrameResult per frame (skipped ones first).

    A frame is skipped when all its outputs exist and ``settings.output.overwrite`` is off; a
    frame with its output but a missing debug image is redone, writing only the missing files. ``jobs_n`` > 1 runs frames in
    ``pool`` (or one made here: threads, or worker processes with ``isolate``), each running
    its kernels on ``threads_per_job`` threads; ``jobs_n`` == 1 runs them one at a time here. With ``fail_fast`` no frame
    starts after the first failure (frames already running finish), so fewer results than
    jobs may come. Temporaries of a frame left by an earlier, killed batch (unlocked, modified
    before this call) are deleted when the frame is skipped or started.
    """
    started = time.time()
    overwrite = settings.output.overwrite
    folders = [os.path.dirname(os.path.abspath(j.output)) for j in jobs]
    if settings.output.debug_dir:
        folders.append(os.path.abspath(settings.output.debug_dir))
    temps = _temp_files(folders)
    todo: list[tuple[FrameJob, bool | None]] = []
    for job in jobs:
        stem_temps = temps.get(Path(job.output).stem, [])
        if overwrite:
            todo.append((job, None))
            continue
        present = [os.path.exists(p) for p in expected_outputs(job, settings)]
        if all(present):
            _remove_stale(stem_temps, started)
            yield FrameResult(job.input, job.output, skipped=True, info={"frame": job.frame})
        else:
            # output there but a debug image missing (killed between the two): redo the frame
            todo.append((job, True if present[0] else None))
    if not todo:
        return

    def failed(res):
        return fail_fast and res.error is not None

    def task_args(k):
        job, ow = todo[k]
        _remove_stale(temps.get(Path(job.output).stem, []), started)
        return job, ow

    if jobs_n <= 1 or len(todo) == 1:
        for k in range(len(todo)):
            job, ow = task_args(k)
            res = _run_frame(job, settings, threads_per_job, ow)
            yield res
            if failed(res):
                return
        return

    own_pool = pool is None
    if own_pool:
        pool = make_workers(min(jobs_n, len(todo)), threads_per_job or 1, isolate=isolate)
    task = functools.partial(_pool_task, settings=settings, threads_per_job=pool.threads_per_job)

    class _Lazy(Sequence):  # clean a frame's stale temporaries just before it is submitted
        def __len__(self):
            return len(todo)

        def __getitem__(self, k):
            return task_args(k)

    from .._kernels import needs_compiling
    from . import warmup

    # worker processes on a cold cache: the first frame compiles alone (see _pool_map)
    first_alone = isinstance(pool, WorkerPool) and needs_compiling(warmup.stages(settings))
    try:
        for _k, res in _pool_map(pool, task, _Lazy(), on_crash=lambda item: _crash_result(item[0]),
                                 stop=failed, first_alone=first_alone):
            yield res
    finally:
        if own_pool:
            pool.close()


def _pool_task(item, *, settings, threads_per_job):
    job, overwrite = item
    return _run_frame(job, settings, threads_per_job, overwrite)


# --------------------------------------------------------------------------- focus

