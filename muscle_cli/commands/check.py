"""`muscle check FILE...`: validate inputs and print a one-screen summary of each.

An adapter: options -> `CheckConfig` -> `muscle_cli.workflows.check.check`, each file's summary
printed as soon as it is checked. Exit 2 on the first invalid file, so CI jobs can use it as a gate.
"""

from __future__ import annotations

import click

from muscle_cli.commands.options import FilePath, common, units_opt


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("files", nargs=-1, required=True, type=FilePath(dir_okay=False))
@click.option("--cage", "cage_path", type=FilePath(dir_okay=False), default=None,
              help="Evaluate constraint selectors on this cage and print how many nodes each picks.")
@click.option("--allow-open", is_flag=True, help="Accept open surfaces (default: surfaces must be closed manifolds).")
@units_opt
@common
def command(files: tuple[str, ...], cage_path: str | None, allow_open: bool, units: str) -> None:
    """Validate input files and print a one-screen summary of each.

    Exits 2 on the first invalid file with a one-line message naming the file, the field and
    what was expected. A VTU is read in the units its field data 'units' gives (a different
    --units is an error); a mesh whose size is not a body part's (1 mm to 10 m) in the units it
    is read in is warned about, with the --units that would fit.

    \b
    Examples:
      muscle check sample_data/biceps.obj sample_data/humerus.obj
      muscle check sample_data/place_biceps.json
      muscle check --units cm maya_export.obj
    """
    from muscle_cli.workflows.check import CheckConfig, check

    check(files, CheckConfig(allow_open=allow_open, units=units), cage=cage_path,
          each=lambda fc: click.echo("\n".join(fc.lines)))
