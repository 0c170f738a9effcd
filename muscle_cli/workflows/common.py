"""What the workflows share about their inputs and results: telling a path from an in-memory
object, checking an in-memory cage or bone as a file read is checked, and collecting the
warnings about an outcome (a result carries them; the CLI prints them after its line)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from muscle_cli.errors import InputError


def is_path(obj) -> bool:
    """Whether ``obj`` names a file (a str or an os.PathLike), as opposed to an in-memory object."""
    return isinstance(obj, (str, os.PathLike))


def input_file(obj) -> Path | None:
    """The file an input is (a path) or came from (an in-memory object's ``path``), if any."""
    return Path(obj) if is_path(obj) else getattr(obj, "path", None)


def surface_input(s, units: str, name: str, what: str = "surface", closed: bool = False):
    """(ObjMesh, label) of a path read in ``units`` (``what`` it is, for messages) or an `ObjMesh`
    checked as a file read is; ``name`` is the argument, for an object of another kind."""
    from muscle_cli.geometry.surface import validate_surface
    from muscle_cli.io.meshes import read_surface
    from muscle_cli.io.obj import ObjMesh

    if isinstance(s, ObjMesh):
        label = str(s.path) if s.path is not None else f"<{name}>"
        validate_surface(s.vertices, s.triangles, label, closed=closed, face_of_triangle=s.triangle_face)
        return s, label
    if not is_path(s):
        raise InputError(f"{name}: expected a surface path or an ObjMesh, got {type(s).__name__}")
    return read_surface(s, units, closed=closed, what=what), str(s)


def cage_outputs(outs, output, report, preview) -> dict:
    """Declare a cage-writing step's outputs on ``outs`` (`muscle_cli.io.atomic.Outputs`): the VTU
    (``--output``, which must be .vtu), its render sidecar, ``--report`` and ``--preview``; returns
    {"vtu", "side", "report", "preview"} (None where not asked for)."""
    from muscle_cli.io.cage import render_sidecar

    vtu = outs.add(output, "--output")
    paths = {"vtu": vtu, "side": outs.add(render_sidecar(vtu), "--output (render sidecar)") if vtu else None,
             "report": outs.add(report, "--report"), "preview": outs.add(preview, "--preview")}
    if vtu is not None and vtu.suffix.lower() != ".vtu":
        raise InputError(f"--output {vtu}: expected a .vtu file")
    return paths


def check_cage(cage, label: str) -> None:
    """`InputError` unless an in-memory cage's arrays are what a cage file read gives."""
    P, T = cage.points, cage.tets
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0 or not np.isfinite(P).all():
        raise InputError(f"{label}: points must be a non-empty (n,3) array of finite coordinates in m")
    if T.ndim != 2 or T.shape[1] != 4 or len(T) == 0 or T.min() < 0 or T.max() >= len(P):
        raise InputError(f"{label}: tets must be a non-empty (m,4) array of node indices 0 to {len(P) - 1}")


def bone_arrays(bone, i: int):
    """(name, V (n,3) float64 m, T (t,3) int64) of an in-memory bone ``bones[i]``, a (name, V, T)
    tuple, checked as a file read is."""
    from muscle_cli.geometry.surface import validate_surface

    if not (isinstance(bone, tuple) and len(bone) == 3):
        raise InputError(f"bones[{i}]: expected a surface path or a (name, V (n,3) m, T (t,3)) tuple")
    name, V, T = bone
    V, T = np.ascontiguousarray(V, dtype=np.float64), np.asarray(T)
    if V.ndim != 2 or V.shape[1] != 3 or T.ndim != 2 or T.shape[1] != 3 or not np.issubdtype(T.dtype, np.integer):
        raise InputError(f"bone {name}: expected V (n,3) float and T (t,3) int arrays, got {V.shape}, {T.shape}")
    T = np.ascontiguousarray(T, dtype=np.int64)
    if len(T) and (T.min() < 0 or T.max() >= len(V)):
        raise InputError(f"bone {name}: triangles reference vertices outside 0 to {len(V) - 1}")
    validate_surface(V, T, f"bone {name}")
    return str(name), V, T


class Collect:
    """A logger stand-in that keeps the warnings (`muscle_cli.fem.integrate.warn_outcome` takes a
    logger): ``lines`` are the messages, formatted."""

    def __init__(self):
        self.lines: list[str] = []

    def warning(self, msg: str, *args) -> None:
        self.lines.append(msg % args if args else msg)
