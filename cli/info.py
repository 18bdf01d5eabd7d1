"""``ssaopost info FILE [--json]``: parts, views, channels, roles, camera and what apply needs."""

from __future__ import annotations

import json

import click


@click.command("info")
@click.argument("input_path", metavar="FILE.exr", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the description as JSON.")
@click.option("--view", metavar="NAME", help="Multi-view files: the view to describe.")
@click.option("--camera", "camera_file", type=click.Path(dir_okay=False),
              metavar="FILE.json|SHOT.usd[:/PRIM]", help="Camera sidecar or USD camera, as for apply.")
@click.option("--fov", "fov_deg", type=float, metavar="DEG", help="As for apply.")
@click.option("--focal-length", "focal_length_mm", type=float, metavar="MM", help="As for apply.")
@click.option("--sensor-width", "sensor_width_mm", type=float, metavar="MM", help="As for apply.")
@click.option("--depth-kind", type=click.Choice(["planar", "radial", "ndc", "inverse"]),
              help="As for apply.")
@click.option("--normal-space", type=click.Choice(["auto", "camera", "world"]),
              help="As for apply.")
@click.option("--near", type=float, help="As for apply.")
@click.option("--far", type=float, help="As for apply.")
def info_cmd(input_path, as_json, view, **camera_kw):
    """Describe FILE.exr: parts, views, channels and pixel types, windows, detected roles,
    camera values and where each came from, depth kind, normal space, and what apply needs."""
    from .options import settings_or_usage_error

    kw = {k: v for k, v in camera_kw.items() if v is not None}
    kw["view"] = view
    settings = settings_or_usage_error(kw)
    from ssaopost.errors import SsaoPostError
    from ssaopost.frames.info import describe_file, format_text

    try:
        d = describe_file(input_path, settings)
    except SsaoPostError as exc:
        raise click.ClickException(str(exc)) from None
    if as_json:
        click.echo(json.dumps(d, indent=2, default=str))
    else:
        click.echo(format_text(d))
