"""Options shared by every command (after rasterio's ``rio`` option decorators)."""

from __future__ import annotations

import logging

import click

from muscle_cli.io.obj import UNITS

log = logging.getLogger("muscle_cli")


def _verbosity(ctx: click.Context, param: click.Parameter, value: int) -> int:
    store = ctx.ensure_object(dict)
    store[param.name] = value
    v = store.get("verbose", 0) - store.get("quiet", 0)
    level = logging.WARNING if v < 0 else (logging.INFO if v == 0 else logging.DEBUG if v == 1 else 5)
    if v <= -2:
        level = logging.ERROR
    name = ctx.command_path
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter(f"{name}: %(message)s"))
    log.handlers[:] = [handler]
    log.setLevel(level)
    log.propagate = False
    return value


verbose_opt = click.option("-v", "--verbose", count=True, expose_value=False, is_eager=True,
                           callback=_verbosity, help="More messages (repeatable).")
quiet_opt = click.option("-q", "--quiet", count=True, expose_value=False, is_eager=True,
                         callback=_verbosity, help="Fewer messages (repeatable).")
overwrite_opt = click.option("--overwrite", is_flag=True, default=False,
                             help="Replace existing output files (never an input).")
# default None, so that a command can tell "not given" (follow a VTU's own units marker, else m)
# from an explicit "m" (which a VTU marked in another unit contradicts: exit 2)
units_opt = click.option("--units", type=click.Choice(list(UNITS)), default=None,
                         help="Length unit of the mesh files; converted to metres inside and back on write. "
                              "Default: what a VTU input says (its field data 'units'), else m.")
report_opt = click.option("--report", "report_path", type=click.Path(dir_okay=False), default=None,
                          help="Write a JSON report of the run here.")
preview_opt = click.option("--preview", "preview_path", type=click.Path(dir_okay=False), default=None,
                           help="Render a PNG preview here (off-screen).")
output_opt = click.option("-o", "--output", "output", type=click.Path(dir_okay=False), required=True,
                          help="Output file.")


def common(f):
    """-v/-q on every command."""
    return verbose_opt(quiet_opt(f))
