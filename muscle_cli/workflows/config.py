"""Typed, validated step configurations: the one statement of each setting's range.

A config is a frozen dataclass whose numeric fields carry a `Range` in their metadata
(`number`). `validate_fields` checks every such field once, when the config is made (its
``__post_init__``): a finite number of the right kind within the range, else an `InputError`
naming the field and its CLI option (``TetraConfig.min_dihedral (--min-dihedral): nan is not a
finite number; ...``; a field ``x_y`` is the option ``--x-y``). The CLI builds its option types
from the same ranges (`muscle_cli.commands.options.config_type`), so the command line and the
Python API accept exactly the same values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any

from muscle_cli.errors import InputError


@dataclass(frozen=True)
class Range:
    """A closed, open or half-open interval of numbers (None: unbounded on that side);
    ``integer``: whole numbers only. Described as click describes its ranges (``0<=x<=25``,
    ``x>0``), so an API message and the CLI's ``--help`` say the same."""

    min: float | None = None
    max: float | None = None
    min_open: bool = False
    max_open: bool = False
    integer: bool = False

    def describe(self) -> str:
        if self.min is None and self.max is None:
            return "finite"
        if self.min is None:
            return f"x{'<' if self.max_open else '<='}{self.max}"
        if self.max is None:
            return f"x{'>' if self.min_open else '>='}{self.min}"
        return f"{self.min}{'<' if self.min_open else '<='}x{'<' if self.max_open else '<='}{self.max}"

    def contains(self, x: float) -> bool:
        lo = self.min is None or (x > self.min if self.min_open else x >= self.min)
        hi = self.max is None or (x < self.max if self.max_open else x <= self.max)
        return lo and hi

    def check(self, value: Any, where: str) -> None:
        """`InputError` naming ``where`` unless ``value`` is a finite number in the range."""
        kind = "an integer" if self.integer else "a number"
        ok_type = (int,) if self.integer else (int, float)
        if isinstance(value, bool) or not isinstance(value, ok_type + _numpy_numbers()):
            raise InputError(f"{where}: {value!r} is not {kind}; expected {kind} in the range {self.describe()}")
        x = float(value)
        if not math.isfinite(x):
            raise InputError(f"{where}: {value!r} is not a finite number; expected a finite number in the range "
                             f"{self.describe()}")
        if not self.contains(x):
            raise InputError(f"{where}: {value!r} is not in the range {self.describe()}")


def _numpy_numbers() -> tuple:
    import numpy as np

    return (np.integer, np.floating)


def number(default: Any, rng: Range) -> Any:
    """A dataclass field with ``default`` whose value (when not None) must lie in ``rng``."""
    return field(default=default, metadata={"range": rng})


def length(default_m: float | None, rng: Range) -> Any:
    """A dataclass field of a length in the run's length unit (``--units``, else the cage VTU's
    units marker, else m), whose value (when not None) must lie in ``rng`` (in that unit). None,
    the default, means ``default_m`` metres (None: the workflow decides) whatever the unit; the
    workflow converts it once, when the run's unit is known (`to_metres`)."""
    return field(default=None, metadata={"range": rng, "length_m": default_m})


def to_metres(cfg, name: str, units: str) -> float | None:
    """Length field ``name`` of ``cfg`` in m, for a run whose length unit is ``units``: the value
    times the unit's metres (1.0 for m: the value itself, bit for bit), or the field's default
    in m when it is None."""
    from muscle_cli.io.obj import UNITS

    v = getattr(cfg, name)
    if v is None:
        return next(f.metadata["length_m"] for f in fields(cfg) if f.name == name)
    return v * UNITS[units]


def choice(default: str, options: tuple[str, ...]) -> Any:
    """A dataclass field with ``default`` that must be one of ``options``."""
    return field(default=default, metadata={"choices": options})


def field_range(cls, name: str) -> Range:
    """The `Range` of field ``name`` of config class ``cls``."""
    return next(f.metadata["range"] for f in fields(cls) if f.name == name)


def validate_fields(cfg) -> None:
    """Check every ranged and every choice field of the dataclass ``cfg`` (None means unset)."""
    for f in fields(cfg):
        v = getattr(cfg, f.name)
        where = f"{type(cfg).__name__}.{f.name} (--{f.name.replace('_', '-')})"  # the field and its CLI option
        if v is None:
            continue
        if "range" in f.metadata:
            f.metadata["range"].check(v, where)
        elif "choices" in f.metadata and v not in f.metadata["choices"]:
            raise InputError(f"{where}: {v!r}; expected one of {', '.join(f.metadata['choices'])}")


POSITIVE = Range(min=0, min_open=True)        # > 0: moduli, densities, time steps, tolerances
NONNEGATIVE = Range(min=0)                    # >= 0: damping, offsets, ramps
POISSON = Range(min=-1, max=0.5, min_open=True, max_open=True)  # a stable isotropic solid
TET_COUNT = Range(min=20, integer=True)       # a cage of fewer tets cannot hold a muscle's shape
AT_LEAST_1 = Range(min=1, integer=True)


# Limits: a run that cannot finish in a working day is refused before it starts, with the bound and
# the option that raises it in the message. 1e6 steps is hours to days of solving at the step
# rates in benchmarks/RESULTS.md (tens to hundreds of steps/s); 2e6 tets is about 8 GB of sparse
# Hessian for the solvers and far past any muscle cage we have measured (20,000 tets).
MAX_STEPS = 1_000_000
MAX_TETS = 2_000_000


def count_steps(seconds: float, dt: float, step_limit: int, what: str) -> int:
    """The time steps of ``dt`` s that cover ``seconds`` s (at least 1), or `InputError` naming
    ``what`` the time is when that is over ``step_limit`` (--max-steps)."""
    n = seconds / dt
    if not n <= step_limit:
        raise InputError(f"{what} {seconds:g} s: at --dt {dt:g} s that is {n:.3g} time steps, more than --max-steps "
                         f"{step_limit}; expected a shorter run or a larger --dt (or raise --max-steps)")
    return max(1, math.ceil(n - 1e-9))


def check_tets(estimate: float, tet_limit: int, what: str) -> None:
    """`InputError` when a cage of about ``estimate`` tets (from ``what``) is over ``tet_limit``."""
    if not estimate <= tet_limit:
        raise InputError(f"{what} asks for about {estimate:.3g} tets, more than --max-tets {tet_limit}; expected a "
                         "coarser cage (or raise --max-tets)")
