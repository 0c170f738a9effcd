"""Push a cage surface outward, locally, until it encloses a set of points by a margin.

`muscle tetra` makes the cage surface an isotropic remesh of the render surface, inflated by
one uniform offset to the surface's volume (`muscle_cli.geometry.remesh.inflate_to_volume`):
the cage is centred on the render surface, so about half of the render vertices lie just
outside it (up to a few tenths of a millimetre, more on convex bumps that a coarse cage cuts).
They are embedded by extrapolation, which is exact at rest but means the cage does not contain
its render mesh. ``tetra --enclose`` asks for a cage that does.

A uniform offset by the largest outside distance would enclose everything but thicken the whole
muscle (on the sample biceps at 1,400 tets: 2.6 mm, +40 % of volume; the local pushes below add
6.6 %; at 20,000 tets 15 % against 3.0 %). Instead each iteration:

1. takes the signed distance ``phi`` of every point to the current cage surface (BVH, positive
   outside) and the points with ``phi > -margin`` (not inside by the margin);
2. asks, for each such point, the corners of its closest cage triangle (barycentric ``b`` of the
   closest point) for the minimum-norm pushes along that triangle's normal that move the point's
   face point out by ``o = phi + margin + slack``: ``b_c o / |b|^2`` each, so that
   ``sum_c b_c s_c = o``; ``slack`` = a quarter of the margin, so points land inside by the
   margin rather than on it;
3. moves each vertex by the ``b``-weighted mean of the push vectors asked of it: a Cimmino step
   on the linear inequalities "inside by the margin", which under-asks for the worst point (so
   it takes a few iterations: 7 on the sample biceps at 1,400 or 20,000 tets, 31 at 600 tets,
   whose tendon tips stick out 5 mm) but does not add up the overshoots of neighbouring requests
   the way taking the largest would; the pushes are smoothed over the surface first
   (``smooth_passes`` passes of "the longer of its own push and the mean of its neighbours'": a
   bump tapers over a ring instead of a spike, and no push shrinks). Pushing along the face
   normals rather than the vertex normals moves the closest face exactly outward even where the
   vertex normals of a coarse cage tilt far from it (at a tendon's tip).

until every point is inside by the margin (at most ``max_iterations``). Every push is checked
(`_folds`: no triangle turned by more than 60 degrees in the step or 90 degrees from where it
started, no self-intersection by `muscle_cli.geometry.remesh.self_intersections`; the topology
cannot change); a push that fails is retried at half the size, up to five times, then the
command fails. Plain arrays: surface ``V`` (n,3) float64 m, ``F`` (t,3) int64 outward; points
``P`` (k,3) float64 m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muscle_cli.errors import ComputeError

SLACK = 0.25   # push a quarter margin further than needed, so a point lands inside by the margin


@dataclass
class Enclosure:
    """Result of `enclose`: ``V`` (n,3) float64 m the pushed surface (same faces); ``push`` (n,)
    m how far each vertex moved (0 exactly for the vertices no push reached); ``iterations``;
    ``volume_before_m3`` / ``volume_after_m3``; ``outside_before`` points not inside by the
    margin at the start and ``outside_max_before_m`` the largest outside distance then;
    ``min_inside_m`` the smallest depth of any point inside the result (>= margin)."""

    V: np.ndarray
    push: np.ndarray
    iterations: int
    volume_before_m3: float
    volume_after_m3: float
    outside_before: int
    outside_max_before_m: float
    min_inside_m: float

    @property
    def volume_increase(self) -> float:
        return self.volume_after_m3 / self.volume_before_m3 - 1.0

    @property
    def moved_vertices(self) -> int:
        return int(np.count_nonzero(self.push))


def _one_ring_mean_vec(D: np.ndarray, E: np.ndarray, n: int) -> np.ndarray:
    """(n,3): the mean of each vertex's neighbours' rows of ``D`` (n,3) over the edges ``E``."""
    tot = np.zeros((n, 3))
    np.add.at(tot, E[:, 0], D[E[:, 1]])
    np.add.at(tot, E[:, 1], D[E[:, 0]])
    deg = np.bincount(E.reshape(-1), minlength=n)
    return tot / np.maximum(deg, 1)[:, None]


def _folds(Y: np.ndarray, F: np.ndarray, NF_before: np.ndarray, max_turn_deg: float = 60.0) -> str | None:
    """None when the pushed surface ``Y`` (n,3) m, ``F`` (t,3) is fit for TetGen: no triangle
    turned by more than ``max_turn_deg`` from its normal ``NF_before`` (t,3) and no
    self-intersection (topology is unchanged by a push); else the reason."""
    from muscle_cli.geometry.remesh import face_normals, self_intersections

    if np.any(np.einsum("ij,ij->i", face_normals(Y, F), NF_before) < np.cos(np.radians(max_turn_deg))):
        return "a triangle turned over"
    if len(self_intersections(Y, F)):
        return "self-intersecting"
    return None


def enclose(V: np.ndarray, F: np.ndarray, P: np.ndarray, margin: float, *, max_iterations: int = 100,
            smooth_passes: int = 1) -> Enclosure:
    """Push the closed outward surface ``V`` (n,3) float64 m, ``F`` (t,3) int64 outward,
    locally along its vertex normals until every point of ``P`` (k,3) float64 m is inside it by
    at least ``margin`` m (> 0). See the module docstring. `ComputeError` when that is not
    reached in ``max_iterations`` or the surface cannot be pushed without folding."""
    from muscle_cli.geometry.bvh import BVH
    from muscle_cli.geometry.remesh import _edges, face_normals
    from muscle_cli.geometry.selectors import triangle_barycentric
    from muscle_cli.geometry.surface import signed_volume

    if not margin > 0:
        raise ValueError(f"margin: expected a positive distance, got {margin}")
    V0 = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    P = np.ascontiguousarray(P, dtype=np.float64)
    n = len(V0)
    E, _ = _edges(F)
    X = V0.copy()
    NF0 = face_normals(V0, F)
    vol0 = signed_volume(V0, F)
    out0, omax0 = 0, 0.0
    phi = None
    it = 0
    for it in range(max_iterations + 1):
        phi, _, Q, tri = BVH.build(X, F).signed_distance(P)
        need = phi > -margin
        if it == 0:
            out0 = int(need.sum())
            omax0 = float(max(phi.max(), 0.0)) if len(P) else 0.0
        if not need.any():
            break
        if it == max_iterations:
            j = int(np.argmax(phi))
            raise ComputeError(f"--enclose: {int(need.sum())} render vertices still not inside the cage by "
                               f"{margin:g} m after {max_iterations} pushes (worst vertex {j}, {phi[j] * 1e3:+.3g} mm "
                               f"from the surface); try a larger --cage-faces or --target-tets")
        NF = face_normals(X, F)
        idx = np.flatnonzero(need)
        o = phi[idx] + (1.0 + SLACK) * margin
        t = tri[idx]
        ft = F[t]
        b = np.clip(triangle_barycentric(Q[idx], X[ft[:, 0]], X[ft[:, 1]], X[ft[:, 2]]), 0.0, 1.0)
        b2 = np.einsum("ij,ij->i", b, b)
        # each point asks the corners of its closest triangle for the minimum-norm pushes along
        # that triangle's normal that move its face point out by o (b_c o / |b|^2 each); a
        # vertex takes the b-weighted mean of the push vectors asked of it (a Cimmino step)
        D = np.zeros((n, 3))
        wsum = np.zeros(n)
        for c in range(3):
            v = ft[:, c]
            np.add.at(D, v, (b[:, c] * o * b[:, c] / b2)[:, None] * NF[t])
            np.add.at(wsum, v, b[:, c])
        D = D / np.maximum(wsum, 1e-300)[:, None]
        for _ in range(smooth_passes):
            M = _one_ring_mean_vec(D, E, n)
            grow = np.einsum("ij,ij->i", M, M) > np.einsum("ij,ij->i", D, D)
            D[grow] = M[grow]
        scale = 1.0
        for _ in range(6):
            Y = X + scale * D
            why = _folds(Y, F, NF) or _folds(Y, F, NF0, 90.0)
            if why is None:
                break
            scale *= 0.5
        else:
            j = int(np.argmax(np.linalg.norm(D, axis=1)))
            raise ComputeError(f"--enclose: pushing the cage surface out by {np.linalg.norm(D[j]) * 1e3:.3g} mm near "
                               f"[{X[j, 0]:.4g}, {X[j, 1]:.4g}, {X[j, 2]:.4g}] m folds it ({why}); try another "
                               "--cage-faces or --target-tets")
        X = Y
    return Enclosure(X, np.linalg.norm(X - V0, axis=1), it, vol0, signed_volume(X, F), out0, omax0,
                     float(-phi.max()) if phi is not None and len(phi) else float("inf"))
