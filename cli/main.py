"""``ssaopost``: the command group. Importing this module imports neither numba nor OpenImageIO
(``ssaopost`` itself loads its functions on first use)."""

from __future__ import annotations

import logging
import sys

import click

import ssaopost

from .apply import apply_cmd
from .batch import batch_cmd
from .bench import bench_cmd


def _show_versions(ctx, param, value):
    if not value or ctx.resilient_parsing:
        return
    from ssaopost._versions import versions_text

    click.echo(versions_text())
    ctx.exit()


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(ssaopost.__version__, prog_name="ssaopost")
@click.option("--show-versions", is_flag=True, expose_value=False, is_eager=True,
              callback=_show_versions, help="Print library versions (for bug reports) and exit.")
@click.option("--threads", type=click.IntRange(1, None), default=None,
              help="Kernel threads per process (default: all cores).")
@click.option("-v", "--verbose", count=True, help="More log output (-vv: tracebacks).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors.")
@click.pass_context
def cli(ctx, threads, verbose, quiet):
    """Ambient occlusion and depth of field for EXR renders (colour, depth, normals)."""
    ctx.ensure_object(dict)
    ctx.obj.update(threads=threads, verbose=verbose, quiet=quiet)
    level = logging.ERROR if quiet else (logging.INFO if verbose else logging.WARNING)
    logging.basicConfig(level=level, format="%(message)s", stream=sys.stderr)


cli.add_command(apply_cmd)
from .info import info_cmd  # noqa: E402

cli.add_command(info_cmd)
cli.add_command(batch_cmd)
cli.add_command(bench_cmd)
from .farm import farm_template_cmd  # noqa: E402

cli.add_command(farm_template_cmd)


def main():
    cli(prog_name="ssaopost")


if __name__ == "__main__":  # pragma: no cover
    main()
