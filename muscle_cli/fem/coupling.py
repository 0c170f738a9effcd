"""Fascia between muscles of one solve: nodes tied to a point of another muscle's cage surface.

A constraint with ``"to": OTHER`` (soft or sliding) binds each selected node ``i`` of one muscle,
at t = 0, to its closest point on the other muscle's cage boundary: triangle ``(j0, j1, j2)``
with barycentric weights ``b`` (fixed from then on), and the rest offset ``r = x_i - c`` with
``c = sum_a b_a y_ja``. Energies, with ``u = x_i - c(y) - r``:

- soft (a tie): ``k/2 |u|^2``; Hessian ``k (c c^T) (x) I3`` with ``c = [1, -b0, -b1, -b2]``;
- sliding (free along the surface): ``k/2 (u . n)^2``, ``n`` the unit normal of the bound
  triangle, refreshed at the start of every Newton iteration and held fixed within it (a bound
  triangle's normal changes smoothly; the sliding constraints on bones, whose closest triangle can
  switch, are held per step instead: `muscle_cli.fem.terms.SlidingTerm`, docs/REFERENCES.md
  "Constraints"); Hessian ``k (c c^T) (x) (n n^T)``.

Both act on the two muscles at once (equal and opposite forces, momentum conserved) and are
implicit: each tie is a 4-node "coupling element" ``[i, j0, j1, j2]`` of the solver's sparsity
pattern (`muscle_cli.fem.integrate.Solver` ``couplings``). The binding is fixed, so sliding is
exact for motions within the bound triangle's plane and an approximation (the plane extended)
beyond it; fascia slides millimetres, the cage triangles are several millimetres wide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muscle_cli.errors import InputError

SOFT = 0
SLIDING = 1


@dataclass
class Ties:
    """k ties. node (k,) int64 combined node ids; tri (k,3) int64 combined node ids; bary (k,3)
    float64; rest (k,3) m rest offset; k_spring (k,) N/m; mode (k,) int8 SOFT/SLIDING;
    summary: per constraint and muscle, {"name", "muscle", "to", "type", "nodes"}."""

    node: np.ndarray
    tri: np.ndarray
    bary: np.ndarray
    rest: np.ndarray
    k_spring: np.ndarray
    mode: np.ndarray
    summary: list

    def __len__(self) -> int:
        return len(self.node)

    @property
    def elements(self) -> np.ndarray:
        """(k,4) int64: the coupling elements ``[i, j0, j1, j2]``."""
        return np.concatenate([self.node[:, None], self.tri], axis=1)


def closest_facing(tm, P):
    """Closest points ``q`` (k,3) m and triangles (k,) on a `TriangleMesh` for points P (k,3) m,
    preferring, among triangles at the same distance (a closest point on an edge or a corner),
    the one whose plane faces the point (largest ``|n . (p - q)| / |p - q|``): the tie's normal is
    then the separation direction, not a side face's."""
    from muscle_cli.geometry.selectors import closest_points_on_triangles

    q, d, tri = tm.closest(P)
    tol = 1e-9 * max(tm.r, 1e-12)
    cand = tm.ctree.query_ball_point(P, d + tm.r + tol)
    for i, c in enumerate(cand):
        if d[i] <= tol:
            continue
        c = np.asarray(c, dtype=np.int64)
        qc = closest_points_on_triangles(np.repeat(P[i:i + 1], len(c), 0), tm.A[c], tm.B[c], tm.C[c])
        dc = np.linalg.norm(P[i] - qc, axis=1)
        near = dc <= d[i] + tol
        if near.sum() <= 1:
            continue
        c, qc, dc = c[near], qc[near], dc[near]
        facing = np.abs(np.einsum("ij,ij->i", tm.face_normal[c], P[i] - qc)) / dc
        j = int(np.lexsort((c, -facing))[0])
        q[i], tri[i] = qc[j], c[j]
    return q, tri


def bind_ties(cs, bodies: dict, hard: np.ndarray, meshes=None) -> Ties:
    """Bind the ``"to"`` constraints of ``cs`` (a `ConstraintSet`).

    bodies : name -> (offset int, points (n_b,3) m at t = 0, boundary faces (f,3) int64 local);
    hard : (n,) bool over combined nodes (hard nodes are not tied: they follow their
    manipulator); meshes : the meshes of ``near`` selectors (`muscle_cli.geometry.selectors.selector_mask`).
    `InputError` naming the constraint for an unknown muscle or an empty pick.
    """
    from muscle_cli.geometry.closest import TriangleMesh
    from muscle_cli.geometry.selectors import select_nodes, triangle_barycentric

    nodes, tris, barys, rests, ks, modes, summary = [], [], [], [], [], [], []
    surf_cache: dict = {}
    for c in cs.constraints:
        if c.to is None:
            continue
        if c.to not in bodies:
            raise InputError(f"{cs.path}: {c.where} ({c.name!r}): \"to\": {c.to!r} is not a muscle of this solve "
                             f"(muscles: {', '.join(map(repr, bodies))})")
        targets = [c.muscle] if c.muscle is not None else [m for m in bodies if m != c.to]
        for mname in targets:
            if mname not in bodies:
                continue  # a constraint for a muscle that is not in this solve
            off, P, _ = bodies[mname]
            idx = select_nodes(c, P, mname, str(cs.path), meshes)
            idx = idx[~hard[off + idx]]
            if c.to not in surf_cache:
                o2, P2, F2 = bodies[c.to]
                surf_cache[c.to] = (o2, TriangleMesh(P2, F2), F2)
            o2, tm, F2 = surf_cache[c.to]
            if len(idx):
                q, tri = closest_facing(tm, P[idx])
                b = triangle_barycentric(q, tm.A[tri], tm.B[tri], tm.C[tri])
                nodes.append(off + idx)
                tris.append(o2 + F2[tri])
                barys.append(b)
                rests.append(P[idx] - q)
                ks.append(np.full(len(idx), c.stiffness))
                modes.append(np.full(len(idx), SOFT if c.type == "soft" else SLIDING, dtype=np.int8))
            summary.append({"name": c.name, "muscle": mname, "to": c.to, "type": c.type, "nodes": int(len(idx))})
    cat = (lambda a, shape, dt: np.concatenate(a).astype(dt) if a else np.zeros(shape, dtype=dt))
    return Ties(cat(nodes, (0,), np.int64), cat(tris, (0, 3), np.int64), cat(barys, (0, 3), np.float64),
                cat(rests, (0, 3), np.float64), cat(ks, (0,), np.float64), cat(modes, (0,), np.int8), summary)


class TieTerm:
    """The ties as a solver term; ``first_coupling`` is the index of the first coupling element
    in the solver's pattern (the number of tets)."""

    name = "fascia"
    node_blocks = False

    def __init__(self, ties: Ties, first_coupling: int):
        self.t = ties
        self.ids = first_coupling + np.arange(len(ties), dtype=np.int64)
        self.c = np.concatenate([np.ones((len(ties), 1)), -ties.bary], axis=1)      # (k,4)
        self.nrm = np.zeros((len(ties), 3))
        self.sliding = ties.mode == SLIDING

    def _u(self, x):
        c = np.einsum("ka,kad->kd", self.t.bary, x[self.t.tri])
        return x[self.t.node] - c - self.t.rest

    def begin_iteration(self, x, t) -> None:
        if self.sliding.any():
            tri = x[self.t.tri[self.sliding]]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            self.nrm[self.sliding] = n / np.linalg.norm(n, axis=1, keepdims=True)

    def _force(self, u):
        """dE/du (k,3) and energy."""
        f = u.copy()
        s = self.sliding
        if s.any():
            un = np.einsum("ij,ij->i", u[s], self.nrm[s])
            f[s] = un[:, None] * self.nrm[s]
        f *= self.t.k_spring[:, None]
        e = 0.5 * float(np.einsum("ij,ij->", f, u))
        return f, e

    def energy(self, x) -> float:
        return self._force(self._u(x))[1]

    def add(self, x, grad, node_blocks):
        f, e = self._force(self._u(x))
        nodes = self.t.elements
        np.add.at(grad, nodes.ravel(), (self.c[:, :, None] * f[:, None, :]).reshape(-1, 3))
        I = np.broadcast_to(np.eye(3), (len(f), 3, 3)).copy()
        s = self.sliding
        if s.any():
            I[s] = np.einsum("ki,kj->kij", self.nrm[s], self.nrm[s])
        I *= self.t.k_spring[:, None, None]
        B = np.einsum("ka,kb,kij->kaibj", self.c, self.c, I).reshape(-1, 12, 12)
        return e, [(self.ids, B)]
