"""Atomic, non-destructive output.

Every command declares all of its outputs before it computes anything (`Outputs.add`), so an
existing file without ``--overwrite`` or an output that names an input fails at once, not after a
ten-minute solve. Each output is written to a temporary file in the same folder (same suffix, so
format-by-suffix writers still work) and only renamed into place by `Outputs.commit` once every
output of the step has been written: a failed step leaves no half-written file and the previous
outputs intact.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable, Iterable

from muscle_cli.errors import InputError


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def _publish(tmp: Path, final: Path) -> None:
    """Give the temp file ordinary permissions (mkstemp makes it 0600) and move it into place."""
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, final)


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_output_path(path: str | os.PathLike, *, overwrite: bool, inputs: Iterable[str | os.PathLike] = (),
                      option: str = "--output") -> Path:
    """Validate an output path: its folder exists (or can be made), it is not an input, and it
    does not exist unless ``overwrite``. Returns the path as a `Path`."""
    p = Path(path)
    for inp in inputs:
        q = Path(inp)
        if p.resolve() == q.resolve() or _same_file(p, q):
            raise InputError(f"{option} {p}: refusing to write over the input file {q}; choose another output path")
    if p.exists() and p.is_dir():
        raise InputError(f"{option} {p}: is a folder; expected a file path")
    if p.exists() and not overwrite:
        raise InputError(f"{option} {p}: file exists; pass --overwrite to replace it")
    return p


def _temp_next_to(p: Path) -> Path:
    """A new empty temporary file in ``p``'s folder with ``p``'s suffix (format-by-suffix
    writers still work on it); the folder is created if needed."""
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.stem}.tmp-", suffix=p.suffix, dir=p.parent)
    os.close(fd)
    return Path(tmp)


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` on a temporary file next to ``path`` and rename it into place.

    If ``write`` raises, the temporary file is removed and ``path`` is left as it was.
    """
    p = Path(path)
    tmp_path = _temp_next_to(p)
    try:
        write(tmp_path)
        _publish(tmp_path, p)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    return p


class Outputs:
    """The set of files one step writes, validated up front and committed together.

    >>> outs = Outputs(overwrite=False, inputs=["in.obj"])      # doctest: +SKIP
    >>> cage = outs.add("out.vtu")                              # checked now
    >>> outs.write(cage, lambda tmp: write_cage(tmp, data))     # written to a temp file
    >>> outs.commit()                                           # all renamed into place
    """

    def __init__(self, *, overwrite: bool, inputs: Iterable[str | os.PathLike] = ()):
        self.overwrite = overwrite
        self.inputs = [Path(i) for i in inputs]
        self._declared: list[Path] = []
        self._pending: list[tuple[Path, Path]] = []

    def add(self, path: str | os.PathLike | None, option: str = "--output") -> Path | None:
        if path is None:
            return None
        p = check_output_path(path, overwrite=self.overwrite, inputs=self.inputs, option=option)
        if any(p.resolve() == q.resolve() for q in self._declared):
            raise InputError(f"{option} {p}: the same file is named as two outputs of this step")
        self._declared.append(p)
        return p

    def write(self, path: Path, write: Callable[[Path], None]) -> None:
        """Write one declared output to a temporary file; it is renamed at `commit`."""
        p = Path(path)
        if not any(p.resolve() == q.resolve() for q in self._declared):
            raise RuntimeError(f"output {p} was not declared with Outputs.add")  # programming error
        tmp_path = _temp_next_to(p)
        try:
            write(tmp_path)
        except BaseException:
            tmp_path.unlink(missing_ok=True)
            self.discard()
            raise
        self._pending.append((tmp_path, p))

    def commit(self) -> list[Path]:
        done = []
        for tmp, final in self._pending:
            _publish(tmp, final)
            done.append(final)
        self._pending.clear()
        return done

    def discard(self) -> None:
        for tmp, _ in self._pending:
            tmp.unlink(missing_ok=True)
        self._pending.clear()

    def __enter__(self) -> "Outputs":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.discard()


class OutputDir:
    """An output folder written as a whole: files go to a hidden temporary folder next to it,
    which replaces the folder at `commit` (a previous folder is moved aside first and removed
    after), so a failed run leaves the previous results, or nothing, but never a half-written
    folder. The folder may not hold an input (``--overwrite`` would delete it)."""

    def __init__(self, path: str | os.PathLike, *, overwrite: bool, inputs: Iterable[str | os.PathLike] = (),
                 option: str = "--output"):
        p = Path(path)
        if p.exists() and not p.is_dir():
            raise InputError(f"{option} {p}: is a file; expected a folder for the frames")
        if p.exists() and not overwrite:
            raise InputError(f"{option} {p}: folder exists; pass --overwrite to replace it")
        root = p.resolve()
        for inp in inputs:
            q = Path(inp).resolve()
            if q == root or root in q.parents:
                raise InputError(f"{option} {p}: holds the input {inp}; choose another output folder")
        self.path = p
        self.tmp: Path | None = None

    def __enter__(self) -> "OutputDir":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.tmp-", dir=self.path.parent))
        return self

    def file(self, rel: str | os.PathLike) -> Path:
        """The temporary location of ``rel`` (a path inside the folder); parents are made."""
        q = self.tmp / rel
        q.parent.mkdir(parents=True, exist_ok=True)
        return q

    def inside(self, path: str | os.PathLike | None) -> Path | None:
        """``path`` relative to the folder if it lies inside it, else None."""
        if path is None:
            return None
        root, q = self.path.resolve(), Path(path).resolve()
        return q.relative_to(root) if root in q.parents else None

    def commit(self) -> None:
        import shutil

        mode = 0o777 & ~_umask()
        for d, _, files in os.walk(self.tmp):
            os.chmod(d, mode)
            for f in files:
                os.chmod(os.path.join(d, f), 0o666 & ~_umask())
        old = None
        if self.path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.old-", dir=self.path.parent))
            os.replace(self.path, old / self.path.name)
        os.replace(self.tmp, self.path)
        self.tmp = None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def __exit__(self, exc_type, exc, tb) -> None:
        import shutil

        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
