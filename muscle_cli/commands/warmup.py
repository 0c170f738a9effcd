"""`muscle warmup`: compile the numba kernels into numba's cache before the first real run."""

from __future__ import annotations

import click

from muscle_cli.commands.options import common


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=2, show_default=True,
              help="Compile in this many processes (numba compiles on one core each).")
@common
def command(jobs):
    """Compile every numba kernel the commands use (the recorded argument types) into numba's
    on-disk cache, so the first run on a fresh install or farm node does not pay for it. The
    cache is next to the installed modules, or under NUMBA_CACHE_DIR when that is set (a
    read-only install needs it). `make setup` runs this.

    \b
    Examples:
      muscle warmup
      NUMBA_CACHE_DIR=/shared/numba-cache muscle warmup -j 8
    """
    from muscle_cli.warmup import warm

    res = warm(jobs)
    click.echo(f"numba kernels: {res['signatures']} signatures compiled or already cached in "
               f"{res['seconds']:.1f} s ({res['jobs']} processes)"
               + (f"; {res['kernels_gone']} recorded kernels no longer exist" if res["kernels_gone"] else ""))
