"""The colliders of a placement: bones and other muscles, all rigid while one muscle is placed.

Each bone is a grid SDF of its surface (`muscle_cli.geometry.sdf`, cached on disk by
`muscle_cli.workflows.sdf_cache` when a cache folder is given, else built in memory). Each other
muscle is, by default, a grid SDF of its render surface too (``muscle_collider="sdf"``), or the
exact BVH distance to it (``"bvh"``, the paper's choice).

Why an SDF for a rigid neighbour. The exact distance to a scan-derived surface (BodyParts3D:
bumps at the scale of its ~1 mm facets) has a kink wherever the closest facet changes, and those
kinks lie inside the offset hull, next to every bump. The penalty's Gauss-Newton Hessian cannot see
them, so Newton falls back to line-search cuts and converges linearly, if at all: the BodyParts3D
long head placed against the humerus, the radius and the brachialis left 325 of 350 steps
unconverged with the BVH, did not come to rest in 3 s and ended 1.75 mm inside the brachialis
(6 min). With the brachialis as a 1 mm trilinear SDF, whose interpolant averages the facets' kinks
over a voxel (its error on a surface of curvature radius R is at most h^2 / (4 R), see
`default_voxel`), the same run left 5 of 228 steps unconverged, settled 1.8 s after the last key
and ended 0 mm inside it (12 s). Inside/outside is the generalised winding number's in both, so
self-intersections and debris shells of scan meshes cannot flip it. In a simulation the other
muscles deform, so `muscle simulate` keeps the BVH (refitted each step).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

MUSCLE_COLLIDERS = ("sdf", "bvh")


def default_cache_dir() -> Path:
    """The CLI's SDF cache folder: $XDG_CACHE_HOME/muscle_cli/sdf (default ~/.cache/...)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "muscle_cli" / "sdf"


@dataclass
class Colliders:
    """What `placement_colliders` built: ``colliders`` (the contact term's), ``names`` (file
    stems, the report's keys), ``sdf`` (one dict per grid: surface path, voxel m, shape, cache hit,
    build or load time s) and ``components`` (report components: "sdf" and/or "bvh")."""

    colliders: list = field(default_factory=list)
    names: list = field(default_factory=list)
    sdf: list = field(default_factory=list)
    components: list = field(default_factory=list)


def _grid(V, T, voxel, offset, cache):
    """The GridSDF of surface V (n,3) m, T (t,3) int64: voxel m (None: `default_voxel`),
    padded by 4 voxels plus twice the collision offset (m), via the disk cache (None: built in
    memory, nothing read or written); and (voxel m, cache hit, build or load time s)."""
    from muscle_cli.geometry.sdf import GridSDF, default_voxel
    from muscle_cli.workflows.sdf_cache import load_or_build

    vox = voxel if voxel else default_voxel(V)
    t0 = time.perf_counter()
    if cache is None:
        sdf, hit = GridSDF.build(V, T, vox, 4 * vox + 2 * offset), False
    else:
        sdf, hit = load_or_build(V, T, vox, 4 * vox + 2 * offset, cache)
    return sdf, vox, bool(hit), time.perf_counter() - t0


def sdf_colliders(kind: str, surfaces, *, offset, voxel=None, cache=None, motions=None) -> list:
    """One grid-SDF collider per surface: [(name, SDFCollider, info)].

    kind : the info's key of the surface ("bone" or "muscle"). surfaces : list of (path or name,
    V (n,3) float64 m, T (t,3) int64); a surface is named by its file stem. offset : collision
    offset, m (the grids' padding covers it). voxel : SDF voxel edge, m (None: from each
    surface's size). cache : folder of cached SDFs (None: built in memory). motions : {name:
    `BoneMotion`} of keyed bones (simulate's; None: all static, and the info says nothing of
    motion). info : {kind: path, "voxel_m", "shape", "cache_hit"[, "moving"], "time_s"}, the
    reports' ``sdf`` entries."""
    from muscle_cli.fem.colliders import SDFCollider

    out = []
    for path, V, T in surfaces:
        sdf, vox, hit, secs = _grid(V, T, voxel, offset, cache)
        name = Path(path).stem
        info = {kind: str(path), "voxel_m": vox, "shape": list(sdf.shape), "cache_hit": hit}
        motion = None
        if motions is not None:
            motion = motions.get(name)
            info["moving"] = motion is not None
        info["time_s"] = secs
        col = SDFCollider(sdf, motion.keys, motion.pivot) if motion else SDFCollider(sdf)
        out.append((name, col, info))
    return out


def placement_colliders(bones, muscles, *, offset, voxel=None, cache=None, muscle_collider="sdf") -> Colliders:
    """Colliders for placing one muscle.

    bones : list of (path, V (n,3) float64 m, T (t,3) int64); muscles : the same for each other
    muscle's render surface at its current pose. offset : collision offset, m (the grids' padding
    covers it). voxel : SDF voxel edge, m, for every grid (None: from each surface's size).
    cache : folder of cached SDFs (None: no cache, the grids are built in memory).
    muscle_collider : "sdf" or "bvh" (module docstring)."""
    if muscle_collider not in MUSCLE_COLLIDERS:
        raise ValueError(f"muscle_collider: expected one of {MUSCLE_COLLIDERS}, got {muscle_collider!r}")
    out = Colliders()
    for kind, surfaces in (("bone", bones), ("muscle", muscles if muscle_collider == "sdf" else [])):
        for name, col, info in sdf_colliders(kind, surfaces, offset=offset, voxel=voxel, cache=cache):
            out.colliders.append(col)
            out.names.append(name)
            out.sdf.append(info)
    if out.sdf:
        out.components.append("sdf")
    if muscles and muscle_collider == "bvh":
        from muscle_cli.fem.colliders import SurfaceCollider
        from muscle_cli.geometry.bvh import BVH

        for path, V, T in muscles:
            out.colliders.append(SurfaceCollider(BVH.build(V, T), V))
            out.names.append(Path(path).stem)
        out.components.append("bvh")
    return out
