"""Sliver removal after TetGen (`muscle_cli.geometry.tetimprove`)."""

from __future__ import annotations

import numpy as np
import trimesh

from muscle_cli.geometry.tetimprove import improve_slivers
from muscle_cli.geometry.tetra import dihedral_angles, tet_volumes, tetrahedralize
from muscle_cli.io.cage import boundary_faces


def _ball():
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.01)
    return tetrahedralize(np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64), max_volume=2e-8)


def _spoil(X, T, rng, k=6):
    """Move k interior nodes most of the way towards the far face of one of their tets: slivers."""
    X = X.copy()
    bnd = np.zeros(len(X), bool)
    bnd[boundary_faces(T).reshape(-1)] = True
    inner = np.flatnonzero(~bnd)
    for v in rng.choice(inner, k, replace=False):
        t = np.flatnonzero((T == v).any(axis=1))[0]
        others = [u for u in T[t] if u != v]
        target = X[others].mean(axis=0)
        for f in (0.9, 0.8, 0.7, 0.5):  # as far as keeps every tet positive
            Y = X.copy()
            Y[v] = X[v] + f * (target - X[v])
            if (tet_volumes(Y, T) > 0).all():
                X = Y
                break
    return X


def test_slivers_are_lifted_above_the_target_and_nothing_inverts():
    X, T = _ball()
    Xs = _spoil(X, T, np.random.default_rng(3))
    before = dihedral_angles(Xs, T).min()
    assert before < 5.0  # the spoiling made real slivers
    Y, st = improve_slivers(Xs, T, target_deg=8.0)
    assert st["below_before"] > 0 and st["below_after"] == 0
    assert dihedral_angles(Y, T).min() >= 8.0 and st["after_deg"] >= 8.0
    assert (tet_volumes(Y, T) > 0).all()
    # reproducible to the bit
    Y2, _ = improve_slivers(Xs, T, target_deg=8.0)
    assert np.array_equal(Y, Y2)


def test_a_good_mesh_is_left_as_it_is_and_boundary_nodes_stay_close():
    X, T = _ball()
    q = dihedral_angles(X, T).min()
    Y, st = improve_slivers(X, T, target_deg=min(q, 8.0) * 0.999)
    assert st["nodes_moved"] == 0 and np.array_equal(X, Y)
    # boundary nodes move only within their tangent plane and at most a quarter of their
    # shortest edge: raise the target so that boundary tets need work too
    Y, st = improve_slivers(X, T, target_deg=25.0, boundary_move=0.25)
    bnd = np.unique(boundary_faces(T).reshape(-1))
    d = np.linalg.norm(Y[bnd] - X[bnd], axis=1)
    edges = {v: np.inf for v in bnd.tolist()}
    for tet in T:
        for a in tet:
            if a in edges:
                for b in tet:
                    if b != a:
                        edges[a] = min(edges[a], np.linalg.norm(X[a] - X[b]))
    lim = np.array([edges[v] for v in bnd.tolist()]) * 0.25
    assert (d <= lim * (1 + 1e-12)).all() and d.max() > 0
    assert (tet_volumes(Y, T) > 0).all()
