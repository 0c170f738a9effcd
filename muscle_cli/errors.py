"""The two kinds of failure a command reports, and their exit codes.

``InputError`` (exit 2): bad usage or bad input, found before or while reading. The message is
one line naming the file, the field and what was expected.
``ComputeError`` (exit 1): a failure while computing (a solver that did not converge, an I/O error
while writing). The message says where and how badly.
"""

from __future__ import annotations


class MuscleError(Exception):
    """Base class; ``exit_code`` is what the CLI exits with."""

    exit_code = 1

    def __init__(self, message: str):
        # One line only: a multi-line message would break shell scripts that grep stderr.
        super().__init__(" ".join(str(message).split()))

    @property
    def message(self) -> str:
        return self.args[0]


class InputError(MuscleError):
    """Bad usage or bad input (exit 2)."""

    exit_code = 2


class ComputeError(MuscleError):
    """A failure while computing (exit 1)."""

    exit_code = 1


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised like Ctrl-C's KeyboardInterrupt so that every cleanup path (temp
    files and folders) runs; the CLI exits 128 + the signal number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum
