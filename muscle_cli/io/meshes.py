"""Mesh files by suffix (a small registry, after meshio's ``_helpers``): surfaces and tet cages.

Surfaces: ``.obj`` is read and written by our own OBJ code (it keeps the artist's faces, UVs,
groups and vertex order); ``.stl``, ``.ply`` and ``.off`` go through meshio as plain triangles.
Cages: ``.vtu`` (our contract, see `muscle_cli.io.cage`); ``.vtk`` and ``.msh`` are read as bare
cages through meshio.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from muscle_cli.errors import InputError
from muscle_cli.io.obj import ObjMesh, read_obj, units_scale

SURFACE_FORMATS = {".obj": "Wavefront OBJ", ".stl": "STL", ".ply": "PLY", ".off": "OFF"}
CAGE_FORMATS = {".vtu": "VTK XML unstructured grid", ".vtk": "legacy VTK", ".msh": "Gmsh"}


def check_suffix(path: str | Path, formats: dict[str, str], what: str) -> str:
    """The lower-case suffix of ``path`` if it is one of ``formats``, else `InputError` listing them."""
    suf = Path(path).suffix.lower()
    if suf not in formats:
        known = ", ".join(f"{k} ({v})" for k, v in formats.items())
        raise InputError(f"{path}: unknown {what} file suffix {suf or '(none)'!r}; known: {known}")
    return suf


def read_surface(path: str | Path, units: str | None = "m", *, closed: bool = True, what: str = "surface") -> ObjMesh:
    """Read a surface mesh in ``units`` (None: metres; these formats carry no unit) and validate
    it (`validate_surface`): finite, non-degenerate and, when ``closed``, watertight, manifold,
    consistently and outwardly oriented. A surface whose size is not a body part's in ``units``
    is warned about (`muscle_cli.io.units.size_warning`: "did you mean --units mm?")."""
    from muscle_cli.geometry.surface import validate_surface
    from muscle_cli.io.units import warn_size

    units = units or "m"
    p = Path(path)
    suf = check_suffix(p, SURFACE_FORMATS, what)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    if suf == ".obj":
        mesh = read_obj(p, units)
    else:
        import meshio

        try:
            m = meshio.read(p)
        except Exception as e:
            raise InputError(f"{p}: cannot read as {SURFACE_FORMATS[suf]} ({type(e).__name__}: {' '.join(str(e).split())[:200]})") from None
        tris = [c.data for c in m.cells if c.type == "triangle"]
        if len(m.points) == 0 or not tris:
            raise InputError(f"{p}: empty mesh (no {'points' if len(m.points) == 0 else 'triangles'})")
        V = np.asarray(m.points, dtype=np.float64)[:, :3] * units_scale(units)
        mesh = ObjMesh.from_triangles(V, np.concatenate(tris), units=units)
        mesh.path = p
    # before validating: an invalid surface (which tetra --repair may still mend) is warned about too
    warn_size(p, mesh.vertices, units)
    validate_surface(mesh.vertices, mesh.triangles, str(p), closed=closed, face_of_triangle=mesh.triangle_face)
    return mesh


def write_surface(path: str | Path, mesh: ObjMesh, units: str | None = None) -> None:
    """Write a surface by suffix (OBJ keeps the source file's layout). Not atomic by itself."""
    p = Path(path)
    suf = check_suffix(p, SURFACE_FORMATS, "surface")
    if suf == ".obj":
        p.write_text(mesh.to_text(units), encoding="utf-8", errors="surrogateescape")
        return
    import meshio

    scale = units_scale(units or mesh.units)
    meshio.write(p, meshio.Mesh(mesh.vertices / scale, [("triangle", mesh.triangles)]),
                 file_format={".stl": "stl", ".ply": "ply", ".off": "off"}[suf])


def read_cage_file(path: str | Path, units: str | None = None, units_from: str | None = None):
    """Read a tet cage by suffix (see `muscle_cli.io.cage.read_cage`: ``units`` None follows the
    file's own units marker, else metres; ``Cage.units`` is the unit it was read in)."""
    from muscle_cli.io.cage import read_cage

    check_suffix(path, CAGE_FORMATS, "tet cage")
    return read_cage(path, units, units_from=units_from)


def check_same_mesh(s1, s2, path1, path2, hint: str = "") -> None:
    """`InputError` unless ObjMeshes ``s1`` (from ``path1``) and ``s2`` (from ``path2``) are two
    states of one mesh: the same vertex count and the same faces. ``hint`` is added to the
    expectation in the message (which file is which)."""
    expected = "expected two states of the same mesh" + (f" ({hint})" if hint else "")
    if len(s1.vertices) != len(s2.vertices):
        raise InputError(f"{path2}: has {len(s2.vertices)} vertices but {path1} has {len(s1.vertices)}; {expected}")
    if not (np.array_equal(s1.face_offsets, s2.face_offsets) and np.array_equal(s1.face_vertices, s2.face_vertices)):
        raise InputError(f"{path2}: its faces differ from {path1}'s ({s2.n_faces} vs {s1.n_faces} faces); {expected}")
