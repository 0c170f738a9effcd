"""A deterministic displacement brush, so pipelines and tests can script sculpt operations."""

from __future__ import annotations

import numpy as np


def vertex_normals(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(n,3) unit area-weighted vertex normals of triangles ``T`` (t,3) over ``V`` (n,3) m."""
    fn = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])   # 2 * area * unit normal
    n = np.zeros_like(V)
    for k in range(3):
        np.add.at(n, T[:, k], fn)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, ln, out=np.zeros_like(n), where=ln > 0)


def falloff_weights(d: np.ndarray, radius: float, kind: str = "smooth") -> np.ndarray:
    """(k,) weights in [0, 1] for distances ``d`` (k,) m: 1 at the centre, 0 at ``radius`` and
    beyond; ``smooth`` = smoothstep (C1 at both ends), ``linear`` = 1 - d/R."""
    t = np.clip(1.0 - d / radius, 0.0, 1.0)
    if kind == "linear":
        return t
    if kind == "smooth":
        return t * t * (3.0 - 2.0 * t)
    raise ValueError(f"falloff: expected smooth or linear, got {kind!r}")


def brush(V: np.ndarray, T: np.ndarray, center, radius: float, amount: float, direction="normal",
          falloff: str = "smooth") -> np.ndarray:
    """Displaced copy of ``V`` (n,3) m: every vertex within ``radius`` m of ``center`` (3,) m moves
    by ``amount`` m times the falloff weight along its vertex normal (``direction="normal"``) or a
    fixed unit direction (3,). Vertices outside the radius are returned bitwise unchanged."""
    V = np.asarray(V, dtype=np.float64)
    out = V.copy()
    d = np.linalg.norm(V - np.asarray(center, dtype=np.float64), axis=1)
    sel = np.flatnonzero(d < radius)
    if len(sel) == 0 or amount == 0:
        return out
    w = falloff_weights(d[sel], radius, falloff)
    if isinstance(direction, str):
        dirs = vertex_normals(V, T)[sel]
    else:
        u = np.asarray(direction, dtype=np.float64)
        dirs = np.broadcast_to(u / np.linalg.norm(u), (len(sel), 3))
    out[sel] = V[sel] + (amount * w)[:, None] * dirs
    return out
