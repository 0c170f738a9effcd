"""Penalty contact with an offset hull, on the embedded render vertices (the paper's method;
REFERENCES "Contact").

Each render vertex ``p = sum_j w_j x_j`` (its tet's four nodes, barycentric weights ``w``) with
signed distance ``phi(p)`` to a collider (negative inside) feels, when ``phi < delta``, the
spring energy ``k/2 (delta - phi)^2``. Its gradient is spread to the cage nodes by ``w``; the
Hessian is the Gauss-Newton ``k (w w^T) (x) (n n^T)`` with ``n = grad phi``, always PSD.
Damping: ``k c/(2h) ((p - p_n) . n_n)^2`` on the active vertices (``c`` in s, like Rayleigh's
beta; ``n_n`` the normal at the step's start), so the spring's dampened force is applied
implicitly. The paper applies the spring to the closest
cage node; spreading it by the barycentric weights is the consistent generalisation.

A collider is anything with ``phi_grad(P) -> (phi (k,), grad (k,3))``: a grid SDF for bones
(static or keyed), a BVH of another muscle's surface (rigid in placement, deforming with the
solve in simulation); see `muscle_cli.fem.colliders`.
"""

from __future__ import annotations

import numpy as np


class ContactTerm:
    """Penalty contact of one body's embedded render vertices against a list of colliders.

    embed_tet (k,) int64 and embed_weights (k,4) float64 place the render vertices in the cage
    (the cage's tets (m,4) int64); ``offset`` delta in m, ``stiffness`` k in N/m, ``damping`` c
    in s; ``margin`` (m): vertices farther than offset + margin from every collider at the start
    of an iteration are skipped until the next one (they cannot reach the hull within a step
    whose motion is below the margin; the solver's steps are far smaller).
    """

    name = "contact"
    node_blocks = False   # its Hessian lives in tet blocks only

    def __init__(self, tets, embed_tet, embed_weights, colliders, offset: float, stiffness: float,
                 damping: float = 0.0, h: float = 0.01, margin: float | None = None, names=None, exclude=None):
        self.tets = np.ascontiguousarray(tets, dtype=np.int64)
        self.etet = np.ascontiguousarray(embed_tet, dtype=np.int64)
        self.w = np.ascontiguousarray(embed_weights, dtype=np.float64)
        self.nodes = self.tets[self.etet]            # (k,4) cage nodes of each render vertex
        self.colliders = list(colliders)
        self.names = list(names) if names is not None else [f"collider{i}" for i in range(len(self.colliders))]
        self.delta = float(offset)
        self.k = float(stiffness)
        self.c = float(damping)
        self.h = float(h)
        self.margin = 5.0 * self.delta + 1e-3 if margin is None else float(margin)
        # render vertices that never collide with a collider (e.g. at attachments to bones: a
        # tendon glued to the bone it inserts on must not be pushed off it)
        ex = exclude if isinstance(exclude, (list, tuple)) else [exclude] * len(self.colliders)
        everyone = np.arange(len(self.etet))
        self.eligible = [everyone if e is None else np.flatnonzero(~np.asarray(e, dtype=bool)) for e in ex]
        self.cand: list[np.ndarray] = [np.zeros(0, dtype=np.int64) for _ in self.colliders]
        self.n_fixed: list[np.ndarray] = [np.zeros((0, 3)) for _ in self.colliders]
        self.p_start = None
        self.p_ref = None          # per collider: embedding nodes' positions when its candidates were last built
        self.started = False
        self.emb_nodes = np.unique(self.nodes)
        # bound of a render vertex's motion per unit of node motion (> 1 for extrapolated ones)
        self.w_abs = float(np.abs(self.w).sum(axis=1).max()) if len(self.w) else 0.0
        self.snap = None           # per collider: its state then (moving colliders)
        self.refreshes = 0
        self.active_count = 0

    def points(self, x: np.ndarray, idx=None) -> np.ndarray:
        """(k,3) m: render vertex positions for cage positions x (n,3)."""
        if idx is None:
            return np.einsum("kj,kjd->kd", self.w, x[self.nodes])
        return np.einsum("kj,kjd->kd", self.w[idx], x[self.nodes[idx]])

    def begin_step(self, x_n: np.ndarray, h: float, t1: float | None = None) -> None:
        """Candidate vertices per collider: those within offset + margin when its candidate set
        was last built; it is rebuilt once the vertices and the collider together have moved
        half a margin since then (phi is 1-Lipschitz, so a non-candidate is still more than
        offset + margin/2 away, and the other half margin covers the motion within the step; the
        solver's steps move far less than the default 5 offsets + 1 mm). The vertices' motion is
        bounded without computing them: ``|dp| <= sum_j |w_j| max_j |dx_j|`` over the cage nodes
        that carry them. Moving colliders (a keyed bone, another muscle of the same solve) take
        their state for the step first (``begin_step(x_n, t1)``) and bound their own motion
        (``moved_since(snapshot)``, m). With damping, the contact normals of the candidates at
        x_n (held for the step)."""
        self.h = float(h)
        for col in self.colliders:
            if hasattr(col, "begin_step"):
                col.begin_step(x_n, t1)
        r = self.delta + self.margin
        if self.p_ref is None:
            self.p_ref = [None] * len(self.colliders)
            self.p_vert = [None] * len(self.colliders)
            self.snap = [None] * len(self.colliders)
        p = None
        xe = x_n[self.emb_nodes]
        for ci, col in enumerate(self.colliders):
            ref = self.p_ref[ci]
            if ref is None:
                moved = np.inf
            else:
                d = xe - ref
                moved = self.w_abs * float(np.sqrt(np.max(np.einsum("ij,ij->i", d, d)))) if len(d) else 0.0
                if hasattr(col, "moved_since"):
                    moved += col.moved_since(self.snap[ci])
            if moved <= 0.5 * self.margin:
                continue
            if p is None:
                p = self.points(x_n)
            if ref is not None:  # the bound says maybe: measure the vertices' motion exactly
                d = p - self.p_vert[ci]
                exact = float(np.sqrt(np.max(np.einsum("ij,ij->i", d, d)))) if len(d) else 0.0
                if hasattr(col, "moved_since"):
                    exact += col.moved_since(self.snap[ci])
                if exact <= 0.5 * self.margin:
                    continue
            pre = self.eligible[ci]
            box = getattr(col, "bounds", None)
            if box is not None:  # cheap broad phase: only vertices near the collider's box
                lo, hi = box
                pre = pre[np.all((p[pre] >= lo - r) & (p[pre] <= hi + r), axis=1)]
            if not len(pre):
                phi = np.zeros(0)
            elif getattr(col, "bounded", False):  # a BVH prunes everything farther than r
                phi, _ = col.phi_grad(p[pre], max_dist=r)
            else:
                phi, _ = col.phi_grad(p[pre])
            self.cand[ci] = pre[phi < r]
            self.p_ref[ci] = xe
            self.p_vert[ci] = p
            self.snap[ci] = col.snapshot() if hasattr(col, "snapshot") else None
            self.refreshes += 1
        self.started = True
        if self.c:  # the damping's normals and start positions (unused without damping)
            self.p_start = self.points(x_n) if p is None else p
            for ci, col in enumerate(self.colliders):
                idx = self.cand[ci]
                self.n_fixed[ci] = col.phi_grad(self.p_start[idx])[1] if len(idx) else np.zeros((0, 3))

    def begin_iteration(self, x: np.ndarray, t: float) -> None:
        """Nothing changes within a step: the candidates and the damping normals are fixed at
        its start, so the contact energy is one fixed function per step and Newton converges on
        it (per-iteration normals made the energy move under the line search and stalled
        convergence on the sample arm: 35 of 75 steps unconverged against 0)."""
        if not self.started:
            self.begin_step(x, self.h)

    def _per_collider(self, x):
        for ci, col in enumerate(self.colliders):
            idx = self.cand[ci]
            if len(idx) == 0:
                continue
            p = self.points(x, idx)
            phi, g = col.phi_grad(p)
            yield ci, idx, p, phi, g

    def energy(self, x: np.ndarray) -> float:
        e = 0.0
        for ci, idx, p, phi, g in self._per_collider(x):
            pen = np.maximum(self.delta - phi, 0.0)
            e += 0.5 * self.k * float(pen @ pen)
            if self.c:
                act = pen > 0
                d = np.einsum("ij,ij->i", p[act] - self.p_start[idx[act]], self.n_fixed[ci][act])
                e += 0.5 * self.k * self.c / self.h * float(d @ d)
        return e

    def add(self, x, grad, node_blocks):
        e = 0.0
        blocks = []
        active = 0
        for ci, idx, p, phi, g in self._per_collider(x):
            pen = self.delta - phi
            act = pen > 0
            if not act.any():
                continue
            ia = idx[act]
            pa, ga, pen_a = p[act], g[act], pen[act]
            active += len(ia)
            e += 0.5 * self.k * float(pen_a @ pen_a)
            f = -self.k * pen_a[:, None] * ga                   # dE/dp
            coef = np.full(len(ia), self.k)
            if self.c:
                nf = self.n_fixed[ci][act]
                d = np.einsum("ij,ij->i", pa - self.p_start[ia], nf)
                e += 0.5 * self.k * self.c / self.h * float(d @ d)
                f += (self.k * self.c / self.h * d)[:, None] * nf
            w = self.w[ia]
            np.add.at(grad, self.nodes[ia].ravel(), (w[:, :, None] * f[:, None, :]).reshape(-1, 3))
            # Gauss-Newton blocks: k (w w^T) (x) (n n^T) (+ damping k c/h (w w^T) (x) (n_f n_f^T))
            nn = coef[:, None, None] * np.einsum("ki,kj->kij", ga, ga)
            if self.c:
                nf = self.n_fixed[ci][act]
                nn += (self.k * self.c / self.h) * np.einsum("ki,kj->kij", nf, nf)
            B = np.einsum("ka,kb,kij->kaibj", w, w, nn).reshape(-1, 12, 12)
            blocks.append((self.etet[ia], B))
        self.active_count = active
        return e, blocks

    def penetration(self, x: np.ndarray) -> list[float]:
        """Max depth (m, >= 0) of the render vertices inside each collider at positions x."""
        p = self.points(x)
        out = []
        for col in self.colliders:
            phi, _ = col.phi_grad(p)
            out.append(float(max(0.0, -phi.min())) if len(phi) else 0.0)
        return out
