"""Tet mesh measures on plain arrays: signed volumes and the boundary surface (numpy only, so
`muscle_cli.io.cage` and the CLI's checks import it without loading numba).

The signed volume of a tet (x0, x1, x2, x3) is ``u . (v x w) / 6`` with the edges ``u = x1 - x0``,
``v = x2 - x0``, ``w = x3 - x0``: positive for the orientation of `boundary_faces`. The numba
kernels' scalar form of the triple product is `muscle_cli.geometry.triple.triple_product`.
"""

from __future__ import annotations

import numpy as np

# faces of tet (0,1,2,3) opposite vertex i, wound outward when the tet has positive volume
_LOCAL_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


def tet_triple_products(X: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(m,) float64 m^3: ``u . (v x w)``, six times the signed volume, of each tet of ``T`` (m,4)
    int over nodes ``X`` (n,3) m."""
    a = X[T[:, 0]]
    return np.einsum("ij,ij->i", X[T[:, 1]] - a, np.cross(X[T[:, 2]] - a, X[T[:, 3]] - a))


def tet_signed_volumes(X: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(m,) float64 m^3: signed volume of each tet of ``T`` (m,4) int over nodes ``X`` (n,3) m."""
    return tet_triple_products(X, T) / 6.0


def total_volume(X: np.ndarray, T: np.ndarray) -> float:
    """Signed volume (m^3) of the tets ``T`` (m,4) at positions ``X`` (n,3) m: the triple
    products summed, then divided by 6 (not the sum of `tet_signed_volumes`: another rounding)."""
    return float(tet_triple_products(X, T).sum() / 6.0)


def boundary_faces(tets: np.ndarray) -> np.ndarray:
    """(f, 3) int64: the faces used by exactly one tet, wound outward for positive tets."""
    faces = tets[:, _LOCAL_FACES].reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return np.ascontiguousarray(faces[cnt[inv.reshape(-1)] == 1])
