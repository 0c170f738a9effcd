"""Run reports (docs/DESIGN.md §4.7): one JSON per command run, written atomically.

At least ``command``, ``version``, ``inputs`` (with SHA-256), ``outputs``, ``wall_time_s``,
``components`` and ``units``; solvers add their per-step statistics.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from muscle_cli import __version__


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        f = float(v)
        # JSON has no NaN/inf: a non-finite figure is reported as null, never as garbage.
        return f if math.isfinite(f) else None
    if isinstance(v, (np.bool_,)):
        return bool(v)
    if isinstance(v, Path):
        return str(v)
    return v


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo on Linux, else what `platform` knows), for the
    machine line of benchmark and stability results."""
    import platform

    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


class Timings(dict):
    """Seconds per named phase of a command, summed over repeats: ``t0 = timings.lap("read", t0)``
    adds the time since ``t0`` to "read" and returns now (the next phase's start)."""

    def lap(self, name: str, t0: float) -> float:
        t = time.perf_counter()
        self[name] = self.get(name, 0.0) + (t - t0)
        return t


class Report:
    """Collects a command's figures; ``write`` produces the JSON document."""

    def __init__(self, command: str, units: str = "m"):
        self.t0 = time.perf_counter()
        self.data: dict[str, Any] = {"command": command, "version": __version__, "units": units,
                                     "inputs": {}, "outputs": [], "components": []}

    def input(self, role: str, path: str | Path) -> None:
        p = Path(path)
        self.data["inputs"][role] = {"path": str(p), "sha256": file_sha256(p)}

    def output(self, path: str | Path) -> None:
        self.data["outputs"].append(str(path))

    def component(self, name: str) -> None:
        if name not in self.data["components"]:
            self.data["components"].append(name)

    def __setitem__(self, key: str, value: Any) -> None:
        self.data[key] = value

    def __getitem__(self, key: str) -> Any:
        return self.data[key]

    def finish(self) -> dict:
        self.data["wall_time_s"] = time.perf_counter() - self.t0
        return _jsonable(self.data)

    def to_text(self) -> str:
        return json.dumps(self.finish(), indent=2, sort_keys=False) + "\n"
