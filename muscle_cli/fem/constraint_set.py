"""The constraint data model: what a constraints file says (docs/DESIGN.md §4.4), as plain
dataclasses in m, N/m and s. `muscle_cli.io.constraints` parses files into these (and re-exports
them); `muscle_cli.fem.constraints` binds them to a cage's nodes. Here, in fem, so the solver
takes the in-memory model without importing io.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from muscle_cli.fem.kinematics import Key

TYPES = ("hard", "soft", "sliding")
SELECTOR_KINDS = ("box", "sphere", "nodes", "near", "all", "any")


@dataclass
class Selector:
    """A geometric node selector. ``kind`` is one of SELECTOR_KINDS.

    box: ``lo``, ``hi`` (3,) m; sphere: ``center`` (3,) m, ``radius`` m; nodes: ``nodes`` (k,)
    int64; near: ``mesh`` path, ``distance`` m; all/any: ``children``.
    """

    kind: str
    where: str
    lo: np.ndarray | None = None
    hi: np.ndarray | None = None
    center: np.ndarray | None = None
    radius: float = 0.0
    nodes: np.ndarray | None = None
    mesh: Path | None = None
    distance: float = 0.0
    children: list[Selector] = field(default_factory=list)
    source: str = ""          # the file (or option) it was read from, for messages

    def describe(self) -> str:
        if self.kind in ("all", "any"):
            return f"{self.kind}(" + ", ".join(c.describe() for c in self.children) + ")"
        if self.kind == "box":
            return f"box({np.round(self.lo, 6).tolist()}..{np.round(self.hi, 6).tolist()})"
        if self.kind == "sphere":
            return f"sphere({np.round(self.center, 6).tolist()}, r={self.radius:g})"
        if self.kind == "nodes":
            return f"nodes({len(self.nodes)})"
        return f"near({self.mesh.name}, {self.distance:g})"


@dataclass
class Constraint:
    name: str
    type: str
    select: Selector
    where: str
    muscle: str | None = None
    pivot: np.ndarray | None = None
    keys: list[Key] = field(default_factory=list)
    stiffness: float = 0.0
    surface: Path | None = None
    bone: str | None = None       # follows this keyed bone (its pivot and keys)
    to: str | None = None         # soft/sliding tie to this other muscle's surface

    @property
    def moving(self) -> bool:
        return len(self.keys) > 0


@dataclass
class BoneMotion:
    """A bone moving rigidly: ``keys`` about ``pivot`` (3,) m, like a manipulator. ``name`` is
    the bone mesh's file stem (``--bone forearm.obj`` is ``forearm``)."""

    name: str
    pivot: np.ndarray
    keys: list[Key]
    where: str


@dataclass
class ConstraintSet:
    path: Path
    constraints: list[Constraint]
    units: str = "m"
    bones: dict[str, BoneMotion] = field(default_factory=dict)

    def for_muscle(self, name: str) -> list[Constraint]:
        """The constraints that apply to the cage named ``name`` (those without ``muscle`` too)."""
        return [c for c in self.constraints if c.muscle is None or c.muscle == name]

    def files(self) -> list[Path]:
        """Every mesh file the constraints refer to (for hashing and checks)."""
        out: list[Path] = []
        for c in self.constraints:
            out += selector_files(c.select)
            if c.surface is not None:
                out.append(c.surface)
        return sorted(set(out))


def selector_files(s: Selector | None) -> list[Path]:
    """The mesh files a selector reads (its "near" meshes, also inside all/any)."""
    if s is None:
        return []
    return ([s.mesh] if s.mesh is not None else []) + [f for ch in s.children for f in selector_files(ch)]
