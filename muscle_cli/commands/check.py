"""`muscle check FILE...`: validate inputs and print a one-screen summary of each.

Kinds by suffix: surfaces (.obj .stl .ply .off), tet cages (.vtu .vtk .msh), JSON (constraints
or activation, told apart by their keys), pipeline specs (.yaml .yml). Exit 2 on the first
invalid file, so CI jobs can use it as a gate.
"""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from muscle_cli.commands.options import FilePath, common, units_opt
from muscle_cli.errors import InputError
from muscle_cli.io.meshes import CAGE_FORMATS, SURFACE_FORMATS

KNOWN = {**SURFACE_FORMATS, **CAGE_FORMATS, ".json": "constraints or activation", ".yaml": "pipeline spec",
         ".yml": "pipeline spec"}


def _bounds(V: np.ndarray) -> str:
    lo, hi = V.min(axis=0), V.max(axis=0)
    return f"[{lo[0]:.4g}, {lo[1]:.4g}, {lo[2]:.4g}] .. [{hi[0]:.4g}, {hi[1]:.4g}, {hi[2]:.4g}] m"


def check_surface(path: Path, units: str, allow_open: bool) -> list[str]:
    from muscle_cli.geometry.diagnose import diagnose, findings
    from muscle_cli.geometry.surface import signed_volume, topology
    from muscle_cli.io.meshes import read_surface

    m = read_surface(path, units, closed=not allow_open)
    sizes = m.polygon_sizes()
    topo = topology(m.triangles, len(m.vertices))
    diag = diagnose(m.vertices, m.triangles)
    found = findings(diag)
    kinds = ", ".join(f"{int((sizes == k).sum())} {name}" for k, name in ((3, "tris"), (4, "quads")) if (sizes == k).any())
    if (sizes > 4).any():
        kinds += f", {int((sizes > 4).sum())} n-gons"
    head = f"{path}: surface OK" if not found else (
        f"{path}: surface usable, {len(found)} finding(s): tetra --target-tets meshes it as said below; "
        "tetra --max-volume alone needs it clean")
    lines = [
        head,
        f"  vertices {len(m.vertices)}, faces {m.n_faces} ({kinds}), triangles {len(m.triangles)}",
        f"  bounds {_bounds(m.vertices)}",
        f"  closed {topo.closed}, manifold {topo.manifold}, oriented {topo.oriented}, components {topo.components}"
        + (f", volume {signed_volume(m.vertices, m.triangles):.6g} m^3" if topo.closed else ""),
        f"  groups {', '.join(m.groups) if m.groups else '(none)'}; uv {m.has_uv}; normals {m.has_normals}",
        f"  shells {len(diag.shells)}, self-intersecting triangles {diag.intersecting_triangles}, "
        f"sliver triangles {diag.slivers} (min corner {diag.min_angle_deg:.2g} deg)",
    ]
    return lines + [f"  - {line}" for line in found]


def check_cage(path: Path, units: str) -> list[str]:
    from muscle_cli.io.cage import boundary_faces, tet_signed_volumes
    from muscle_cli.io.meshes import read_cage_file

    c = read_cage_file(path, units)
    X = c.rest_points()
    vol = tet_signed_volumes(X, c.tets)
    cur = tet_signed_volumes(c.points, c.tets)
    lines = [
        f"{path}: tet cage OK",
        f"  nodes {c.n_nodes}, tets {c.n_tets}, boundary faces {len(boundary_faces(c.tets))}",
        f"  bounds {_bounds(c.points)}",
        f"  rest volume {vol.sum():.6g} m^3 (tet volumes {vol.min():.3g} .. {vol.max():.3g}); "
        f"inverted in current shape {int((cur <= 0).sum())}",
        f"  rest shape {'separate (point data rest)' if c.rest is not None else '= points'}; "
        f"fibres {'yes' if c.fibre is not None else 'none (isotropic)'}; "
        f"regions belly {int((c.region == 0).sum())}, tendon {int((c.region == 1).sum())}",
        f"  render mesh {'embedded, ' + str(len(c.embed_tet)) + ' vertices' if c.render is not None else 'none (the boundary surface serves)'}",
        f"  file units {c.units} ({'its field data units' if c.units_marked else '--units' if units else 'no units marker: metres'})",
    ]
    return lines


def load_meshes(cs, cache: dict) -> int:
    """Read every mesh the constraints ``cs`` name into ``cache`` (path -> ObjMesh), as `place`
    and `simulate` read them (`muscle_cli.geometry.selectors.selector_mask` for ``near`` meshes,
    `muscle_cli.fem.constraints.bind_constraints` for sliding surfaces), so that check refuses
    what they would; returns how many."""
    from muscle_cli.io.meshes import read_surface

    def near(s):
        return [s] if s.kind == "near" else [n for ch in s.children for n in near(ch)]

    for c in cs.constraints:
        named = [(s.mesh, "near mesh") for s in near(c.select)] + ([(c.surface, "sliding surface")] if c.surface else [])
        for mesh, what in named:
            if str(mesh) not in cache:
                cache[str(mesh)] = read_surface(mesh, cs.units, closed=False, what=what)
    return len(cache)


def check_json(path: Path, cage_path: str | None, units: str) -> list[str]:
    from muscle_cli.io.validate import load_json

    data = load_json(path)
    if isinstance(data, dict) and "constraints" in data:
        from muscle_cli.io.constraints import parse_constraints

        cs = parse_constraints(data, path)
        lines = [f"{path}: constraints OK ({len(cs.constraints)}, units {cs.units})"]
        for b in cs.bones.values():
            lines.append(f"  bone {b.name}: keyed, {len(b.keys)} keys to t={b.keys[-1].time:g} s about "
                         f"{[round(float(v), 6) for v in b.pivot]}")
        cage = None
        if cage_path:
            from muscle_cli.io.meshes import read_cage_file

            cage = read_cage_file(cage_path, units)
        cache: dict = {}
        if load_meshes(cs, cache):
            lines.append(f"  meshes: {len(cache)} read and valid ({', '.join(Path(k).name for k in cache)})")
        for c in cs.constraints:
            extra = f", {len(c.keys)} keys to t={c.keys[-1].time:g} s" if c.keys else ""
            if c.bone is not None:
                extra = f", follows bone {c.bone}"
            if c.to is not None:
                extra += f", tied to muscle {c.to}"
            if c.type != "hard":
                extra += f", stiffness {c.stiffness:g} N/m"
            if c.surface is not None:
                extra += f", on {c.surface.name}"
            picked = ""
            if cage is not None and (c.muscle is None or c.muscle == Path(cage_path).stem):
                from muscle_cli.geometry.selectors import select_nodes
                from muscle_cli.io.meshes import MeshReader

                idx = select_nodes(c, cage.points, Path(cage_path).name, str(path), MeshReader(cs.units, cache))
                picked = f" -> {len(idx)} of {cage.n_nodes} nodes"
            elif cage is not None:
                picked = f" (for muscle {c.muscle!r}, not {Path(cage_path).stem!r})"
            lines.append(f"  {c.name}: {c.type}{' [' + c.muscle + ']' if c.muscle else ''} {c.select.describe()}{extra}{picked}")
        return lines
    if isinstance(data, dict) and "keys" in data:
        from muscle_cli.io.activation import parse_activation

        a = parse_activation(data, path)
        return [f"{path}: activation OK ({len(a.times)} keys, t {a.times[0]:g}..{a.times[-1]:g} s, "
                f"values {a.values.min():g}..{a.values.max():g})"]
    raise InputError(f"{path}: not a constraints or activation file; expected a top-level 'constraints' or 'keys' key")


def check_spec(path: Path) -> list[str]:
    """A pipeline spec, validated by the same code as `muscle run --validate` (muscle_cli.io.spec)."""
    from muscle_cli.io.spec import load_spec

    spec = load_spec(path)
    lines = [f"{path}: pipeline spec OK ({len(spec.steps)} steps, version {spec.version}; cache {spec.cache or '(none)'})"]
    for st in spec.ordered():
        needs = ", ".join(f"step {d}" for d in sorted(st.deps))
        lines.append(f"  {st.label}: {len(st.inputs)} inputs, {len(st.outputs)} outputs" + (f"; needs {needs}" if needs else ""))
    return lines


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("files", nargs=-1, required=True, type=FilePath(dir_okay=False))
@click.option("--cage", "cage_path", type=FilePath(dir_okay=False), default=None,
              help="Evaluate constraint selectors on this cage and print how many nodes each picks.")
@click.option("--allow-open", is_flag=True, help="Accept open surfaces (default: surfaces must be closed manifolds).")
@units_opt
@common
def command(files: tuple[str, ...], cage_path: str | None, allow_open: bool, units: str) -> None:
    """Validate input files and print a one-screen summary of each.

    Exits 2 on the first invalid file with a one-line message naming the file, the field and
    what was expected. A VTU is read in the units its field data 'units' gives (a different
    --units is an error); a mesh whose size is not a body part's (1 mm to 10 m) in the units it
    is read in is warned about, with the --units that would fit.

    \b
    Examples:
      muscle check sample_data/biceps.obj sample_data/humerus.obj
      muscle check sample_data/place_biceps.json
      muscle check --units cm maya_export.obj
    """
    for f in files:
        p = Path(f)
        suf = p.suffix.lower()
        if suf not in KNOWN:
            known = ", ".join(f"{k} ({v})" for k, v in KNOWN.items())
            raise InputError(f"{p}: unknown file suffix {suf or '(none)'!r}; known: {known}")
        if not p.is_file():
            raise InputError(f"{p}: no such file")
        if suf in SURFACE_FORMATS:
            lines = check_surface(p, units, allow_open)
        elif suf in CAGE_FORMATS:
            lines = check_cage(p, units)
        elif suf == ".json":
            lines = check_json(p, cage_path, units)
        else:
            lines = check_spec(p)
        click.echo("\n".join(lines))
