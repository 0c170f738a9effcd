"""The sculpt steps on a render surface: a scripted brush op (`brush`) and the resolution of a
sculpt against colliders (`sculpt_resolve`).

Each takes surfaces as paths or `ObjMesh`es (vertices in m), a config whose lengths are in
``units`` (the CLI's --units: a cm scene's ``radius=2.5`` is 2.5 cm) and an optional output path
(None: nothing written), and returns a result with the new `ObjMesh`, the report dict and the
files written. The numerics are `muscle_cli.geometry.brush` and `muscle_cli.geometry.resolve`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from muscle_cli.errors import InputError
from muscle_cli.io.obj import UNITS
from muscle_cli.workflows.common import is_path, surface_input
from muscle_cli.workflows.config import NONNEGATIVE, POSITIVE, Range, choice, number, validate_fields


def vector(value, option: str) -> np.ndarray:
    """(3,) float64 from "X,Y,Z" text or three numbers; `InputError` naming ``option`` otherwise."""
    try:
        parts = value.split(",") if isinstance(value, str) else list(value)
        v = np.array([float(t) for t in parts], dtype=np.float64)
    except (TypeError, ValueError):
        v = np.zeros(0)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{option} {value}: expected three comma-separated numbers X,Y,Z")
    return v


def _is_normal(direction) -> bool:
    return isinstance(direction, str) and direction == "normal"


@dataclass(frozen=True)
class BrushConfig:
    """A brush op; each field is the `muscle brush` option of the same name. center : X,Y,Z (text
    or three numbers), radius, amount (negative pushes in): in ``units``. direction : "normal"
    (each vertex's normal) or a fixed X,Y,Z. falloff : "smooth" or "linear". units : the unit of
    the surface files and of the lengths (None: m)."""

    center: Any
    radius: float = field(metadata={"range": POSITIVE})
    amount: float = field(metadata={"range": Range()})
    direction: Any = "normal"
    falloff: str = choice("smooth", ("smooth", "linear"))
    units: str | None = choice(None, tuple(UNITS))

    def __post_init__(self) -> None:
        validate_fields(self)
        vector(self.center, "--center")
        if not _is_normal(self.direction):
            if np.linalg.norm(vector(self.direction, "--direction")) == 0:
                raise InputError(f"--direction {self.direction}: expected a non-zero vector")


@dataclass
class SculptResult:
    """What a sculpt step made: the ``surface`` (`ObjMesh`, vertices in m, the input's faces, UVs
    and groups), the ``report`` dict, the files written (``outputs``) and the CLI's ``summary``
    (after the output's path)."""

    surface: Any
    report: dict
    outputs: list[Path] = field(default_factory=list)
    summary: str = ""


def _publish(outs, out, out_rep, rep, mesh, V, units: str) -> tuple[dict, list]:
    """Write the sculpted surface and the report (each if asked); (report dict, files written)."""
    import json

    if out is not None:
        rep.output(out)
    with outs:
        if out is not None:
            text = mesh.copy_with(V).to_text(units)
            outs.write(out, lambda p: p.write_text(text))
        doc = rep.finish()
        if out_rep is not None:
            outs.write(out_rep, lambda p: p.write_text(json.dumps(doc, indent=2, sort_keys=False) + "\n"))
        return doc, outs.commit()


def brush(surface, config: BrushConfig, *, output=None, report=None, overwrite: bool = False) -> SculptResult:
    """Displace the vertices within ``config.radius`` of ``config.center`` by ``config.amount``
    along their normals (or a fixed direction), weighted by a smooth or linear falloff.

    surface : a path (OBJ, STL, PLY, OFF, in ``config.units``) or an `ObjMesh` (m). output : the
    sculpted surface (OBJ keeps the input's layout; vertices outside the brush byte for byte);
    report : JSON report; each None: not written. Returns a `SculptResult`; `InputError` for bad
    input or an output that may not be written.
    """
    from muscle_cli.geometry.brush import brush as displace
    from muscle_cli.io.atomic import Outputs
    from muscle_cli.io.obj import units_scale
    from muscle_cli.io.report import Report

    cfg = config
    units = cfg.units or "m"  # surfaces carry no units marker: metres unless told
    s = units_scale(units)
    c = vector(cfg.center, "--center") * s
    d = "normal" if _is_normal(cfg.direction) else vector(cfg.direction, "--direction")
    outs = Outputs(overwrite=overwrite, inputs=[surface] if is_path(surface) else [])
    out = outs.add(output)
    out_rep = outs.add(report, option="--report")
    mesh, _ = surface_input(surface, units, "surface")
    V2 = displace(mesh.vertices, mesh.triangles, c, cfg.radius * s, cfg.amount * s, d, cfg.falloff)
    moved = np.any(V2 != mesh.vertices, axis=1)
    rep = Report("brush", units)
    if is_path(surface):
        rep.input("surface", surface)
    rep["moved_vertices"] = int(moved.sum())
    rep["max_displacement_m"] = float(np.max(np.linalg.norm(V2 - mesh.vertices, axis=1))) if len(V2) else 0.0
    doc, written = _publish(outs, out, out_rep, rep, mesh, V2, units)
    summary = f"moved {int(moved.sum())} of {len(V2)} vertices, max {rep['max_displacement_m'] * 1e3:.3f} mm"
    return SculptResult(mesh.copy_with(V2), doc, written, summary)


@dataclass(frozen=True)
class SculptResolveConfig:
    """Each field is the `muscle sculpt-resolve` option of the same name. offset : stop this far
    short of a collider; epsilon : motions at or below this count as unchanged; both in
    ``units`` (None: m), the unit of the surface files too."""

    offset: float = number(0.0, NONNEGATIVE)
    epsilon: float = number(0.0, NONNEGATIVE)
    units: str | None = choice(None, tuple(UNITS))

    def __post_init__(self) -> None:
        validate_fields(self)


def _colliders(colliders, units: str, rep) -> tuple[list, list]:
    """(BVHs, labels) of the collider surfaces (paths, recorded as the report's inputs, or
    ObjMeshes), each closed."""
    from muscle_cli.geometry.bvh import BVH

    bvhs, labels = [], []
    for i, c in enumerate(colliders):
        m, label = surface_input(c, units, f"colliders[{i}]", "collider", closed=True)
        if is_path(c):
            rep.input(f"collider:{c}", c)
        bvhs.append(BVH.build(m.vertices, m.triangles))
        labels.append(label)
    return bvhs, labels


def sculpt_resolve(before, after, colliders, config: SculptResolveConfig | None = None, *, output=None, report=None,
                   overwrite: bool = False) -> SculptResult:
    """Stop every sculpted vertex at the first collider hit along its motion from ``before`` to
    ``after`` (``config.offset`` short of it); vertices the sculpt did not move, and moved ones that
    hit nothing, come back exactly as in ``after``.

    before, after : two states of one surface (paths in ``config.units`` or `ObjMesh`es, m);
    colliders : closed surfaces (paths or ObjMeshes). output : the resolved surface; report : JSON
    report; each None: not written. Returns a `SculptResult`; `InputError` for bad input.
    """
    import logging

    from muscle_cli.geometry.resolve import resolve
    from muscle_cli.io.atomic import Outputs
    from muscle_cli.io.meshes import check_same_mesh
    from muscle_cli.io.obj import units_scale
    from muscle_cli.io.report import Report

    cfg = config if config is not None else SculptResolveConfig()
    units = cfg.units or "m"  # surfaces carry no units marker: metres unless told
    colliders = list(colliders)
    outs = Outputs(overwrite=overwrite, inputs=[p for p in (before, after, *colliders) if is_path(p)])
    out = outs.add(output)
    out_rep = outs.add(report, option="--report")
    (s1, l1), (s2, l2) = surface_input(before, units, "before"), surface_input(after, units, "after")
    check_same_mesh(s1, s2, l1, l2)
    rep = Report("sculpt-resolve", units)
    for role, p in (("before", before), ("after", after)):
        if is_path(p):
            rep.input(role, p)
    bvhs, names = _colliders(colliders, units, rep)
    rep.component("bvh")
    sc = units_scale(units)
    res = resolve(s1.vertices, s2.vertices, bvhs, cfg.offset * sc, cfg.epsilon * sc)
    rep["moved"] = int(res.moved.sum())
    rep["stopped"] = int(res.stopped.sum())
    rep["max_stop_distance_m"] = float(res.shortfall.max()) if len(res.shortfall) else 0.0
    rep["colliders_considered"] = [names[i] for i in res.considered]
    rep["colliders_skipped"] = [names[i] for i in res.skipped]
    rep["offset_m"] = cfg.offset * sc
    rep["started_inside"] = int(res.started_inside.sum())
    if res.started_inside.any():
        logging.getLogger("muscle_cli").warning(
            "%d sculpted vertices start inside a collider in %s (that state was not resolved); they are left where "
            "%s puts them", int(res.started_inside.sum()), l1, l2)
    doc, written = _publish(outs, out, out_rep, rep, s2, res.V, units)
    summary = (f"{rep['moved']} vertices sculpted, {rep['stopped']} stopped at a collider (max "
               f"{rep['max_stop_distance_m'] * 1e3:.3f} mm short); colliders considered {len(res.considered)}, "
               f"skipped {len(res.skipped)}")
    return SculptResult(s2.copy_with(res.V), doc, written, summary)
