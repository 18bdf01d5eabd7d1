"""``ssaopost apply IN.exr -o OUT.exr``: one frame."""

from __future__ import annotations

import click

from .options import config_option, describe, pass_effect_options, settings_or_usage_error


@click.command("apply")
@click.argument("input_path", metavar="IN.exr", type=click.Path(readable=False))
@click.option("-o", "--output", "output_path", required=True, type=click.Path(readable=False),
              metavar="OUT.exr", help="Output EXR (must differ from the input).")
@pass_effect_options
@config_option
@click.pass_context
def apply_cmd(ctx, input_path, output_path, effect_kw):
    """Add AO and DOF to IN.exr and write OUT.exr (plus debug images with --debug-dir)."""
    settings = settings_or_usage_error(effect_kw)
    from ssaopost._kernels._jit import threads
    from ssaopost.errors import SettingsError, SsaoPostError
    from ssaopost.frames.pipeline import check_focus_pixel, process_file

    try:
        check_focus_pixel(input_path, settings)   # a usage error, before the input is read
    except SettingsError as exc:
        raise click.UsageError(str(exc)) from None

    obj = ctx.find_root().obj or {}
    from ssaopost._kernels import needs_compiling
    from ssaopost.frames import warmup

    # decided before process_file starts the DOF helper and said once the input is read and
    # its channels found: an input refused before that gets its one-line error alone
    say_compiling = not obj.get("quiet") and needs_compiling(warmup.stages(settings))

    def before_kernels():
        if say_compiling:
            click.echo("compiling numba kernels (first run only; cached for later runs)...",
                       err=True)
    try:
        with threads(obj.get("threads")):
            result = process_file(input_path, output_path, settings,
                                  before_kernels=before_kernels)
    except SsaoPostError as exc:
        raise click.ClickException(str(exc)) from None
    if not obj.get("quiet"):
        for w in result.warnings:
            click.echo(f"warning: {input_path}: {w}", err=True)
        click.echo(describe(result), err=True)
