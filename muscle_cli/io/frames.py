"""Frame outputs of `muscle simulate`: a VTU series with a ``.pvd`` index per muscle (ParaView
opens it as a time series), an OBJ sequence of the render meshes, and a USD cache.

Layout under the output folder::

    NAME.pvd                 the index (time of every frame)
    NAME/NAME.0000.vtu ...   the cage per frame: points, point data rest and displacement,
                             cell data fibre, region, activation, fibre_stretch, stress_vm (Pa),
                             field data units (lengths in --units, see muscle_cli.io.units)
    NAME/NAME.0000.obj ...   the render mesh per frame (the input OBJ's faces, UVs, groups kept)

The USD cache (usd-core's ``pxr``) holds one ``UsdGeom.Mesh`` per muscle under ``/muscles`` with
time-sampled points (one sample per frame, time code = frame number, ``timeCodesPerSecond`` =
the frame rate), and the bones under ``/bones`` (keyed bones as a time-sampled transform), Z up,
``metersPerUnit`` from ``--units``.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from muscle_cli.io.obj import units_scale


def frame_name(name: str, i: int, ext: str) -> str:
    return f"{name}/{name}.{i:04d}.{ext}"


def write_frame_vtu(path: Path, x, tets, rest, cell_data: dict, units: str = "m") -> None:
    """One cage frame: x (n,3) float64 m, tets (m,4) int64, rest (n,3) float64 m; cell_data name ->
    (m,) or (m,3) arrays. Lengths are written in ``units``, which the field data ``units`` records."""
    import meshio

    from muscle_cli.io.units import marker_fields
    from muscle_cli.io.vtu import write_vtu

    s = 1.0 / units_scale(units)
    cd = {k: [np.asarray(v)] for k, v in cell_data.items()}
    m = meshio.Mesh(np.asarray(x) * s, [("tetra", np.asarray(tets, dtype=np.int64))],
                    point_data={"rest": np.asarray(rest) * s, "displacement": (np.asarray(x) - rest) * s},
                    cell_data=cd)
    write_vtu(path, m, marker_fields(units))


def pvd_text(entries: list[tuple[float, str]]) -> str:
    """A ParaView collection: (time s, relative file) per frame."""
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, f in entries:
        lines.append(f'    <DataSet timestep="{t:.9g}" group="" part="0" file={quoteattr(f)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    return "\n".join(lines)


def write_usd(path: Path, fps: float, muscles: list, bones: list, units: str = "m") -> None:
    """A USD cache. muscles: list of (name, face_counts (f,) int, face_indices (k,) int, frames
    list of (n,3) m arrays); bones: list of (name, V (n,3) m, counts, indices, matrices list of
    (4,4) per frame or None for a static bone)."""
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    s = 1.0 / units_scale(units)
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, units_scale(units))
    n = max((len(m[3]) for m in muscles), default=1)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(max(n - 1, 0))
    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))
    UsdGeom.Xform.Define(stage, "/muscles")
    for name, counts, idx, frames in muscles:
        mesh = UsdGeom.Mesh.Define(stage, Sdf.Path("/muscles").AppendChild(_usd_name(name)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.asarray(counts, dtype=np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(idx, dtype=np.int32)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        pts = mesh.CreatePointsAttr()
        for f, P in enumerate(frames):
            pts.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(np.asarray(P) * s, dtype=np.float32)), Usd.TimeCode(f))
    if bones:
        UsdGeom.Xform.Define(stage, "/bones")
    for name, V, counts, idx, mats in bones:
        mesh = UsdGeom.Mesh.Define(stage, Sdf.Path("/bones").AppendChild(_usd_name(name)))
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.asarray(counts, dtype=np.int32)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.asarray(idx, dtype=np.int32)))
        mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
        mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(np.asarray(V) * s, dtype=np.float32)))
        if mats is not None:
            op = mesh.AddTransformOp()
            for f, M in enumerate(mats):
                M = np.array(M, dtype=np.float64)
                M[:3, 3] *= s
                op.Set(Gf.Matrix4d(*M.T.ravel().tolist()), Usd.TimeCode(f))  # USD: row vectors
    stage.GetRootLayer().Save()


def _usd_name(name: str) -> str:
    out = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in name)
    return out if out and not out[0].isdigit() else "_" + out
