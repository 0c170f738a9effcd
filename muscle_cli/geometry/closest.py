"""Exact closest points on a triangle mesh (no BVH needed).

The nearest mesh *vertex* bounds the distance to the mesh from above (``d0``); every triangle
that can hold a closer point has its centroid within ``d0 + r`` (``r`` the largest
centroid-to-corner distance), so a KD-tree on centroids gives a complete candidate set, and the
exact point-triangle closest point (Ericson 5.1.5) decides. Used for sliding constraints and
``near`` selectors; the numba BVH (issue #5) is cross-checked against it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from muscle_cli.geometry.selectors import closest_points_on_triangles


class TriangleMesh:
    """Closest-point queries on a static triangle mesh ``V`` (n,3) float64 m, ``T`` (t,3) int64."""

    def __init__(self, V: np.ndarray, T: np.ndarray):
        self.V = np.ascontiguousarray(V, dtype=np.float64)
        self.T = np.ascontiguousarray(T, dtype=np.int64)
        A, B, C = (self.V[self.T[:, i]] for i in range(3))
        self.A, self.B, self.C = A, B, C
        cen = (A + B + C) / 3.0
        self.r = float(np.sqrt(max(np.einsum("ij,ij->i", X - cen, X - cen).max() for X in (A, B, C))))
        # only vertices that some triangle uses bound the distance (a cage's inner nodes, or
        # any unreferenced vertex, would give a bound below the true distance and an empty
        # candidate set)
        self.vtree = cKDTree(self.V[np.unique(self.T)])
        self.ctree = cKDTree(cen)
        n = np.cross(B - A, C - A)
        self.face_normal = n / np.linalg.norm(n, axis=1, keepdims=True)

    def closest(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For points ``P`` (k,3) m: closest points (k,3) m, distances (k,) m, triangle index (k,)."""
        P = np.ascontiguousarray(P, dtype=np.float64)
        d0, _ = self.vtree.query(P)
        cand = self.ctree.query_ball_point(P, d0 * (1 + 1e-12) + self.r + 1e-15)
        lens = np.fromiter((len(c) for c in cand), dtype=np.int64, count=len(P))
        pi = np.repeat(np.arange(len(P)), lens)
        ti = np.fromiter((j for c in cand for j in c), dtype=np.int64, count=int(lens.sum()))
        q = closest_points_on_triangles(P[pi], self.A[ti], self.B[ti], self.C[ti])
        d2 = np.einsum("ij,ij->i", P[pi] - q, P[pi] - q)
        # per point, the candidate with the smallest distance (ties: lowest triangle index)
        order = np.lexsort((ti, d2, pi))
        first = np.ones(len(order), dtype=bool)
        first[1:] = pi[order][1:] != pi[order][:-1]
        best = order[first]
        return q[best], np.sqrt(d2[best]), ti[best]
