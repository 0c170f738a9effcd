"""Activation curves: ``{"version": 1, "keys": [{"time": 0, "value": 0}, {"time": 0.5, "value": 1}]}``
(time in s, value in [0, 1], linear between keys, held outside), or a constant on the command line."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from muscle_cli.errors import InputError
from muscle_cli.io.validate import Doc, check_version, load_json


@dataclass
class Activation:
    """Piecewise-linear activation: ``times`` (k,) s increasing, ``values`` (k,) in [0, 1]."""

    times: np.ndarray
    values: np.ndarray
    source: str = "constant"

    def __call__(self, t: float) -> float:
        return float(np.interp(t, self.times, self.values))


def parse_activation(data, path: str | Path) -> Activation:
    doc = Doc(path)
    doc.obj(data, "", required=("version", "keys"), optional=("comment",))
    check_version(doc, data)
    keys = doc.list(data["keys"], "keys", nonempty=True)
    times, values = [], []
    for i, k in enumerate(keys):
        w = f"keys[{i}]"
        doc.obj(k, w, required=("time", "value"))
        t = doc.number(k["time"], f"{w}.time")
        if times and t <= times[-1]:
            raise doc.fail(f"{w}.time", f"keys must increase in time: {t:g} s follows {times[-1]:g} s")
        times.append(t)
        values.append(doc.number(k["value"], f"{w}.value", min=0.0, max=1.0))
    return Activation(np.array(times), np.array(values), source=str(path))


def read_activation(spec: str) -> Activation:
    """``spec`` is a number in [0, 1] (constant activation) or the path of an activation JSON."""
    if not spec.strip():   # Path("") is the current folder: ".: no such file"
        raise InputError(f"--activation {spec!r}: empty; expected a value in [0, 1] or an activation JSON file")
    try:
        v = float(spec)
    except ValueError:
        return parse_activation(load_json(spec), spec)
    if not (0.0 <= v <= 1.0):
        raise InputError(f"--activation {spec}: expected a value in [0, 1] or an activation JSON file")
    return Activation(np.array([0.0]), np.array([v]), source=f"constant {v:g}")
