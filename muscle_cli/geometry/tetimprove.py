"""Sliver removal after TetGen: move the nodes of the worst tets to raise their dihedral angles.

TetGen's refinement bounds the radius-edge ratio, which slivers (four nearly coplanar nodes, a
good radius-edge ratio and dihedral angles near 0 and 180 degrees) pass; its own optimisation
leaves a handful per ten thousand tets below 5 degrees on scan-derived muscles. Each of those is
mended by moving its nodes, one at a time, to where the smallest dihedral angle of the tets
around the node (its star) is largest: a pattern search (the three axes both ways and the star's
centroid, the step halved when nothing improves), in the spirit of Freitag and Ollivier-Gooch's
local optimisation-based smoothing (1997). A move is kept only if it raises the star's minimum and
every tet of the star stays positive. Interior nodes move freely; boundary nodes only within the
tangent plane of the boundary and at most ``boundary_move`` of their shortest edge (the cage
surface approximates the muscle, it does not have to interpolate it), and only if no boundary face
around them turns by more than 30 degrees. Deterministic: nodes are visited in index order.

Plain arrays: ``X`` (n,3) float64 m, ``T`` (m,4) int64 positive tets.
"""

from __future__ import annotations

import numpy as np

from muscle_cli.geometry.tetra import dihedral_angles, tet_volumes

_DIRS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=np.float64)


def _vertex_tets(T: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    v = T.reshape(-1)
    t = np.repeat(np.arange(len(T), dtype=np.int64), 4)
    order = np.argsort(v, kind="stable")
    off = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(v, minlength=n), out=off[1:])
    return off, t[order]


def _boundary(T: np.ndarray, n: int):
    """Boundary faces (b,3) outward and the per-node boundary mask."""
    from muscle_cli.geometry.tetmesh import boundary_faces

    bf = boundary_faces(T)
    mask = np.zeros(n, dtype=bool)
    mask[bf.reshape(-1)] = True
    return bf, mask


def _star_score(X, Ts, v, p):
    """Min dihedral (deg) of the star tets ``Ts`` with node ``v`` at ``p``; -1 if any inverts."""
    old = X[v].copy()
    X[v] = p
    try:
        if (tet_volumes(X, Ts) <= 0).any():
            return -1.0
        return float(dihedral_angles(X, Ts).min())
    finally:
        X[v] = old


def _face_normals(X, F):
    n = np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def _optimise_node(X, T, v, star, bfaces_v, home, limit, iterations=30):
    """Pattern search for node ``v``; returns True if it moved. ``bfaces_v``: the boundary faces
    around v (empty for an interior node), ``home`` its starting position, ``limit`` the largest
    distance from home (inf for interior nodes)."""
    Ts = T[star]
    best = _star_score(X, Ts, v, X[v])
    P = X[Ts].reshape(-1, 3)
    edges = np.linalg.norm(P[:, None, :] - X[v][None, :], axis=2)
    step = 0.25 * float(np.min(edges[edges > 0])) if (edges > 0).any() else 0.0
    if step <= 0:
        return False
    min_step = 1e-3 * step
    dirs = _DIRS
    n0 = None
    if len(bfaces_v):
        n0 = _face_normals(X, bfaces_v)
        nv = n0.sum(axis=0)
        nv /= max(np.linalg.norm(nv), 1e-300)
        # tangent-plane directions only
        dirs = dirs - np.outer(dirs @ nv, nv)
        keep = np.linalg.norm(dirs, axis=1) > 1e-9
        dirs = dirs[keep] / np.linalg.norm(dirs[keep], axis=1, keepdims=True)
    centroid = np.unique(Ts.reshape(-1))
    centroid = X[centroid[centroid != v]].mean(axis=0)
    moved = False
    for _ in range(iterations):
        cands = [X[v] + step * d for d in dirs]
        if n0 is None:
            cands.append(centroid)
        scores = []
        for p in cands:
            if np.linalg.norm(p - home) > limit:
                scores.append(-1.0)
                continue
            if n0 is not None:
                old = X[v].copy()
                X[v] = p
                turned = (np.einsum("ij,ij->i", _face_normals(X, bfaces_v), n0) < np.cos(np.radians(30.0))).any()
                X[v] = old
                if turned:
                    scores.append(-1.0)
                    continue
            scores.append(_star_score(X, Ts, v, p))
        k = int(np.argmax(scores))
        if scores[k] > best + 1e-9:
            best = scores[k]
            X[v] = cands[k]
            moved = True
        else:
            step *= 0.5
            if step < min_step:
                break
    return moved


def improve_slivers(X: np.ndarray, T: np.ndarray, target_deg: float = 8.0, boundary_move: float = 0.25,
                    passes: int = 8) -> tuple[np.ndarray, dict]:
    """Raise the dihedral angles of the tets below ``target_deg`` degrees by moving their nodes
    (module docstring). ``X`` (n,3) float64 m, ``T`` (m,4) int64 positive tets (unchanged).
    Returns the new ``X`` (n,3) float64 m and statistics: ``before_deg`` / ``after_deg`` (min
    dihedral), ``below_before`` / ``below_after`` (tets under the target), ``nodes_moved``,
    ``max_move_m`` and ``passes``."""
    X = np.array(X, dtype=np.float64, copy=True)
    X0 = X.copy()
    n = len(X)
    off, vt = _vertex_tets(T, n)
    bf, bmask = _boundary(T, n)
    boff, bvt = _vertex_tets(np.concatenate([bf, bf[:, :1]], axis=1), n)  # faces padded to 4 columns
    dm = dihedral_angles(X, T).min(axis=1)
    stats = {"before_deg": float(dm.min()), "below_before": int((dm < target_deg).sum())}
    moved_nodes = set()
    k = 0
    for k in range(1, passes + 1):
        bad = np.flatnonzero(dm < target_deg)
        if len(bad) == 0:
            k -= 1
            break
        nodes = np.unique(T[bad].reshape(-1))
        changed = False
        for v in nodes.tolist():
            star = vt[off[v]:off[v + 1]]
            if bmask[v]:
                if boundary_move <= 0.0:
                    continue
                fs = np.unique(bvt[boff[v]:boff[v + 1]])
                bfv = bf[fs]
                edges = np.linalg.norm(X0[np.unique(T[star].reshape(-1))] - X0[v], axis=1)
                limit = boundary_move * float(edges[edges > 0].min())
            else:
                bfv = bf[:0]
                limit = np.inf
            if _optimise_node(X, T, v, star, bfv, X0[v], limit):
                moved_nodes.add(v)
                changed = True
        dm = dihedral_angles(X, T).min(axis=1)
        if not changed:
            break
    disp = np.linalg.norm(X - X0, axis=1)
    stats.update(after_deg=float(dm.min()), below_after=int((dm < target_deg).sum()), nodes_moved=len(moved_nodes),
                 max_move_m=float(disp.max()), passes=int(k))
    return X, stats
