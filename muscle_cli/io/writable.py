"""Can a command write its outputs? Asked before computing, so that a read-only folder is exit 2
naming the output at once, not an I/O error after the whole solve; and a write that fails anyway
(a full disk, a file-size limit) is exit 1 naming the output, not its temporary file.

`muscle_cli.io.atomic` probes each output's folder when the output is declared
(`Outputs.add`, `OutputDir`) with `probe_folder`, so every command inherits the check;
`write_failure` is the error for a write or rename that failed at the end.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from muscle_cli.errors import ComputeError


def existing_folder(path: str | os.PathLike) -> Path:
    """The folder ``path`` would be written in, or its nearest ancestor that exists (the
    writers create the missing ones)."""
    folder = Path(os.path.abspath(path)).parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    return folder


def probe_folder(folder: Path) -> str | None:
    """None if a file can be created in ``folder``, else why not: a real probe (a hidden file
    made and removed), since permissions alone say nothing for root, read-only mounts, ACLs or
    immutable folders."""
    if not folder.is_dir():
        return "not a folder"
    try:
        fd, probe = tempfile.mkstemp(prefix=".muscle-probe-", dir=folder)
    except OSError as e:
        return e.strerror or type(e).__name__
    os.close(fd)
    os.unlink(probe)
    return None


def write_failure(path: str | os.PathLike, e: OSError, option: str = "--output") -> ComputeError:
    """The exit-1 error for writing output ``path`` (declared by ``option``) that failed with
    ``e``, naming the output rather than the temporary file ``e`` names."""
    return ComputeError(f"{option} {path}: writing failed ({e.strerror or type(e).__name__}); nothing was "
                        "replaced (free space, a file-size limit (ulimit -f) or permissions?)")
