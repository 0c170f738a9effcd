"""The wrap deformer: carry a tet cage and its fibre field to a sculpted render surface.

After a sculpt, the render surface goes from ``S1`` (the state the cage carries) to ``S2``; the
sculpted shape becomes the new rest pose, and the cage follows it without a new
tetrahedralisation (paper, "Sculpting": "a custom wrap deformer based on closest point distances
and adjustable falloff ... deforms the internal nodes of the cage mesh and the associated fibre
field"; docs/REFERENCES.md "Wrap").

Displacement of the cage nodes (`wrap_nodes`). The sculpt's per-vertex displacement
``d = S2 - S1`` is split into a rigid part and a residual:

1. **Rigid part** ``G(x) = R x + t``: the rigid motion that the unsculpted part of the surface
   follows (`rigid_part`). It is a least-squares (Kabsch) fit, weighted by vertex area, over
   the *inliers*: the vertices whose residual is at most ``max(tol, weighted median)``, found by
   re-fitting until the inlier set stops changing (a trimmed least-squares fit: the sculpted
   vertices, being the minority, drop out). ``tol`` is ``RIGID_TOL`` times the surface's
   bounding-box diagonal. A fit that moves no inlier by more than ``tol`` *is* the identity and
   is snapped to it, so a local sculpt has exactly no rigid part. (A sculpt that moves the
   whole surface non-rigidly has no such majority: its rigid part is that of the half of the
   surface that moves most rigidly, and the rest is residual.)
2. **Residual** ``r_i = S2_i - G(S1_i)`` per render vertex, set to exactly zero where it is
   within ``tol`` (round-off: of the fit, or of two files written from slightly different
   computations of the same state).

Every node ``x`` then moves to ``G(x) + w(dist) r(cp(x))``: ``cp(x)`` is its closest point on S1
(BVH, exact), ``r(cp)`` the residual interpolated barycentrically on the closest triangle, and
``w`` the falloff of the node's distance to S1, ``smoothstep(1 - dist / falloff)`` (1 at the
surface, 0 from ``falloff`` on, C1 at both ends; ``falloff = inf`` is no falloff). Boundary
nodes of the cage take ``w = 1``: they carry the cage's shape, so they follow the sculpt fully.
Consequences, each tested: a rigid motion of S2 moves the whole cage rigidly (the residual is
round-off); S2 == S1 leaves every node bitwise unchanged; a local sculpt moves no node whose
closest triangle on S1 has no sculpted corner, nor any inner node farther than ``falloff`` from
S1.

Why a rigid part first: the falloff attenuates a displacement with depth, which is right for a
local dent (the tissue under it follows less the deeper it is) but would shear a cage that the
sculpt moved as a whole. Only the residual is local, so only it is attenuated.

Fibres (`carry_fibres`): the fibre field is a set of material line elements, so it is pushed
forward by each tet's deformation gradient from the old rest shape to the new one,
``a' = F a / |F a|``, ``F = Ds(x') Dm(X)^-1`` (docs/REFERENCES.md "Wrap"). This includes the stretch and
shear of the sculpt (a bent muscle bends its fibres), which the rotation of the polar
decomposition ``F = R U`` alone would drop; for a rigid motion both give ``R a``. Where ``|F a|``
vanishes (a tet flattened along its fibre, only before repair) the polar rotation is used.

Quality (`tet_measures`, `quality_summary`, `bad_tets`): a tet is bad when it is inverted (volume
<= 0) or degraded: its smallest dihedral angle fell below ``min_dihedral`` and below `DEGRADED`
times its value before the wrap. Bad tets are repaired by a quasistatic elastic relaxation of
the inner nodes around them (`node_rings` picks them); that runs the FEM solver, so it is in the
workflow layer (`muscle_cli.workflows.wrap_repair`), as is the whole step on arrays
(`muscle_cli.workflows.wrap.wrap_cage`): geometry does not import fem.

Containment (`containment`): signed distance of the render vertices to the cage's boundary
surface (BVH, positive outside): "inside" is what the embedding treats as inside, up to its
1e-10 barycentric tolerance.

Plain arrays throughout: positions (n,3) float64 m, tets (m,4) int64 positively oriented,
surfaces (k,3) float64 m with (t,3) int64 triangles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit, prange

from muscle_cli.geometry.selectors import triangle_barycentric

# Rigid-part inlier tolerance, relative to the surface's bounding-box diagonal: far above the
# round-off of a rigid motion written as OBJ text (lossless repr: ~1e-16 relative) and far below
# any sculpt detail (1e-9 of a 0.35 m arm is 0.35 nm).
RIGID_TOL = 1e-9
# Default falloff, in units of the depth of the deepest cage node below S1 (about the muscle's
# largest inner radius): the nodes on the medial axis, where the closest point jumps from one
# side of the muscle to the other, then get a tenth of their closest point's displacement
# (smoothstep(1 - 1/1.25) = 0.10) while the tissue near the surface follows it almost fully.
# Measured on the sample biceps at 20,000 tets (deepest node 15 mm) under a 15 mm inward push,
# tets inverted before repair: 316 at 0.66x, 178 at 1x, 81 at 1.25x, 78 at 1.33x, 176 at 2x, 227
# at 3x, 250 with no falloff; under the sample sculpt (a 6 mm bulge) no tet degrades up to 2x,
# one does at 3x and with no falloff.
AUTO_FALLOFF = 1.25
# A tet is degraded when its smallest dihedral angle falls below --min-dihedral *and* below this
# fraction of its value before the wrap: TetGen leaves tets just under 5 degrees (4.3 on the
# 50,000-tet sample biceps), which a sculpt nearby turns by a tenth of a degree either way.
DEGRADED = 0.8
# A node whose pushed-forward fibre |F a| is below this (dimensionless) uses the polar rotation.
FIBRE_MIN_STRETCH = 1e-6


# --- rigid part --------------------------------------------------------------------------------
def kabsch(P: np.ndarray, Q: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Weighted least-squares rigid motion taking points ``P`` (k,3) m to ``Q`` (k,3) m,
    weights ``w`` (k,) >= 0 (not all 0): rotation ``R`` (3,3) (det +1) and translation ``t``
    (3,) m minimising ``sum w |R p + t - q|^2`` (Kabsch 1976, with the reflection fix)."""
    w = np.asarray(w, dtype=np.float64)
    sw = float(w.sum())
    pc = (w[:, None] * P).sum(axis=0) / sw
    qc = (w[:, None] * Q).sum(axis=0) / sw
    H = (w[:, None] * (P - pc)).T @ (Q - qc)
    U, _, Vt = np.linalg.svd(H)
    s = 1.0 if np.linalg.det(Vt.T @ U.T) >= 0 else -1.0
    R = Vt.T @ np.diag([1.0, 1.0, s]) @ U.T
    return R, qc - R @ pc


def vertex_areas(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(n,) float64 m^2: a third of the area of the triangles ``T`` (t,3) around each vertex of
    ``V`` (n,3) m (lumped area weights; an isolated vertex gets 0)."""
    a = 0.5 * np.linalg.norm(np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]]), axis=1)
    return np.bincount(T.reshape(-1), weights=np.repeat(a / 3.0, 3), minlength=len(V))


def _weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    o = np.argsort(x, kind="stable")
    c = np.cumsum(w[o])
    return float(x[o][np.searchsorted(c, 0.5 * c[-1])])


@dataclass
class RigidPart:
    """The rigid part of a sculpt: ``R`` (3,3), ``t`` (3,) m (``G(x) = R x + t``); ``identity``
    when it was snapped to the identity (then ``R = I``, ``t = 0`` exactly); ``inliers`` (k,)
    bool, the vertices it was fitted on; ``iterations`` of the trimmed fit; ``tol`` (m)."""

    R: np.ndarray
    t: np.ndarray
    identity: bool
    inliers: np.ndarray
    iterations: int
    tol: float

    def apply(self, X: np.ndarray) -> np.ndarray:
        """(n,3) float64 m: ``G(X)``; ``X`` itself (not a copy) when the part is the identity."""
        return X if self.identity else X @ self.R.T + self.t

    @property
    def angle_deg(self) -> float:
        return float(np.degrees(np.arccos(np.clip((np.trace(self.R) - 1.0) / 2.0, -1.0, 1.0))))


def rigid_part(V1: np.ndarray, V2: np.ndarray, weights: np.ndarray, tol_rel: float = RIGID_TOL,
               max_iterations: int = 50) -> RigidPart:
    """The rigid motion that the unsculpted part of the surface follows from ``V1`` (k,3) m to
    ``V2`` (k,3) m (same vertices), ``weights`` (k,) vertex areas: a trimmed Kabsch fit (see the
    module docstring), snapped to the identity when it moves no inlier by more than ``tol``."""
    k = len(V1)
    tol = tol_rel * float(np.linalg.norm(np.ptp(V1, axis=0))) if k else 0.0
    w = np.asarray(weights, dtype=np.float64)
    if k == 0 or not np.any(w > 0) or np.array_equal(V1, V2):
        return RigidPart(np.eye(3), np.zeros(3), True, np.ones(k, dtype=bool), 0, tol)
    inl = w > 0
    it = 0
    R, t = np.eye(3), np.zeros(3)
    for it in range(1, max_iterations + 1):  # noqa: B007 (the count is reported after the loop)
        R, t = kabsch(V1[inl], V2[inl], w[inl])
        e = np.linalg.norm(V1 @ R.T + t - V2, axis=1)
        tau = max(tol, _weighted_median(e, w))
        new = (e <= tau) & (w > 0)
        if not new.any() or np.array_equal(new, inl):
            break
        inl = new
    moved = np.linalg.norm(V1[inl] @ R.T + t - V1[inl], axis=1)
    if moved.size == 0 or float(moved.max()) <= tol:
        return RigidPart(np.eye(3), np.zeros(3), True, inl, it, tol)
    return RigidPart(R, t, False, inl, it, tol)


# --- closest points and the falloff --------------------------------------------------------------
def falloff_weights(d: np.ndarray, falloff: float) -> np.ndarray:
    """(n,) float64 in [0, 1]: ``smoothstep(1 - d / falloff)`` for distances ``d`` (n,) m (1 at
    0, 0 from ``falloff`` m on, C1 at both ends); all ones for ``falloff = inf``."""
    d = np.asarray(d, dtype=np.float64)
    if not np.isfinite(falloff):
        return np.ones_like(d)
    s = np.clip(1.0 - d / falloff, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass
class NodeWrap:
    """Result of `wrap_nodes`. ``x`` (n,3) float64 m new node positions; ``displacement`` (n,3)
    m; ``distance`` (n,) m of each node to S1 before the wrap; ``weight`` (n,) falloff weights;
    ``rigid`` the rigid part; ``residual`` (k,3) m per S1 vertex; ``falloff`` m (inf: none);
    ``timings`` s."""

    x: np.ndarray
    displacement: np.ndarray
    distance: np.ndarray
    weight: np.ndarray
    rigid: RigidPart
    residual: np.ndarray
    falloff: float
    timings: dict = field(default_factory=dict)


def wrap_nodes(X: np.ndarray, boundary: np.ndarray, V1: np.ndarray, V2: np.ndarray, F: np.ndarray,
               falloff: float | None = None, bvh=None) -> NodeWrap:
    """Move cage nodes ``X`` (n,3) float64 m (at the state that S1 describes) with the sculpt
    ``V1`` -> ``V2`` (k,3) float64 m of the surface with triangles ``F`` (t,3) int64:
    ``x' = G(x) + w r(cp(x))`` (module docstring). ``boundary`` (n,) bool marks the cage's
    surface nodes (``w = 1``); ``falloff`` m (> 0; inf for none; None for `AUTO_FALLOFF` times
    the depth of the deepest node). ``bvh``: a prebuilt `muscle_cli.geometry.bvh.BVH` of
    (V1, F), else one is built."""
    import time

    from muscle_cli.geometry.bvh import BVH

    tm: dict[str, float] = {}
    t0 = time.perf_counter()
    X = np.ascontiguousarray(X, dtype=np.float64)
    V1 = np.ascontiguousarray(V1, dtype=np.float64)
    V2 = np.ascontiguousarray(V2, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    G = rigid_part(V1, V2, vertex_areas(V1, F))
    res = V2 - G.apply(V1)
    # a residual within the rigid fit's tolerance is round-off (of the fit, or of two files that
    # were written from slightly different computations of the same state): none
    res[np.einsum("ij,ij->i", res, res) <= G.tol * G.tol] = 0.0
    t1 = time.perf_counter()
    tm["rigid_fit_s"] = t1 - t0
    if bvh is None:
        bvh = BVH.build(V1, F)
    t2 = time.perf_counter()
    tm["bvh_build_s"] = t2 - t1
    Q, dist, tri = bvh.closest(X)
    t3 = time.perf_counter()
    tm["closest_points_s"] = t3 - t2
    if falloff is None:
        falloff = AUTO_FALLOFF * float(dist.max()) if len(dist) and dist.max() > 0 else np.inf
    w = falloff_weights(dist, falloff)
    w[np.asarray(boundary, dtype=bool)] = 1.0
    moved_v = np.any(res != 0.0, axis=1)
    gx = G.apply(X)
    x = gx.copy() if G.identity else gx
    # only nodes whose closest triangle has a moved corner and a non-zero weight get a residual,
    # so the others keep G(x) bitwise
    sel = np.flatnonzero(moved_v[F[tri]].any(axis=1) & (w > 0))
    if len(sel):
        ft = F[tri[sel]]
        b = triangle_barycentric(Q[sel], V1[ft[:, 0]], V1[ft[:, 1]], V1[ft[:, 2]])
        r = np.einsum("kj,kjd->kd", b, res[ft])
        x[sel] = gx[sel] + w[sel, None] * r
    tm["displace_s"] = time.perf_counter() - t3
    return NodeWrap(x, x - X, dist, w, G, res, float(falloff), tm)


def boundary_triangles(T: np.ndarray) -> np.ndarray:
    """(f,3) int64: the faces of the tets ``T`` (m,4) int64 used by exactly one tet, wound
    outward for positive tets, in tet order: `muscle_cli.geometry.tetmesh.boundary_faces`, with a 1-D
    sort of int64 face keys instead of a row-wise ``np.unique`` (10x faster on 50,000 tets)."""
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    faces = T[:, local].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    n = int(T.max()) + 1 if len(T) else 1
    k = (key[:, 0] * n + key[:, 1]) * n + key[:, 2]       # n^3 < 2^63 for n < 2 million nodes
    order = np.argsort(k, kind="stable")
    ks = k[order]
    dup = np.zeros(len(ks), dtype=bool)
    dup[1:] = ks[1:] == ks[:-1]
    dup[:-1] |= ks[:-1] == ks[1:]
    single = np.zeros(len(k), dtype=bool)
    single[order[~dup]] = True
    return np.ascontiguousarray(faces[single])


# --- fibres --------------------------------------------------------------------------------------
def edge_matrices(X: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(m,3,3) float64 m: ``[X1-X0, X2-X0, X3-X0]`` (as columns) per tet of ``T`` (m,4)."""
    P = X[T]
    return np.stack([P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]], axis=2)


def deformation_gradients(X: np.ndarray, x: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(m,3,3) float64: ``F = Ds(x) Dm(X)^-1`` per tet ``T`` (m,4) from reference ``X`` (n,3) m
    (non-degenerate tets) to ``x`` (n,3) m."""
    return edge_matrices(x, T) @ np.linalg.inv(edge_matrices(X, T))


def polar_rotations(F: np.ndarray) -> np.ndarray:
    """(m,3,3) float64: the rotation ``R`` (det +1) of the polar decomposition ``F = R U`` of
    each ``F`` (m,3,3) (via the SVD, the sign put on the smallest singular value for inverted F)."""
    U, _, Vt = np.linalg.svd(F)
    R = U @ Vt
    neg = np.linalg.det(R) < 0
    if neg.any():
        U2 = U[neg].copy()
        U2[:, :, 2] *= -1.0
        R[neg] = U2 @ Vt[neg]
    return R


def carry_fibres(X: np.ndarray, x: np.ndarray, T: np.ndarray, fibre: np.ndarray) -> tuple[np.ndarray, dict]:
    """Unit fibres (m,3) float64 of the tets ``T`` (m,4) at the new rest ``x`` (n,3) m, pushed
    forward from the reference ``X`` (n,3) m, where they are ``fibre`` (m,3) unit:
    ``F a / |F a|`` (polar rotation ``R a`` where ``|F a| < FIBRE_MIN_STRETCH``). Tets whose four
    nodes did not move (``x == X`` bitwise) keep their fibre bitwise. Returns (fibres, stats:
    max angle turned in degrees, count of tets that used the polar rotation)."""
    fibre = np.asarray(fibre, dtype=np.float64)
    out = fibre.copy()
    same = np.all(x[T] == X[T], axis=(1, 2))
    idx = np.flatnonzero(~same)
    stats = {"tets_turned": int(len(idx)), "max_turn_deg": 0.0, "polar_fallback": 0}
    if len(idx) == 0:
        return out, stats
    Fg = deformation_gradients(X, x, T[idx])
    a = np.einsum("kij,kj->ki", Fg, fibre[idx])
    n = np.linalg.norm(a, axis=1)
    weak = ~(n >= FIBRE_MIN_STRETCH)
    if weak.any():
        R = polar_rotations(Fg[weak])
        a[weak] = np.einsum("kij,kj->ki", R, fibre[idx[weak]])
        n[weak] = np.linalg.norm(a[weak], axis=1)
    out[idx] = a / n[:, None]
    c = np.clip(np.einsum("ij,ij->i", out[idx], fibre[idx]), -1.0, 1.0)
    stats["max_turn_deg"] = float(np.degrees(np.arccos(c)).max())
    stats["polar_fallback"] = int(weak.sum())
    return out, stats


# --- quality and repair --------------------------------------------------------------------------
@njit(cache=True, parallel=True)
def _tet_measures(x, T, vol, dmin, dmax, rer):
    faces = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    for e in prange(T.shape[0]):
        P = np.empty((4, 3))
        for a in range(4):
            for c in range(3):
                P[a, c] = x[T[e, a], c]
        N = np.empty((4, 3))
        for k in range(4):
            i0, i1, i2 = faces[k, 0], faces[k, 1], faces[k, 2]
            ux, uy, uz = P[i1, 0] - P[i0, 0], P[i1, 1] - P[i0, 1], P[i1, 2] - P[i0, 2]
            vx, vy, vz = P[i2, 0] - P[i0, 0], P[i2, 1] - P[i0, 1], P[i2, 2] - P[i0, 2]
            nx, ny, nz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
            ln = max(math.sqrt(nx * nx + ny * ny + nz * nz), 1e-300)
            N[k, 0], N[k, 1], N[k, 2] = nx / ln, ny / ln, nz / ln
        cmax = -1.0
        cmin = 1.0
        for k in range(4):
            for l in range(k + 1, 4):
                c = -(N[k, 0] * N[l, 0] + N[k, 1] * N[l, 1] + N[k, 2] * N[l, 2])
                c = min(1.0, max(-1.0, c))
                cmax = max(cmax, c)
                cmin = min(cmin, c)
        dmin[e] = math.degrees(math.acos(cmax))
        dmax[e] = math.degrees(math.acos(cmin))
        ax, ay, az = P[1, 0] - P[0, 0], P[1, 1] - P[0, 1], P[1, 2] - P[0, 2]
        bx, by, bz = P[2, 0] - P[0, 0], P[2, 1] - P[0, 1], P[2, 2] - P[0, 2]
        cx, cy, cz = P[3, 0] - P[0, 0], P[3, 1] - P[0, 1], P[3, 2] - P[0, 2]
        bcx, bcy, bcz = by * cz - bz * cy, bz * cx - bx * cz, bx * cy - by * cx
        cax, cay, caz = cy * az - cz * ay, cz * ax - cx * az, cx * ay - cy * ax
        abx, aby, abz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        det = ax * bcx + ay * bcy + az * bcz
        vol[e] = det / 6.0
        la, lb, lc = ax * ax + ay * ay + az * az, bx * bx + by * by + bz * bz, cx * cx + cy * cy + cz * cz
        nx = la * bcx + lb * cax + lc * abx
        ny = la * bcy + lb * cay + lc * aby
        nz = la * bcz + lb * caz + lc * abz
        R = math.sqrt(nx * nx + ny * ny + nz * nz) / max(2.0 * abs(det), 1e-300)
        lmin = math.inf
        for i in range(4):
            for j in range(i + 1, 4):
                dx, dy, dz = P[i, 0] - P[j, 0], P[i, 1] - P[j, 1], P[i, 2] - P[j, 2]
                lmin = min(lmin, math.sqrt(dx * dx + dy * dy + dz * dz))
        rer[e] = R / max(lmin, 1e-300)


def tet_measures(x: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per tet of ``T`` (m,4) int64 over ``x`` (n,3) float64 m, in one numba pass: signed volume
    (m,) m^3, smallest and largest dihedral angle (m,) degrees, radius-edge ratio (m,); the
    definitions of `muscle_cli.geometry.tetra.tet_volumes`, `dihedral_angles` and
    `radius_edge_ratios` (agreeing to round-off)."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    T = np.ascontiguousarray(T, dtype=np.int64)
    m = len(T)
    vol, dmin, dmax, rer = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    _tet_measures(x, T, vol, dmin, dmax, rer)
    return vol, dmin, dmax, rer


def quality_summary(x: np.ndarray, T: np.ndarray, measures=None) -> dict:
    """The figures of `muscle_cli.geometry.tetra.tet_quality` (same keys, same definitions) from
    `tet_measures` of ``x`` (n,3) m, ``T`` (m,4) (or the precomputed ``measures``)."""
    vol, dmin, dmax, rer = tet_measures(x, T) if measures is None else measures
    return {
        "tets": int(len(T)), "nodes": int(len(x)),
        "volume_m3": float(vol.sum()), "tet_volume_min_m3": float(vol.min()), "tet_volume_max_m3": float(vol.max()),
        "inverted_tets": int((vol <= 0).sum()),
        "dihedral_min_deg": float(dmin.min()), "dihedral_max_deg": float(dmax.max()),
        "dihedral_min_q01_deg": float(np.quantile(dmin, 0.01)),
        "radius_edge_max": float(rer.max()), "radius_edge_mean": float(rer.mean()),
    }


def bad_tets(x_before: np.ndarray, x_after: np.ndarray, T: np.ndarray, min_dihedral: float,
             before=None, after=None) -> np.ndarray:
    """(m,) bool: tets of ``T`` (m,4) that are inverted at ``x_after`` (n,3) m (signed volume
    <= 0), or degraded: their smallest dihedral angle is below ``min_dihedral`` degrees and
    below `DEGRADED` times what it was at ``x_before`` (n,3) m (a tet that was about that thin
    already is not the wrap's doing). ``before`` / ``after``: precomputed `tet_measures`."""
    vol1, d1, _, _ = tet_measures(x_after, T) if after is None else after
    d0 = (tet_measures(x_before, T) if before is None else before)[1]
    return (vol1 <= 0) | ((d1 < min_dihedral) & (d1 < DEGRADED * d0))


def node_rings(T: np.ndarray, n: int, seeds: np.ndarray, rings: int) -> np.ndarray:
    """(n,) bool: nodes within ``rings`` tet-neighbourhoods of the ``seeds`` (n,) bool nodes."""
    mask = np.asarray(seeds, dtype=bool).copy()
    for _ in range(rings):
        hit = mask[T].any(axis=1)
        grown = np.zeros(n, dtype=bool)
        grown[T[hit].reshape(-1)] = True
        if np.array_equal(grown | mask, mask):
            break
        mask |= grown
    return mask


# --- containment ---------------------------------------------------------------------------------
def containment(x: np.ndarray, T: np.ndarray, P: np.ndarray, bvh=None) -> dict:
    """How the tet mesh ``x`` (n,3) m, ``T`` (m,4) contains the points ``P`` (k,3) m: the
    signed distance of each point to the cage's boundary surface (BVH, positive outside).
    Returns {"inside_fraction", "outside", "outside_max_m", "outside_mean_m" (over the outside
    points; 0 when none), "signed_distance" (k,) m}."""
    from muscle_cli.geometry.bvh import BVH

    if bvh is None:
        bvh = BVH.build(np.ascontiguousarray(x, dtype=np.float64), boundary_triangles(T))
    phi, _, _, _ = bvh.signed_distance(np.ascontiguousarray(P, dtype=np.float64))
    out = phi > 0
    k = len(P)
    return {"inside_fraction": float(1.0 - out.sum() / k) if k else 1.0, "outside": int(out.sum()),
            "outside_max_m": float(phi[out].max()) if out.any() else 0.0,
            "outside_mean_m": float(phi[out].mean()) if out.any() else 0.0,
            "signed_distance": phi}
