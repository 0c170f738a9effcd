"""The ``muscle`` command: a click group whose subcommands are imported only when run.

``muscle --help`` lists every subcommand from the table below without importing any of them
(numba, vtk and pyvista stay out of start-up). Errors: `MuscleError` subclasses become one line
on stderr, ``muscle COMMAND: error: MESSAGE``, and the exit code of the error (2 bad input, 1
failure while computing); click's own usage errors exit 2, in the same one-line form with the
usage after the message.
"""

from __future__ import annotations

import importlib
import os
import sys

import click

from muscle_cli import __version__

# name -> (module, one-line help). Modules define ``command`` (a click.Command).
COMMANDS: dict[str, tuple[str, str]] = {
    "check": ("muscle_cli.commands.check", "Validate input files (meshes, cages, constraints, activation, specs)."),
    "tetra": ("muscle_cli.commands.tetra", "Tet cage, embedded render mesh, fibre field and tendon/belly regions."),
    "place": ("muscle_cli.commands.place", "Physics-based placement against bones and other muscles."),
    "brush": ("muscle_cli.commands.brush", "Scripted, deterministic sculpt brush on an OBJ."),
    "sculpt-resolve": ("muscle_cli.commands.sculpt_resolve", "Stop sculpted vertices at the first collider hit."),
    "wrap": ("muscle_cli.commands.wrap", "Carry cage nodes and fibres to a new sculpted rest shape."),
    "simulate": ("muscle_cli.commands.simulate", "Contraction with the transversely isotropic muscle material."),
    "run": ("muscle_cli.commands.run", "Run a validated YAML pipeline of steps."),
    "stability": ("muscle_cli.commands.stability", "The stiff/extreme stability matrix: every case labelled honestly."),
    "study": ("muscle_cli.commands.study", "Error against run time over solver settings."),
    "warmup": ("muscle_cli.commands.warmup", "Compile the numba kernels into numba's cache ahead of the first run."),
}


class LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        if name not in COMMANDS:
            return None
        module, _ = COMMANDS[name]
        return importlib.import_module(module).command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        # The one-line help comes from the table, so listing imports nothing.
        with formatter.section("Commands"):
            formatter.write_dl([(n, h) for n, (_, h) in COMMANDS.items()])


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="muscle")
def cli() -> None:
    """muscle: simulation-ready FEM muscles from template meshes, in batch.

    Every command reads and writes files (OBJ surfaces, VTU tet cages, JSON constraints and
    reports); units are SI inside (m, kg, s, Pa), with --units for centimetre or millimetre
    meshes (a VTU we wrote says its own unit, which later commands follow).
    Exit codes: 0 ok, 2 bad usage or input, 1 failure while computing.
    """


PARENT_ENV = "MUSCLE_CLI_PARENT_PID"  # set by muscle run for its steps: die with the runner


def _die_with_parent() -> None:
    """A step of `muscle run` (``MUSCLE_CLI_PARENT_PID`` set) gets SIGKILL when the runner dies
    (Linux prctl PR_SET_DEATHSIG), so a ``kill -9`` of the runner does not leave it writing
    outputs later; if the runner is already gone, exit now. Done here rather than in a Popen
    preexec_fn, which is unsafe in the runner's threads. The variable is removed, so the step's
    own subprocesses are not tied to the wrong parent."""
    import os

    want = os.environ.pop(PARENT_ENV, "")
    if not want.isdigit() or not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)   # PR_SET_DEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != int(want):          # the runner died before the prctl: nobody to write for
        os.kill(os.getpid(), signal.SIGKILL)


def _on_signal(signum, frame):
    import signal

    signal.signal(signum, signal.SIG_IGN)  # one is enough: let the cleanup run
    from muscle_cli.errors import Terminated

    raise Terminated(signum)


def _install_signal_handlers() -> dict:
    """SIGTERM and SIGHUP unwind like Ctrl-C (temps are removed on the way out). Returns the
    previous handlers, which `main` puts back (it also runs inside tests)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}
    old = {}
    for s in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(s) in (signal.SIG_DFL, None):
            old[s] = signal.signal(s, _on_signal)
    return old


def _interrupted(prog: str, e: KeyboardInterrupt) -> None:
    """Exit after Ctrl-C (130) or SIGTERM/SIGHUP (128 + the signal), the temps already removed."""
    import signal

    from muscle_cli.errors import Terminated

    if isinstance(e, Terminated):
        click.echo(f"{prog}: terminated by {signal.Signals(e.signum).name}; temporary files removed", err=True)
        sys.exit(128 + e.signum)
    click.echo(f"{prog}: interrupted; temporary files removed", err=True)
    sys.exit(130)


def click_error_line(prog: str, e: click.ClickException) -> str:
    """click's error as one line, like ours: ``muscle place: error: Invalid value for '--dt': ...
    (usage: muscle place [OPTIONS] CAGE.vtu; see muscle place --help)``. click's own format is a
    "Usage:" block over several lines, which breaks scripts that grep stderr."""
    msg = " ".join(e.format_message().split())
    msg = msg[:-1] if msg.endswith(".") else msg
    ctx = getattr(e, "ctx", None)
    if ctx is None:
        return f"{prog}: error: {msg}"
    usage = " ".join(ctx.get_usage().split()).removeprefix("Usage: ")
    return f"{ctx.command_path}: error: {msg} (usage: {usage}; see {ctx.command_path} --help)"


def main(argv: list[str] | None = None) -> None:
    import signal

    from muscle_cli.errors import MuscleError

    args = sys.argv[1:] if argv is None else argv
    sub = next((a for a in args if not a.startswith("-")), "")
    prog = f"muscle {sub}".strip()
    _die_with_parent()
    if os.environ.get("MUSCLE_RECORD_KERNELS"):   # `make kernels`: the kernels this run compiles
        from muscle_cli.warmup import record_at_exit

        record_at_exit()
    old = _install_signal_handlers()
    try:
        rv = cli.main(args=args, prog_name="muscle", standalone_mode=False)
    except MuscleError as e:
        click.echo(f"{prog}: error: {e.message}", err=True)
        sys.exit(e.exit_code)
    except click.exceptions.Exit as e:
        sys.exit(e.exit_code)
    except click.Abort as e:
        cause = e.__cause__ or e.__context__       # click turns Ctrl-C (and our SIGTERM) into Abort
        if isinstance(cause, KeyboardInterrupt):
            _interrupted(prog, cause)
        click.echo(f"{prog}: aborted", err=True)
        sys.exit(1)
    except click.exceptions.NoArgsIsHelpError as e:  # bare "muscle": the help, as click shows it
        e.show()
        sys.exit(e.exit_code)
    except click.ClickException as e:
        click.echo(click_error_line(prog, e), err=True)
        sys.exit(e.exit_code)
    except KeyboardInterrupt as e:
        _interrupted(prog, e)
    except Exception as e:  # a bug: say so in one line, show the traceback only with -v
        if "-v" in args or "--verbose" in args:
            raise
        click.echo(f"{prog}: internal error: {type(e).__name__}: {' '.join(str(e).split())} (rerun with -v for the traceback)",
                   err=True)
        sys.exit(1)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
