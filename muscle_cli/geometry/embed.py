"""Barycentric embedding of points (render vertices) in a tet mesh.

For every point: the tet that contains it and its four barycentric weights, so that
``p = sum_j w_j X[T[tet, j]]`` in the rest shape and the point follows the cage as it deforms.
Points outside the cage (common: a coarse cage cuts the render surface's convex bumps) go to the
tet under their closest point on the cage boundary, with the barycentric coordinates of the point
itself in that tet (some negative, all four summing to 1): the rest position is still reproduced
exactly and the point moves with the tet's affine map.

Spatial index: a KD-tree on tet centroids. A tet that contains ``p`` has its centroid within
``r_max`` of ``p`` (``r_max`` the largest centroid-to-corner distance of any tet), so the k
nearest centroids are tried first and a ball query of radius ``r_max`` completes the search for
the few points they miss; no loop over all tets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

INSIDE_TOL = 1e-10  # a weight above -1e-10 counts as inside (points on shared faces)


@dataclass
class Embedding:
    """tet : (k,) int64 containing (or nearest) tet per point; weights : (k,4) float64 barycentric
    weights (rows sum to 1); outside : (k,) bool; distance : (k,) float64 m, distance outside the
    cage (0 inside)."""

    tet: np.ndarray
    weights: np.ndarray
    outside: np.ndarray
    distance: np.ndarray


def _inverse_edge_matrices(X: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(m,3,3) float64 1/m: inverse of ``[X1-X0, X2-X0, X3-X0]`` per tet."""
    P = X[T]
    D = np.stack([P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]], axis=2)
    return np.linalg.inv(D)


def barycentric(X: np.ndarray, T: np.ndarray, tets: np.ndarray, P: np.ndarray,
                Dinv: np.ndarray | None = None) -> np.ndarray:
    """(k,4) float64 barycentric coordinates of points ``P`` (k,3) m in tets ``tets`` (k,) of
    ``T`` (m,4) over ``X`` (n,3) m."""
    Dinv = _inverse_edge_matrices(X, T) if Dinv is None else Dinv
    l123 = np.einsum("kij,kj->ki", Dinv[tets], P - X[T[tets, 0]])
    return np.concatenate([1.0 - l123.sum(axis=1, keepdims=True), l123], axis=1)


def _best(pi: np.ndarray, ti: np.ndarray, W: np.ndarray, n: int):
    """Per point, the candidate with the largest smallest weight (ties: lowest tet index)."""
    score = W.min(axis=1)
    order = np.lexsort((ti, -score, pi))
    first = np.ones(len(order), dtype=bool)
    first[1:] = pi[order][1:] != pi[order][:-1]
    sel = order[first]
    return pi[sel], ti[sel], W[sel], score[sel]


def embed_points(X: np.ndarray, T: np.ndarray, P: np.ndarray, k: int = 8) -> Embedding:
    """Embed points ``P`` (p,3) float64 m in the tet mesh ``X`` (n,3) float64 m, ``T`` (m,4) int64
    (positively oriented). See the module docstring for the rules."""
    from muscle_cli.geometry.closest import TriangleMesh

    X = np.ascontiguousarray(X, dtype=np.float64)
    T = np.ascontiguousarray(T, dtype=np.int64)
    P = np.ascontiguousarray(P, dtype=np.float64)
    n = len(P)
    Dinv = _inverse_edge_matrices(X, T)
    cen = X[T].mean(axis=1)
    rmax = float(np.sqrt(((X[T] - cen[:, None, :]) ** 2).sum(axis=2).max()))
    tree = cKDTree(cen)
    tet = np.full(n, -1, dtype=np.int64)
    W = np.zeros((n, 4))
    kk = min(k, len(T))
    _, cand = tree.query(P, k=kk)
    cand = np.asarray(cand).reshape(n, kk)
    pi = np.repeat(np.arange(n), kk)
    ti = cand.reshape(-1)
    bp, bt, bw, bs = _best(pi, ti, barycentric(X, T, ti, P[pi], Dinv), n)
    ok = bs >= -INSIDE_TOL
    tet[bp[ok]], W[bp[ok]] = bt[ok], bw[ok]
    rest = np.flatnonzero(tet < 0)
    if len(rest):
        # complete search: every tet that can contain the point
        lists = tree.query_ball_point(P[rest], rmax * (1 + 1e-9))
        lens = np.fromiter((len(c) for c in lists), dtype=np.int64, count=len(rest))
        if lens.sum():
            pi = np.repeat(rest, lens)
            ti = np.fromiter((j for c in lists for j in c), dtype=np.int64, count=int(lens.sum()))
            bp, bt, bw, bs = _best(pi, ti, barycentric(X, T, ti, P[pi], Dinv), n)
            ok = bs >= -INSIDE_TOL
            tet[bp[ok]], W[bp[ok]] = bt[ok], bw[ok]
    outside = tet < 0
    dist = np.zeros(n)
    out = np.flatnonzero(outside)
    if len(out):
        # the tet under the closest point on the boundary, with the point's own coordinates
        local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
        faces = T[:, local].reshape(-1, 3)
        owner = np.repeat(np.arange(len(T)), 4)
        key = np.sort(faces, axis=1)
        nn = len(X)
        if nn < 2_000_000:   # one int64 key per face (n^3 < 2^63): a 1-D unique, 10x the row-wise one
            _, inv, cnt = np.unique((key[:, 0] * nn + key[:, 1]) * nn + key[:, 2], return_inverse=True,
                                    return_counts=True)
        else:
            _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        bmask = cnt[inv.reshape(-1)] == 1
        bf, bo = faces[bmask], owner[bmask]
        _, d, tri = TriangleMesh(X, bf).closest(P[out])
        tet[out] = bo[tri]
        W[out] = barycentric(X, T, tet[out], P[out], Dinv)
        dist[out] = d
    return Embedding(tet, W, outside, dist)


def reconstruct(X: np.ndarray, T: np.ndarray, tet: np.ndarray, W: np.ndarray) -> np.ndarray:
    """(k,3) float64 m: the embedded points ``sum_j W[i,j] X[T[tet[i], j]]``."""
    return np.einsum("kj,kjd->kd", W, X[T[tet]])
