"""``ssaopost batch INPUT... -o OUTDIR``: many frames, in parallel, resumable, farm-friendly.

Thin: parse, build the settings (the same options as ``apply``), hand the frames to
:mod:`ssaopost.frames.batch`, draw the progress bar and report. See :mod:`ssaopost_cli.report` for
the exit codes.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time

import click

from .options import config_option, describe, pass_effect_options, settings_or_usage_error
from .progress import PROGRESS_MODES, Progress, resolve_mode
from .report import EXIT_CODES_HELP, Report


def _library_parser(module, name):
    """Option callback running the parser ``name`` of ``ssaopost.frames.<module>``; its
    SettingsError -> exit 2."""
    def convert(ctx, param, value):
        if value is None:
            return None
        import importlib

        from ssaopost.errors import SettingsError

        try:
            return getattr(importlib.import_module(f"ssaopost.frames.{module}"), name)(str(value))
        except SettingsError as exc:
            raise click.BadParameter(str(exc), ctx=ctx, param=param) from None
    return convert


@click.command("batch", epilog=EXIT_CODES_HELP)
@click.argument("inputs", nargs=-1, required=True, metavar="INPUT...")
@click.option("-o", "--output-dir", required=True, type=click.Path(file_okay=False), metavar="OUTDIR",
              help="Output folder (created if missing); outputs keep the input file names.")
@click.option("--frames", callback=_library_parser("sequence", "parse_frames"), metavar="RANGE",
              help="Frames to make, e.g. 1001-1100, 1001-1100x2, 1,5,9-12. Expands sequence "
                   "patterns (shot.####.exr, shot.@@@@.exr, shot.%04d.exr, shot.$F4.exr); "
                   "filters other inputs by the number in their names. Default: the files that "
                   "exist.")
@click.option("--chunk", callback=_library_parser("sequence", "parse_chunk"), metavar="K/N",
              help="Only the K-th of N equal, contiguous parts of the frames (one farm task).")
@click.option("-j", "--jobs", type=click.IntRange(1, None), metavar="N",
              help="Frames in parallel (default: one per core), in threads of this process; "
                   "the cores are shared among them for the kernels.")
@click.option("--isolate", is_flag=True, default=None,
              help="Run the parallel frames in separate worker processes instead: a crash in "
                   "native code (a library reading a broken file) then fails only that frame. "
                   "Each worker costs about a second of start-up.")
@click.option("--fail-fast", is_flag=True, default=None,
              help="Stop at the first failed frame (frames already running finish).")
@click.option("--focus-smoothing", callback=_library_parser("focus", "parse_focus_smoothing"),
              metavar="median[:N]|ema[:W]|none",
              help="Autofocus over a sequence without flicker: a temporal median over N frames "
                   "(odd, default 5) or a zero-lag exponential filter of weight W (default 0.3) "
                   "of the per-frame autofocus distances, from a quick first pass.")
@click.option("--focus-curve", type=click.Path(exists=True, dir_okay=False), metavar="FILE.csv",
              help="Focus pull: rows FRAME,DISTANCE (scene units), linearly interpolated, held "
                   "before the first and after the last key.")
@click.option("-q", "--quiet", is_flag=True, default=None,
              help="No progress bar or summary; failed frames are still reported.")
@click.option("--progress", type=click.Choice(PROGRESS_MODES), default=None,
              help="How progress is shown: a bar on stderr, plain lines on stderr, Open Job "
                   "Description lines on stdout (openjd_progress: N, openjd_status: ..., "
                   "openjd_fail: ... per failed frame), or none. Default auto: openjd inside an "
                   "OpenJD session (OPENJD_SESSION_WORKING_DIR set), a bar on a terminal, else "
                   "lines. -q hides the bar and lines, never the openjd lines.")
@pass_effect_options
@config_option
@click.pass_context
def batch_cmd(ctx, inputs, output_dir, frames, chunk, jobs, isolate, fail_fast, focus_smoothing,
              focus_curve, quiet, progress, effect_kw):
    """Add AO and DOF to many frames: INPUT is a file, a folder (its *.exr), a glob or a
    sequence pattern (shot.####.exr, shot.@@@@.exr, shot.%04d.exr, shot.$F4.exr with --frames;
    shot.%V.####.exr with --view left for one file per view). Outputs keep the input names
    inside OUTDIR; existing outputs are skipped (resume) unless --overwrite."""
    settings = settings_or_usage_error(effect_kw)
    from ssaopost.errors import SettingsError, SsaoPostError
    from ssaopost.frames import batch, focus, sequence

    try:
        focus.check_focus_options(settings, focus_smoothing, focus_curve)
    except SettingsError as exc:
        raise click.UsageError(str(exc)) from None
    obj = ctx.find_root().obj or {}
    quiet = bool(quiet or obj.get("quiet"))
    verbose = obj.get("verbose", 0)
    started = time.perf_counter()
    try:
        all_jobs = batch.plan_jobs(inputs, output_dir, frames=frames, view=settings.channels.view)
        jobs_list = sequence.select_chunk(all_jobs, *chunk) if chunk else all_jobs
        batch.prepare_output_dir(output_dir)
        if settings.output.debug_dir:
            from ssaopost.frames.pipeline import prepare_debug_dir

            prepare_debug_dir(settings.output.debug_dir)
            batch.check_outputs_are_not_inputs(all_jobs, settings)
        curve = focus.read_focus_curve(focus_curve) if focus_curve else None
    except SsaoPostError as exc:  # fatal before any frame: exit 1 (EXIT_FATAL)
        raise click.ClickException(str(exc)) from None
    jobs_n, threads = batch.plan_workers(len(jobs_list), jobs, obj.get("threads"))
    report = Report(total=len(jobs_list))
    shown = Progress(resolve_mode(progress, quiet=quiet), len(jobs_list))
    try:
        _run(jobs_list, all_jobs, settings, curve, focus_smoothing, jobs_n, threads,
             bool(isolate), fail_fast, quiet, verbose, report, shown)
    except KeyboardInterrupt:
        report.interrupted = True
    finally:
        shown.close()
    report.elapsed_s = time.perf_counter() - started
    if not quiet or report.interrupted:
        click.echo(str(report), err=True)
    if shown.mode == "openjd":
        shown.status(str(report).splitlines()[0])
    ctx.exit(report.return_code)


def _run(jobs_list, all_jobs, settings, curve, smoothing, jobs_n, threads, isolate, fail_fast,
         quiet, verbose, report, shown):
    from tqdm import tqdm

    from ssaopost._kernels import needs_compiling
    from ssaopost.frames import batch, warmup
    from ssaopost.frames.memory import reuse_large_blocks

    reuse_large_blocks()   # many frames: each reuses the last one's frame-sized buffers

    def say(line):
        tqdm.write(line, file=sys.stderr)

    where = " (worker processes)" if isolate and jobs_n > 1 else ""
    plan = (f"{len(jobs_list)} frames, {jobs_n} job{'s' if jobs_n > 1 else ''}{where} x "
            f"{threads} kernel thread{'s' if threads > 1 else ''}")
    compiling = bool(jobs_list) and needs_compiling(warmup.stages(settings))
    if not quiet:
        say(plan)
        if compiling:
            say("compiling numba kernels (first run only; cached for later runs)...")
    if shown.mode == "openjd":
        shown.start(plan)
        if compiling:
            shown.status("compiling numba kernels (first run only)")
    pool = batch.make_workers(jobs_n, threads, isolate=isolate) if jobs_n > 1 else None
    # (on a cold cache the first frame's process_file starts the DOF helper; see warmup)
    _frames(jobs_list, all_jobs, settings, curve, smoothing, jobs_n, threads, fail_fast, quiet,
            verbose, report, pool, say, shown)


def _frames(jobs_list, all_jobs, settings, curve, smoothing, jobs_n, threads, fail_fast, quiet,
            verbose, report, pool, say, shown):
    from tqdm import tqdm
    from tqdm.contrib.logging import logging_redirect_tqdm

    from ssaopost.errors import SsaoPostError
    from ssaopost.frames import batch, focus

    with logging_redirect_tqdm(), (pool if pool is not None else contextlib.nullcontext()):
        if (smoothing is not None or curve is not None) and jobs_list:
            if smoothing is not None:
                shown.status("focus pass (reading each frame's autofocus distance)")
            with tqdm(total=None, desc="focus pass", unit="frame", file=sys.stderr,
                      disable=shown.mode != "bar" or curve is not None, leave=False) as fbar:
                try:
                    jobs_list = focus.assign_focus(jobs_list, settings, smoothing=smoothing,
                                                   curve=curve, all_jobs=all_jobs, jobs_n=jobs_n,
                                                   pool=pool, progress=fbar.update)
                except SsaoPostError as exc:  # e.g. a frame without a number for the curve
                    raise click.ClickException(str(exc)) from None
        seen_warnings = set()
        shown.open_bar()
        for result in batch.process_frames(jobs_list, settings, jobs_n=jobs_n,
                                           threads_per_job=threads, fail_fast=bool(fail_fast),
                                           pool=pool):
            line = report.done(result)
            if line:
                say(line)
            elif not quiet:
                name = os.path.basename(result.input)
                for w in result.warnings:
                    if w not in seen_warnings:
                        seen_warnings.add(w)
                        say(f"warning: {name}: {w} (shown once)")
                if verbose and not result.skipped:
                    say(describe(result))
            shown.frame(failed_line=line[len("failed: "):] if line else None)

