"""Focus over a sequence: a temporal filter of each frame's autofocus distance
(``--focus-smoothing``) or keyed distances (``--focus-curve``), fixed before the frames run.
"""

from __future__ import annotations

import bisect
import csv
import dataclasses
import functools
import math
import os
import warnings
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..errors import InputError, SettingsError, SsaoPostError, SsaoPostWarning
from ..settings import Settings
from .batch import FrameJob, ThreadWorkers, WorkerPool, _pool_map, job_settings

# Default median window (frames) and exponential weight of --focus-smoothing: a 5-frame median
# removes single-frame autofocus jumps at 24 fps (~0.2 s) without visibly delaying a real cut.
DEFAULT_MEDIAN_WINDOW = 5


DEFAULT_EMA_ALPHA = 0.3


# The exponential filter is truncated where the weight of further frames falls below this, so
# a farm chunk reads only nearby frames yet gets the same focus (to 1e-4) as a full pass.
EMA_TAIL = 1e-4


@dataclass(frozen=True)
class FocusSmoothing:
    """``median`` over ``window`` frames, or a zero-phase exponential filter of weight ``alpha``."""

    kind: str
    window: int = DEFAULT_MEDIAN_WINDOW
    alpha: float = DEFAULT_EMA_ALPHA

    def reach(self) -> int:
        """How many neighbouring frames on each side affect one frame's smoothed focus."""
        if self.kind == "median":
            return self.window // 2
        if self.alpha >= 1.0:
            return 0
        return int(math.ceil(math.log(EMA_TAIL) / math.log(1.0 - self.alpha)))


def parse_focus_smoothing(text: str | None) -> FocusSmoothing | None:
    """``median``, ``median:7``, ``ema``, ``ema:0.2`` or ``none`` (None)."""
    if text is None:
        return None
    kind, _, arg = str(text).strip().lower().partition(":")
    if kind in ("", "none", "off"):
        return None
    try:
        if kind == "median":
            window = int(arg) if arg else DEFAULT_MEDIAN_WINDOW
            if window < 1 or window % 2 == 0:
                raise ValueError
            return FocusSmoothing("median", window=window)
        if kind in ("ema", "exp", "exponential"):
            alpha = float(arg) if arg else DEFAULT_EMA_ALPHA
            if not 0.0 < alpha <= 1.0:
                raise ValueError
            return FocusSmoothing("ema", alpha=alpha)
    except ValueError:
        pass
    raise SettingsError("--focus-smoothing", text, "expected median[:ODD_FRAMES] (e.g. median:5), "
                        "ema[:WEIGHT] with 0 < WEIGHT <= 1 (e.g. ema:0.3), or none")


def smooth_focus(distances: Sequence[float | None], smoothing: FocusSmoothing) -> list[float | None]:
    """Temporal filter over a sequence's focus distances (None entries, failed frames, are
    left out and stay None). Works on 1/distance, in which the blur is linear (inf -> 0)."""
    idx = [i for i, d in enumerate(distances) if d is not None]
    out: list[float | None] = [None] * len(distances)
    if not idx:
        return out
    with np.errstate(divide="ignore"):
        inv = 1.0 / np.asarray([distances[i] for i in idx], np.float64)
    n = inv.size
    if smoothing.kind == "median":
        r = smoothing.window // 2
        sm = np.array([np.median(inv[max(0, i - r):i + r + 1]) for i in range(n)])
    else:
        a = smoothing.alpha
        fwd = np.empty(n)
        fwd[0] = inv[0]
        for i in range(1, n):
            fwd[i] = a * inv[i] + (1.0 - a) * fwd[i - 1]
        sm = np.empty(n)
        sm[-1] = fwd[-1]
        for i in range(n - 2, -1, -1):  # backward pass: no lag (zero phase)
            sm[i] = a * fwd[i] + (1.0 - a) * sm[i + 1]
    with np.errstate(divide="ignore"):
        back = 1.0 / sm
    for k, i in enumerate(idx):
        out[i] = float(back[k])
    return out


@dataclass(frozen=True)
class FocusSample:
    """A frame's focus from the first pass: distance and source, or the reason it failed."""

    distance: float | None
    source: str
    error: str | None = None


def frame_focus(input_path, settings: Settings) -> FocusSample:
    """The focus ``apply`` would use for this frame (focus pixel, header, centre autofocus)."""
    # The same reading steps as process_file.
    from ..dof.optics import resolve_focus
    from ..io.usd_camera import with_stage_units
    from .pipeline import display_centre, read_frame

    try:
        settings = with_stage_units(settings)   # as process_file does
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SsaoPostWarning)  # the main pass reports them
            _image, _roles, header, frame, camera = read_frame(input_path, settings)
            distance, source = resolve_focus(frame.depth_view, camera, settings.dof,
                                             header.get("focus_distance"), display_centre(frame))
        return FocusSample(float(distance), source)
    except SsaoPostError as exc:
        return FocusSample(None, "error", str(exc))


def _focus_task(job: FrameJob, *, settings: Settings) -> FocusSample:
    return frame_focus(job.input, job_settings(job, settings))


def focus_first_pass(jobs: Sequence[FrameJob], settings: Settings, *, jobs_n: int = 1,
                     pool: WorkerPool | ThreadWorkers | None = None,
                     progress: Callable[[int], None] | None = None) -> list[FocusSample]:
    """Each frame's unsmoothed focus, reading its depth (in workers when ``jobs_n`` > 1)."""
    samples: list[FocusSample | None] = [None] * len(jobs)
    if jobs_n <= 1 or len(jobs) <= 1:
        for k, job in enumerate(jobs):
            samples[k] = frame_focus(job.input, job_settings(job, settings))
            if progress:
                progress(1)
        return samples  # type: ignore[return-value]
    own_pool = pool is None
    if own_pool:
        pool = ThreadWorkers(min(jobs_n, len(jobs)), 1)
    task = functools.partial(_focus_task, settings=settings)
    try:
        for k, sample in _pool_map(pool, task, list(jobs),
                                   on_crash=lambda job: FocusSample(None, "error", "worker died")):
            samples[k] = sample
            if progress:
                progress(1)
    finally:
        if own_pool:
            pool.close()
    return samples  # type: ignore[return-value]


def read_focus_curve(path) -> list[tuple[float, float]]:
    """Keys (frame, distance) from a CSV of two columns; a header row, blank lines and
    ``#`` comments are allowed; ``inf`` focuses at infinity. Raises :class:`InputError`."""
    path = os.fspath(path)
    keys: dict[float, float] = {}
    if os.path.exists(path) and not os.path.isfile(path):   # a FIFO would block the read
        raise InputError(path, "the focus curve is not a regular file")
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise InputError(path, f"cannot read the focus curve: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise InputError(path, "the focus curve is not a UTF-8 text file") from None
    for line_no, row in enumerate(rows, 1):
        cells = [c.strip() for c in row]
        if not cells or not any(cells) or cells[0].startswith("#"):
            continue
        try:
            frame, distance = float(cells[0]), float(cells[1])
        except (ValueError, IndexError):
            if not keys and line_no == 1:  # a header such as "frame,distance"
                continue
            raise InputError(path, f"line {line_no}: expected FRAME,DISTANCE, got {','.join(row)!r}") from None
        if not math.isfinite(frame) or not distance > 0 or math.isnan(distance):
            raise InputError(path, f"line {line_no}: needs a finite frame and a distance > 0")
        if frame in keys:
            raise InputError(path, f"line {line_no}: frame {frame:g} appears twice")
        keys[frame] = distance
    if not keys:
        raise InputError(path, "the focus curve has no FRAME,DISTANCE rows")
    return sorted(keys.items())


def focus_from_curve(curve: Sequence[tuple[float, float]], frame: float) -> float:
    """Linear interpolation between keys (in 1/distance next to an ``inf`` key), held flat
    before the first and after the last key."""
    frames = [k[0] for k in curve]
    i = bisect.bisect_right(frames, frame)
    if i == 0:
        return curve[0][1]
    if i == len(curve):
        return curve[-1][1]
    (f0, d0), (f1, d1) = curve[i - 1], curve[i]
    t = (frame - f0) / (f1 - f0)
    if math.isinf(d0) or math.isinf(d1):
        inv = (1.0 - t) / d0 + t / d1
        return math.inf if inv <= 0.0 else 1.0 / inv
    return d0 + t * (d1 - d0)


def check_focus_options(settings: Settings, smoothing: FocusSmoothing | None, curve) -> None:
    """Refuse combinations with nothing to do (raises :class:`SettingsError`)."""
    if smoothing is None and curve is None:
        return
    option = "--focus-smoothing" if smoothing is not None else "--focus-curve"
    if smoothing is not None and curve is not None:
        raise SettingsError("--focus-smoothing", smoothing.kind, "cannot be combined with "
                            "--focus-curve (the curve already gives every frame's focus)")
    if settings.dof is None:
        raise SettingsError(option, smoothing.kind if smoothing else str(curve), "needs DOF (drop --no-dof)")
    if settings.dof.focus_distance is not None:
        raise SettingsError(option, smoothing.kind if smoothing else str(curve),
                            "cannot be combined with --focus-distance (a fixed focus)")


def assign_focus(jobs: Sequence[FrameJob], settings: Settings, *,
                 smoothing: FocusSmoothing | None = None, curve=None,
                 all_jobs: Sequence[FrameJob] | None = None, jobs_n: int = 1,
                 pool: WorkerPool | ThreadWorkers | None = None,
                 progress: Callable[[int], None] | None = None) -> list[FrameJob]:
    """``jobs`` with their focus fixed by ``curve`` (keys from :func:`read_focus_curve`) or by
    ``smoothing`` over the sequence ``all_jobs`` (default ``jobs``; a farm chunk passes the
    whole sequence so that every chunk smooths alike). The first pass reads only the frames
    within the filter's reach of ``jobs``. Frames from the header's focus keep it; frames
    whose first pass failed keep no override (they fail again in the main pass).
    """
    check_focus_options(settings, smoothing, curve)
    if curve is not None:
        out = []
        for job in jobs:
            if job.frame is None:
                raise InputError(job.input, "has no frame number in its name, which --focus-curve needs")
            out.append(dataclasses.replace(job, focus_distance=focus_from_curve(curve, job.frame),
                                           focus_source="curve"))
        return out
    if smoothing is None or not jobs:
        return list(jobs)
    sequence = list(all_jobs) if all_jobs is not None else list(jobs)
    where = {j.input: k for k, j in enumerate(sequence)}
    missing = [j.input for j in jobs if j.input not in where]
    if missing:
        raise InputError(missing[0], "is not part of the sequence given for focus smoothing")
    lo = min(where[j.input] for j in jobs)
    hi = max(where[j.input] for j in jobs)
    reach = smoothing.reach()
    window = sequence[max(0, lo - reach):hi + reach + 1]
    samples = focus_first_pass(window, settings, jobs_n=jobs_n, pool=pool, progress=progress)
    smoothable = [s.distance if s.source not in ("header", "error") else None for s in samples]
    smoothed = smooth_focus(smoothable, smoothing)
    by_input = {}
    for job, sample, value in zip(window, samples, smoothed):
        if sample.source == "header":
            by_input[job.input] = (sample.distance, "header")
        elif value is not None:
            by_input[job.input] = (value, f"{smoothing.kind} smoothed")
    out = []
    for job in jobs:
        if job.input in by_input:
            d, src = by_input[job.input]
            out.append(dataclasses.replace(job, focus_distance=d, focus_source=src))
        else:
            out.append(job)
    return out
