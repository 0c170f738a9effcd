"""Atomic, non-destructive output: the one place where outputs are declared and published.

Every command declares all of its outputs before it computes anything (`Outputs.add`,
`OutputDir`), so a bad output fails at once, not after a ten-minute solve: an existing file
without ``--overwrite``, an output that is an input (also through a symlink or a hard link, and
the meshes a constraints JSON names, and a cage's render sidecar), a device, FIFO or socket (or a
symlink to one), a path ending in a separator, a folder that cannot be written. Each output is
written to a temporary file in the same folder (same suffix, so format-by-suffix writers still
work) and only renamed into place by `Outputs.commit` once every output of the step has been
written: a failed step leaves no half-written file and the previous outputs intact.

Publishing without ``--overwrite`` never replaces a file that appeared while the command ran
(``renameat2(RENAME_NOREPLACE)``, else ``link`` + ``unlink``; a folder by a no-replace rename or
an ``mkdir`` claim): that is exit 2. An output folder (`OutputDir`) holds a marker file naming the
command that wrote it; ``--overwrite`` replaces only such a folder (or an empty one).

Temporary names hold the owning process's PID, ``.STEM.tmp-PID-RANDOM.SUFFIX`` (the stem cut and
hashed so the name stays within 255 bytes); a run that publishes next to temps whose process is
gone (a ``kill -9``) removes them. SIGTERM and SIGINT unwind like Ctrl-C (`muscle_cli.cli`), so
the ``except``/``finally`` paths here remove the temps of a terminated run.

Two environment variables connect a step to `muscle run`: ``MUSCLE_CLI_PUBLISH_LOG`` (the runner
sets it; every published output appends its path and SHA-256 there, so the runner records the
hash of what the step published, not of whatever is on disk later) and, for tests only,
``MUSCLE_CLI_TEST_PUBLISH_GATE`` (before publishing, touch ``GATE.PID`` and wait until ``GATE``
exists: a fault-injection point that makes races and signals deterministic).
"""

from __future__ import annotations

import ctypes
import errno
import functools
import hashlib
import json
import os
import re
import shutil
import stat
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path

from muscle_cli.errors import InputError

NAME_MAX = 255                                  # bytes in one file name (ext4, xfs, btrfs, tmpfs, APFS)
PUBLISH_LOG_ENV = "MUSCLE_CLI_PUBLISH_LOG"
GATE_ENV = "MUSCLE_CLI_TEST_PUBLISH_GATE"
_PID_DIGITS = 10                                # room left for the PID in a temp name
_RAND = r"[a-z0-9_]{8}"                         # tempfile's random part


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


# -- hashing (also the runner's cache) ---------------------------------------------------------


def sha256_path(path: str | Path) -> str:
    """SHA-256 of a file, or of a folder's files (relative names and contents, sorted)."""
    p = Path(path)
    h = hashlib.sha256()
    if p.is_dir():
        for f in sorted(q for q in p.rglob("*") if q.is_file()):
            h.update(str(f.relative_to(p)).encode() + b"\0" + sha256_path(f).encode())
        return "dir:" + h.hexdigest()
    with open(p, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# -- what an output may be -------------------------------------------------------------------


def _special(mode: int) -> str | None:
    """What a non-regular, non-folder file is ("a device", ...), None for a file or a folder."""
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return None if (stat.S_ISREG(mode) or stat.S_ISDIR(mode)) else "not a regular file"


def check_kind(path: str | os.PathLike, option: str, *, folder: bool = False) -> None:
    """`InputError` unless ``path`` is absent, a regular file (or, with ``folder``, a folder),
    also through a symlink: a device, FIFO or socket is never written over."""
    p = Path(path)
    try:
        mode = os.stat(p).st_mode                  # follows symlinks: /tmp/link -> /dev/null is a device
    except FileNotFoundError:
        return                                     # absent, or a dangling symlink (replaced, not followed)
    except NotADirectoryError:                     # a parent is a file: say which
        from muscle_cli.io.writable import existing_folder

        raise InputError(f"{option} {p}: cannot write in {existing_folder(p)} (not a folder); expected a path "
                         "in a writable folder") from None
    except OSError as e:
        raise InputError(f"{option} {p}: cannot be examined ({e.strerror}); expected a writable path") from None
    via = " (through a symbolic link)" if p.is_symlink() else ""
    what = _special(mode)
    if what is not None:
        expected = "a folder" if folder else "a regular file"
        raise InputError(f"{option} {p}: is {what}{via}; expected {expected} (a device, FIFO or socket is never "
                         "written over)")
    if stat.S_ISDIR(mode) and not folder:
        raise InputError(f"{option} {p}: is a folder; expected a file path")
    if stat.S_ISREG(mode) and folder:
        raise InputError(f"{option} {p}: is a file; expected a folder")


def _check_folder_writable(p: Path, option: str) -> None:
    """The folder ``p`` goes into (or its nearest existing ancestor, where it will be made) must
    take a new file: a real probe (`muscle_cli.io.writable.probe_folder`), since permission bits
    say nothing for root, read-only mounts or immutable folders."""
    from muscle_cli.io.writable import existing_folder, probe_folder

    d = existing_folder(p)
    why = probe_folder(d)
    if why is not None:
        raise InputError(f"{option} {p}: cannot write in {d} ({why}); expected a path in a writable folder")


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def expand_inputs(inputs: Iterable[str | os.PathLike]) -> list[Path]:
    """The files a command reads, given the ones it names: plus the render sidecar of each cage
    (``NAME.render.obj`` next to ``NAME.vtu``) and the meshes each constraints JSON refers to."""
    from muscle_cli.io.constraints import json_referenced_files

    out: list[Path] = []
    for i in inputs:
        q = Path(i)
        out.append(q)
        if q.suffix.lower() == ".vtu":
            out.append(q.with_name(q.stem + ".render.obj"))
        if q.suffix.lower() == ".json" and q.is_file():
            out += [Path(m) for m in json_referenced_files(q)]
    return out


def _input_named(p: Path, inputs: Iterable[Path]) -> Path | None:
    """The input ``p`` names (the same path after symlinks, or the same file), if any."""
    rp = p.resolve()
    return next((q for q in inputs if rp == q.resolve() or _same_file(p, q)), None)


def check_output_path(path: str | os.PathLike, *, overwrite: bool, inputs: Iterable[str | os.PathLike] = (),
                      option: str = "--output") -> Path:
    """Validate an output file path: not empty and not ending in a separator, not an input, not a
    folder, a device, FIFO or socket, in a writable folder, and absent unless ``overwrite``.
    Returns the path as a `Path`."""
    text = os.fspath(path)
    if not text:
        raise InputError(f"{option}: empty path; expected a file path")
    if text.endswith((os.sep, "/")) or (os.altsep and text.endswith(os.altsep)):
        raise InputError(f"{option} {text}: ends with a path separator; expected a file path, not a folder")
    p = Path(text)
    q = _input_named(p, expand_inputs(inputs))
    if q is not None:
        raise InputError(f"{option} {p}: refusing to write over the input file {q}; choose another output path")
    check_kind(p, option)
    if os.path.lexists(p) and not overwrite:
        raise InputError(f"{option} {p}: file exists; pass --overwrite to replace it")
    _check_folder_writable(p, option)
    return p


# -- temporary names, stale temps ----------------------------------------------------------------


def _cut(name: str, budget: int) -> str:
    """``name`` if it fits in ``budget`` bytes, else its start and a hash of the whole (a unique,
    stable short form)."""
    raw = os.fsencode(name)
    if len(raw) <= budget:
        return name
    tag = "~" + hashlib.sha256(raw).hexdigest()[:12]
    keep = raw[:max(0, budget - len(tag))].decode("utf-8", "ignore")
    while len(os.fsencode(keep + tag)) > budget:
        keep = keep[:-1]
    return keep + tag


def _temp_base(p: Path, kind: str = "tmp", *, folder: bool = False) -> tuple[str, str]:
    """(prefix without the PID, suffix) of the temp names of ``p``: ``.STEM.KIND-`` and ``p``'s
    suffix (a folder's is ''), the stem cut so that a whole name stays within NAME_MAX bytes."""
    suffix = "" if folder or len(os.fsencode(p.suffix)) > 16 else p.suffix
    stem = p.name[:len(p.name) - len(suffix)] if suffix else p.name
    fixed = len(f"..{kind}--".encode()) + _PID_DIGITS + 8 + len(os.fsencode(suffix))
    return f".{_cut(stem, NAME_MAX - fixed)}.{kind}-", suffix


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True                                # another user's process: alive
    except (OverflowError, ValueError):
        return False
    return True


def remove_stale_temps(p: Path, *, folder: bool = False) -> list[Path]:
    """Remove the temps next to ``p`` (its own temp names only) whose owning process is gone: what
    a killed run left. Returns what was removed."""
    gone: list[Path] = []
    for kind in ("tmp", "old"):
        base, suffix = _temp_base(p, kind, folder=folder)
        pat = re.compile(re.escape(base) + r"(\d+)-" + _RAND + re.escape(suffix) + r"\Z")
        try:
            entries = list(os.scandir(p.parent if str(p.parent) else "."))
        except OSError:
            return gone
        for e in entries:
            m = pat.match(e.name)
            if m is None or _alive(int(m.group(1))):
                continue
            try:
                shutil.rmtree(e.path) if e.is_dir(follow_symlinks=False) else os.unlink(e.path)
                gone.append(Path(e.path))
            except OSError:
                pass                               # someone else removed it, or it is not ours to remove
    return gone


def _temp_next_to(p: Path) -> Path:
    """A new empty temporary file in ``p``'s folder with ``p``'s suffix (format-by-suffix
    writers still work on it); the folder is created if needed."""
    p.parent.mkdir(parents=True, exist_ok=True)
    base, suffix = _temp_base(p)
    fd, tmp = tempfile.mkstemp(prefix=f"{base}{os.getpid()}-", suffix=suffix, dir=p.parent)
    os.close(fd)
    return Path(tmp)


# -- publishing ------------------------------------------------------------------------------


@functools.cache
def _renameat2():
    try:
        f = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return None
    f.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    f.restype = ctypes.c_int
    return f


def rename_noreplace(src: Path, dst: Path) -> None:
    """Move ``src`` (a file or a folder) to ``dst``; `FileExistsError` if ``dst`` exists, checked
    atomically by the kernel (renameat2 RENAME_NOREPLACE), else by link + unlink for a file and
    an mkdir claim for a folder."""
    f = _renameat2()
    if f is not None:
        if f(-100, os.fsencode(src), -100, os.fsencode(dst), 1) == 0:     # AT_FDCWD, RENAME_NOREPLACE
            return
        err = ctypes.get_errno()
        if err == errno.EEXIST:
            raise FileExistsError(err, os.strerror(err), str(dst))
        if err not in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
            raise OSError(err, os.strerror(err), str(dst))
    if src.is_dir():
        os.mkdir(dst)                              # the claim: FileExistsError if it is there
        os.rename(src, dst)                        # onto our own empty folder
        return
    try:
        os.link(src, dst)
    except FileExistsError:
        raise
    except OSError:                                # no hard links on this file system: best effort
        if os.path.lexists(dst):
            raise FileExistsError(errno.EEXIST, "File exists", str(dst)) from None
        os.rename(src, dst)
        return
    os.unlink(src)


def _log_published(final: Path, digest: str) -> None:
    log = os.environ.get(PUBLISH_LOG_ENV)
    if not log:
        return
    line = json.dumps({"path": os.path.abspath(final), "sha256": digest}) + "\n"
    fd = os.open(log, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o600)
    try:
        os.write(fd, line.encode())                # one short O_APPEND write: never interleaved
    finally:
        os.close(fd)


def _gate() -> None:
    """Test hook (see the module doc): hold before publishing until the gate file exists."""
    gate = os.environ.get(GATE_ENV)
    if not gate:
        return
    Path(f"{gate}.{os.getpid()}").touch()
    deadline = time.monotonic() + 120.0
    while not os.path.exists(gate) and time.monotonic() < deadline:
        time.sleep(0.01)


def _appeared(option: str, p: Path) -> InputError:
    return InputError(f"{option} {p}: appeared while this command ran (another run wrote it?) and was left as it "
                      "is; pass --overwrite to replace it")


def _publish(tmp: Path, final: Path, *, overwrite: bool = True, option: str = "--output") -> None:
    """Give the temp file ordinary permissions (mkstemp makes it 0600) and move it into place:
    replacing what is there with ``overwrite``, else only if nothing is (`InputError` if the
    target appeared meanwhile). The kind of the target is checked again (it may have changed)."""
    os.chmod(tmp, 0o666 & ~_umask())
    check_kind(final, option)
    digest = sha256_path(tmp) if os.environ.get(PUBLISH_LOG_ENV) else ""
    if overwrite:
        os.replace(tmp, final)
    else:
        try:
            rename_noreplace(tmp, final)
        except FileExistsError:
            raise _appeared(option, final) from None
    if digest:
        _log_published(final, digest)
    remove_stale_temps(final)


def atomic_write(path: str | os.PathLike, write: Callable[[Path], None], *, overwrite: bool = True) -> Path:
    """Call ``write(tmp_path)`` on a temporary file next to ``path`` and rename it into place.

    If ``write`` raises (or the process is terminated), the temporary file is removed and
    ``path`` is left as it was.
    """
    p = Path(path)
    tmp_path = _temp_next_to(p)
    try:
        write(tmp_path)
        _publish(tmp_path, p, overwrite=overwrite)
    except BaseException as e:
        tmp_path.unlink(missing_ok=True)
        _raise_write_failure(p, e, "--output")
        raise
    return p


def _raise_write_failure(final: Path, e: BaseException, option: str) -> None:
    """An OSError while writing or publishing ``final`` (a full disk, ``ulimit -f``, a folder
    made read-only meanwhile) becomes the exit-1 error naming the output, not its temp file."""
    if isinstance(e, OSError):
        from muscle_cli.io.writable import write_failure

        raise write_failure(final, e, option) from None


class Outputs:
    """The set of files one step writes, validated up front and committed together.

    >>> outs = Outputs(overwrite=False, inputs=["in.obj"])      # doctest: +SKIP
    >>> cage = outs.add("out.vtu")                              # checked now
    >>> outs.write(cage, lambda tmp: write_cage(tmp, data))     # written to a temp file
    >>> outs.commit()                                           # all renamed into place
    """

    def __init__(self, *, overwrite: bool, inputs: Iterable[str | os.PathLike] = ()):
        self.overwrite = overwrite
        self.inputs = expand_inputs(inputs)
        self._declared: dict[Path, str] = {}      # resolved path -> option
        self._pending: list[tuple[Path, Path]] = []

    def add(self, path: str | os.PathLike | None, option: str = "--output") -> Path | None:
        if path is None:
            return None
        p = check_output_path(path, overwrite=self.overwrite, inputs=self.inputs, option=option)
        if p.resolve() in self._declared:
            raise InputError(f"{option} {p}: the same file is named as two outputs of this step")
        self._declared[p.resolve()] = option
        return p

    def write(self, path: Path, write: Callable[[Path], None]) -> None:
        """Write one declared output to a temporary file; it is renamed at `commit`."""
        p = Path(path)
        if p.resolve() not in self._declared:
            raise RuntimeError(f"output {p} was not declared with Outputs.add")  # programming error
        tmp_path = _temp_next_to(p)
        try:
            write(tmp_path)
        except BaseException as e:
            tmp_path.unlink(missing_ok=True)
            self.discard()
            _raise_write_failure(p, e, self._option(p))
            raise
        self._pending.append((tmp_path, p))

    def commit(self) -> list[Path]:
        """Publish every written output; without ``overwrite`` none may have appeared meanwhile
        (all are checked first, then each is published with no-replace semantics)."""
        _gate()
        done = []
        try:
            if not self.overwrite:
                for _, final in self._pending:
                    if os.path.lexists(final):
                        raise _appeared(self._option(final), final)
            for tmp, final in self._pending:
                try:
                    _publish(tmp, final, overwrite=self.overwrite, option=self._option(final))
                except OSError as e:
                    _raise_write_failure(final, e, self._option(final))
                done.append(final)
        except BaseException:
            self._pending = [pf for pf in self._pending if pf[1] not in done]
            self.discard()
            raise
        self._pending.clear()
        return done

    def _option(self, p: Path) -> str:
        return self._declared.get(p.resolve(), "--output")

    def discard(self) -> None:
        for tmp, _ in self._pending:
            tmp.unlink(missing_ok=True)
        self._pending.clear()

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.discard()


class OutputDir:
    """An output folder written as a whole: files go to a hidden temporary folder next to it,
    which replaces the folder at `commit` (a previous folder is moved aside first and removed
    after), so a failed run leaves the previous results, or nothing, but never a half-written
    folder. The folder may not hold an input (``--overwrite`` would delete it), and it holds a
    marker file (``.muscle-COMMAND.json``): ``--overwrite`` replaces only a folder with that
    marker (one this command wrote) or an empty one."""

    def __init__(self, path: str | os.PathLike, *, overwrite: bool, inputs: Iterable[str | os.PathLike] = (),
                 option: str = "--output", command: str = "simulate"):
        p = Path(path)
        if not os.fspath(path):
            raise InputError(f"{option}: empty path; expected a folder")
        check_kind(p, option, folder=True)
        self.path, self.option, self.overwrite, self.command = p, option, overwrite, command
        self.marker = f".muscle-{command}.json"
        root = p.resolve()
        for inp in expand_inputs(inputs):
            q = Path(inp).resolve()
            if q == root or root in q.parents:
                raise InputError(f"{option} {p}: holds the input {inp}; choose another output folder")
        if p.exists() and not overwrite:
            raise InputError(f"{option} {p}: folder exists; pass --overwrite to replace it")
        if p.exists():
            self._check_replaceable()
        _check_folder_writable(p, option)
        self.tmp: Path | None = None

    def _check_replaceable(self) -> None:
        p = self.path
        if (p / self.marker).is_file() or not any(p.iterdir()):
            return
        raise InputError(f"{self.option} {p}: folder exists and was not written by muscle {self.command} (no "
                         f"{self.marker} in it); --overwrite replaces only such a folder: choose another folder")

    def __enter__(self) -> OutputDir:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        base, _ = _temp_base(self.path, folder=True)
        self.tmp = Path(tempfile.mkdtemp(prefix=f"{base}{os.getpid()}-", dir=self.path.parent))
        doc = {"written_by": f"muscle {self.command}", "note": "muscle --overwrite replaces this folder as a whole"}
        (self.tmp / self.marker).write_text(json.dumps(doc, sort_keys=True) + "\n", encoding="utf-8")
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

    def _permissions(self) -> None:
        mode, fmode = 0o777 & ~_umask(), 0o666 & ~_umask()
        for d, _, files in os.walk(self.tmp):
            os.chmod(d, mode)
            for f in files:
                os.chmod(os.path.join(d, f), fmode)

    def commit(self) -> None:
        _gate()
        self._permissions()
        check_kind(self.path, self.option, folder=True)
        digest = sha256_path(self.tmp) if os.environ.get(PUBLISH_LOG_ENV) else ""
        if not self.overwrite:
            try:
                rename_noreplace(self.tmp, self.path)
            except FileExistsError:
                raise _appeared(self.option, self.path) from None
        else:
            self._replace()
        self.tmp = None
        if digest:
            _log_published(self.path, digest)
        remove_stale_temps(self.path, folder=True)

    def _replace(self) -> None:
        old = None
        if self.path.exists():
            self._check_replaceable()              # again: it may have changed while we computed
            base, _ = _temp_base(self.path, "old", folder=True)
            old = Path(tempfile.mkdtemp(prefix=f"{base}{os.getpid()}-", dir=self.path.parent))
            os.replace(self.path, old / "previous")
        os.replace(self.tmp, self.path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
