"""Subcommands that are designed (DESIGN §3) but not built yet.

They show their planned usage in ``--help`` and, when run, say so and exit 2 without writing
anything: no fake output.
"""

from __future__ import annotations

import sys

import click


def planned(name: str, usage: str, summary: str, issue: int) -> click.Command:
    @click.command(name=name, context_settings={"ignore_unknown_options": True, "allow_extra_args": True,
                                                "help_option_names": ["-h", "--help"]},
                   help=f"{summary}\n\nNOT BUILT YET (issue #{issue}). Planned usage:\n\n\b\n  {usage}",
                   add_help_option=True)
    @click.pass_context
    def cmd(ctx: click.Context) -> None:
        click.echo(f"muscle {name}: not built yet (issue #{issue}); nothing was done", err=True)
        sys.exit(2)

    return cmd
