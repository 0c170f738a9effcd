"""Compile every numba kernel the commands use into numba's on-disk cache, before the first run.

numba compiles a kernel the first time it is called with new argument types and, with
``cache=True``, keeps the machine code next to the module (``__pycache__``) or under
``NUMBA_CACHE_DIR``. On a fresh install that first compile is paid by the first real run (the
golden pipeline: 182 s cold against 82 s warm), and again on every farm node. `warm` compiles
the kernels ahead of time, from the list of (kernel, argument types) the test suite and the
demos call (`muscle_cli.kernel_signatures`, written by `record`), spread over processes since
numba compiles on one core.

The list is what was recorded: a kernel later called with argument types it does not name is
still compiled at its first call, as before (correct, only slower); `tests/test_warmup.py` fails
when a kernel is missing from the list or the list names one that is gone.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import pkgutil
import subprocess
import sys
import time
from pathlib import Path

PACKAGES = ("muscle_cli.fem", "muscle_cli.geometry")   # where the numba kernels live
SIGNATURES_FILE = Path(__file__).with_name("kernel_signatures.py")


def kernel_modules() -> list[str]:
    """The names of every module of `PACKAGES` (the ones that may define kernels), sorted."""
    out = []
    for pkg_name in PACKAGES:
        pkg = importlib.import_module(pkg_name)
        out += [f"{pkg_name}.{m.name}" for m in pkgutil.iter_modules(pkg.__path__)]
    return sorted(out)


def dispatchers(modules=None) -> dict[str, object]:
    """``"module:function"`` -> the numba dispatcher defined in that module (not re-exported from
    another), for every module of ``modules`` (default: `kernel_modules`)."""
    from numba.core.registry import CPUDispatcher

    out = {}
    for name in modules or kernel_modules():
        mod = importlib.import_module(name)
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == name:
                out[f"{name}:{attr}"] = obj
    return out


def _type_namespace() -> dict:
    """The names a signature's text uses (``Array(float64, 2, 'C', False, aligned=True)``):
    numba's types, with the two whose repr differs from their name."""
    from numba.core import types

    ns = {k: getattr(types, k) for k in dir(types) if not k.startswith("_")}
    ns.update(bool=types.boolean, omitted=lambda default: types.Omitted(default))
    return ns


def parse_signature(text: str) -> tuple:
    """The tuple of numba types of a signature recorded as text (``repr`` of each type)."""
    sig = eval(text, {"__builtins__": {}}, _type_namespace())   # our own generated file
    return tuple(sig)


def _round_trips(text: str) -> bool:
    """Whether a signature's text parses back to itself. Literal types (``Literal[int](0)``, a
    constant a calling kernel passes) do not, and are only ever compiled through that caller."""
    try:
        return repr(parse_signature(text)) == text
    except Exception:   # a type whose repr is not its constructor: compiled at first call instead
        return False


def recorded() -> dict[str, list[str]]:
    """The committed list: ``"module:function"`` -> its signatures as text."""
    from muscle_cli.kernel_signatures import SIGNATURES

    return SIGNATURES


def record(path: Path) -> int:
    """Add the signatures this process has compiled (or loaded) to the list at ``path`` (the
    committed `SIGNATURES_FILE` or a part file); returns how many signatures it holds."""
    sigs = _read(path) if path.exists() else {}
    for key, d in dispatchers().items():
        have = set(sigs.get(key, []))
        have.update(t for t in (repr(tuple(s)) for s in d.signatures) if _round_trips(t))
        if have or key not in sigs:
            sigs[key] = sorted(have)
    _write(path, sigs)
    return sum(len(v) for v in sigs.values())


RECORD_ENV = "MUSCLE_RECORD_KERNELS"   # a folder: each process adds its signatures there at exit
_recording = False


def record_at_exit() -> None:
    """With ``MUSCLE_RECORD_KERNELS`` set to a folder, this process writes the signatures it
    compiled to ``FOLDER/part-PID.py`` when it exits (`make kernels` merges the parts)."""
    global _recording
    folder = os.environ.get(RECORD_ENV)
    if not folder or _recording:
        return
    _recording = True
    import atexit

    def _dump() -> None:
        if any(m.startswith(PACKAGES) for m in sys.modules):   # a process that ran no kernel adds nothing
            try:
                Path(folder).mkdir(parents=True, exist_ok=True)
                record(Path(folder) / f"part-{os.getpid()}.py")
            except OSError:   # a test's process with no right to write (another user, ulimit -f): its part is lost
                pass

    atexit.register(_dump)


def merge(parts: list[Path], path: Path) -> int:
    """Write the union of the recorded part files to ``path`` (what was there is replaced, so a
    signature no test calls any more drops out); returns the number of signatures."""
    sigs: dict[str, list[str]] = {}
    for p in parts:
        for key, v in _read(p).items():
            sigs[key] = sorted(set(sigs.get(key, [])) | {t for t in v if _round_trips(t)})
    _write(path, sigs)
    return sum(len(v) for v in sigs.values())


def _read(path: Path) -> dict[str, list[str]]:
    ns: dict = {}
    exec(compile(path.read_text(encoding="utf-8"), str(path), "exec"), ns)   # our own generated file
    return ns["SIGNATURES"]


def _write(path: Path, sigs: dict[str, list[str]]) -> None:
    lines = ['"""The numba kernels the commands call and their argument types, as recorded from the test',
             "suite and the demos (`muscle_cli.warmup.record`); `muscle warmup` compiles them. Generated:",
             '`make kernels` rewrites it."""', "", "SIGNATURES = {"]
    for key in sorted(sigs):
        lines.append(f"    {key!r}: [")
        lines += [f"        {s!r}," for s in sorted(sigs[key])]
        lines.append("    ],")
    lines.append("}")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def compile_part(part: int, parts: int) -> tuple[int, int]:
    """Compile (into numba's cache) the recorded signatures of every ``parts``-th kernel (in the
    sorted order of the list), starting at ``part``; returns (signatures compiled or loaded,
    kernels gone from the code). numba keeps one index file per kernel, so two parts never write
    the same one, except for a kernel that another part's kernel calls (its entry is then only a
    shortcut: the caller carries the compiled callee)."""
    return compile_keys(sorted(k for k, v in recorded().items() if v)[part::parts])


def compile_keys(keys: list[str]) -> tuple[int, int]:
    """Compile the recorded signatures of the kernels ``keys`` (``"module:function"``); returns
    (signatures compiled or loaded from the cache, kernels that no longer exist)."""
    sigs = recorded()
    modules = sorted({k.split(":")[0] for k in keys})
    found = dispatchers([m for m in modules if _exists(m)])
    n = gone = 0
    for key in sorted(keys):
        d = found.get(key)
        if d is None:
            gone += 1
            continue
        for text in sigs[key]:
            d.compile(parse_signature(text))
            n += 1
    return n, gone


def _exists(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def warm(jobs: int = 2) -> dict:
    """Compile every recorded kernel signature into numba's cache in ``jobs`` processes (each
    one compiles every ``jobs``-th kernel). Returns {signatures, seconds, jobs}.
    A process that fails raises `muscle_cli.errors.ComputeError` with its last line."""
    from muscle_cli.errors import ComputeError

    t0 = time.perf_counter()
    jobs = max(1, int(jobs))
    procs = [subprocess.Popen([sys.executable, "-m", "muscle_cli.warmup", str(i), str(jobs)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in range(jobs)]
    total = gone = 0
    for p in procs:
        out, err = p.communicate()
        if p.returncode != 0:
            last = (err.strip().splitlines() or ["no message"])[-1]
            raise ComputeError(f"warmup: compiling numba kernels failed ({last})")
        a, b = (int(x) for x in out.split())
        total, gone = total + a, gone + b
    return {"signatures": total, "kernels_gone": gone, "seconds": time.perf_counter() - t0, "jobs": jobs}


if __name__ == "__main__":   # one part of `warm`: python -m muscle_cli.warmup PART PARTS
    done, missing = compile_part(int(sys.argv[1]), int(sys.argv[2]))
    print(done, missing)
