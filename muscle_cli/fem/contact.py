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

Which vertices are queried (the cost of contact). The energy is the sum over *every* eligible
render vertex; a vertex is skipped only when it is proven outside the hull. Each vertex keeps
the last fact known about it, a lower bound ``b`` of ``phi`` at the position ``r`` where it was
last queried (the exact ``phi``, or the query radius ``R`` when nothing was within it, or the
distance to the collider's bounding box). ``phi`` is ``lip``-Lipschitz (1 for exact distances,
the grid's own bound for a trilinear SDF), so at ``p`` it is at least ``b - lip |p - r|``; a
collider that moves by at most ``m`` lowers every bound by ``lip m``. A vertex is queried only
when its bound drops to the offset, so each evaluation touches about the vertices near the hull
(~100 on the sample arm, against 5,000 render vertices) and the result is exactly the full sum.
Queries are bounded by ``R`` and, for BVH colliders, start from the vertex's previous closest
triangle; a miss whose sign the bound cannot settle is queried again without a bound.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _embed(w, nodes, x, out):
    """out (k,3) m = sum_j w[:, j] x[nodes[:, j]] for weights w (k,4), nodes (k,4) int64, x (n,3) m."""
    for i in range(w.shape[0]):
        a, b, c, d = nodes[i, 0], nodes[i, 1], nodes[i, 2], nodes[i, 3]
        wa, wb, wc, wd = w[i, 0], w[i, 1], w[i, 2], w[i, 3]
        for k in range(3):
            out[i, k] = wa * x[a, k] + wb * x[b, k] + wc * x[c, k] + wd * x[d, k]


@njit(cache=True)
def _to_query(P, elig, ref_p, bound, lip, delta, out):
    """Indices j (into ``elig``, written to ``out``, count returned) of the eligible vertices
    not proven outside the hull: ``bound[j] - lip |P[elig[j]] - ref_p[j]| > delta`` fails (a nan
    bound or position is never proven outside)."""
    n = 0
    for j in range(elig.shape[0]):
        i = elig[j]
        dx = P[i, 0] - ref_p[j, 0]
        dy = P[i, 1] - ref_p[j, 1]
        dz = P[i, 2] - ref_p[j, 2]
        lo = bound[j] - lip * math.sqrt(dx * dx + dy * dy + dz * dz)
        if not lo > delta:
            out[n] = j
            n += 1
    return n


@njit(cache=True)
def _spread(nodes, w, f, nn, grad, B):
    """Gradient and Gauss-Newton blocks of the active vertices: ``grad[nodes[i, a]] += w[i, a]
    f[i]`` (f (a,3) N: dE/dp) and ``B[i]`` (12,12) = ``(w w^T) (x) nn[i]`` (nn (a,3,3) N/m)."""
    for i in range(nodes.shape[0]):
        for a in range(4):
            na = nodes[i, a]
            for d in range(3):
                grad[na, d] += w[i, a] * f[i, d]
        for a in range(4):
            for b in range(4):
                wab = w[i, a] * w[i, b]
                for r in range(3):
                    for c in range(3):
                        B[i, 3 * a + r, 3 * b + c] = wab * nn[i, r, c]


class _Facts:
    """Per collider: the eligible vertices and what is known about each (see the module doc)."""

    def __init__(self, elig: np.ndarray, lip: float):
        self.elig = elig                          # (e,) int64 render vertex ids
        self.lip = float(lip)
        self.bound = np.full(len(elig), np.nan)   # lower bound of phi at ref_p (nan: nothing known)
        self.ref_p = np.zeros((len(elig), 3))
        self.seed = np.full(len(elig), -1, dtype=np.int64)   # BVH: the previous closest triangle
        self.nstart = np.zeros((len(elig), 3))    # damping: the normal at the step's start
        self.nvalid = np.zeros(len(elig), dtype=bool)
        self.known = False                        # bounds set (`ContactTerm._first_bounds`)


class ContactTerm:
    """Penalty contact of one body's embedded render vertices against a list of colliders.

    embed_tet (k,) int64 and embed_weights (k,4) float64 place the render vertices in the cage
    (the cage's tets (m,4) int64); ``offset`` delta in m, ``stiffness`` k in N/m, ``damping`` c
    in s; ``margin`` (m): queries look for the surface within offset + margin (farther vertices
    learn only that they are that far, which keeps them unqueried until they have moved
    about a margin). ``exclude``: per collider (or one for all) a (k,) bool mask of render
    vertices that never collide with it (e.g. at attachments: a tendon glued to the bone it
    inserts on must not be pushed off it).
    """

    name = "contact"
    node_blocks = False   # its Hessian lives in tet blocks only

    def __init__(self, tets, embed_tet, embed_weights, colliders, offset: float, stiffness: float,
                 damping: float = 0.0, h: float = 0.01, margin: float | None = None, names=None, exclude=None):
        self.tets = np.ascontiguousarray(tets, dtype=np.int64)
        self.etet = np.ascontiguousarray(embed_tet, dtype=np.int64)
        self.w = np.ascontiguousarray(embed_weights, dtype=np.float64)
        self.nodes = np.ascontiguousarray(self.tets[self.etet])   # (k,4) cage nodes of each render vertex
        self.colliders = list(colliders)
        self.names = list(names) if names is not None else [f"collider{i}" for i in range(len(self.colliders))]
        self.delta = float(offset)
        self.k = float(stiffness)
        self.c = float(damping)
        self.h = float(h)
        self.margin = 5.0 * self.delta + 1e-3 if margin is None else float(margin)
        ex = exclude if isinstance(exclude, (list, tuple)) else [exclude] * len(self.colliders)
        everyone = np.arange(len(self.etet), dtype=np.int64)
        self.facts = [_Facts(everyone if e is None else np.flatnonzero(~np.asarray(e, dtype=bool)).astype(np.int64),
                             getattr(col, "lipschitz", 1.0)) for e, col in zip(ex, self.colliders)]
        self._snap = [None] * len(self.colliders)
        self._qbuf = np.empty(len(self.etet), dtype=np.int64)
        self._P = np.empty((len(self.etet), 3))
        self.p_start = None
        self.started = False
        self.queries = 0           # vertex queries so far (all colliders)
        self.active_count = 0

    def points(self, x: np.ndarray, idx=None) -> np.ndarray:
        """(k,3) m: render vertex positions for cage positions x (n,3) m (those of ``idx`` only)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        if idx is None:
            out = np.empty((len(self.etet), 3))
            _embed(self.w, self.nodes, x, out)
            return out
        out = np.empty((len(idx), 3))
        _embed(np.ascontiguousarray(self.w[idx]), np.ascontiguousarray(self.nodes[idx]), x, out)
        return out

    def begin_step(self, x_n: np.ndarray, h: float, t1: float | None = None) -> None:
        """Moving colliders (a keyed bone, another muscle of the same solve) take their state
        for the step (``begin_step(x_n, t1)``); what they moved since the last step
        (``moved_since(snapshot)``, m, an upper bound over the collider) lowers every vertex's
        bound. With damping, the step's start positions (the normals there are taken when a
        vertex first needs one)."""
        self.h = float(h)
        for ci, col in enumerate(self.colliders):
            if hasattr(col, "begin_step"):
                col.begin_step(x_n, t1)
            if hasattr(col, "moved_since"):
                if self._snap[ci] is not None:
                    m = float(col.moved_since(self._snap[ci]))
                    if m > 0.0:
                        f = self.facts[ci]
                        f.bound -= f.lip * m
                self._snap[ci] = col.snapshot()
        self.started = True
        if self.c:
            self.p_start = self.points(x_n)
            for f in self.facts:
                f.nvalid[:] = False

    def begin_iteration(self, x: np.ndarray, t: float) -> None:
        """Nothing changes within a step (the damping normals are those at its start), so the
        contact energy is one fixed function per step and Newton converges on it."""
        if not self.started:
            self.begin_step(x, self.h)

    # -- which vertices are inside the hull ---------------------------------------------------
    def _first_bounds(self, ci: int, P: np.ndarray) -> None:
        """Before any query: the distance to the collider's bounding box bounds phi from below
        for the vertices outside the box (nothing is known inside it)."""
        f = self.facts[ci]
        box = getattr(self.colliders[ci], "bounds", None)
        Pe = P[f.elig]
        f.ref_p[:] = Pe
        if box is None:
            f.bound[:] = -np.inf
            return
        lo, hi = (np.asarray(b, dtype=np.float64) for b in box)
        out = np.maximum(np.maximum(lo - Pe, Pe - hi), 0.0)
        d = np.sqrt(np.einsum("ij,ij->i", out, out))
        f.bound[:] = np.where(d > 0.0, d, -np.inf)

    def _query(self, ci: int, j: np.ndarray, Pq: np.ndarray):
        """phi (q,), grad (q,3) of the vertices ``facts[ci].elig[j]`` at Pq (q,3), exact; their
        facts are updated."""
        col = self.colliders[ci]
        f = self.facts[ci]
        R = self.delta + self.margin
        self.queries += len(j)
        q = getattr(col, "query", None)
        if q is None:
            phi, g = col.phi_grad(Pq)
            f.bound[j] = phi
            f.ref_p[j] = Pq
            return phi, g
        seeds = f.seed[j]
        phi, g = q(Pq, R, seeds)
        f.seed[j] = seeds
        miss = np.isnan(phi)
        bound = phi.copy()
        if miss.any():
            # nothing within R: phi > R or phi < -R; the old bound settles which when it says
            # phi > -R (else an unbounded query, which always finds the surface)
            jm = j[miss]
            d = Pq[miss] - f.ref_p[jm]
            lo = f.bound[jm] - f.lip * np.sqrt(np.einsum("ij,ij->i", d, d))
            out = lo > -R
            bound[np.flatnonzero(miss)[out]] = R
            phi[np.flatnonzero(miss)[out]] = np.inf
            unk = np.flatnonzero(miss)[~out]
            if len(unk):
                pu, gu = col.phi_grad(Pq[unk])
                phi[unk] = pu
                g[unk] = gu
                bound[unk] = pu
        f.bound[j] = bound
        f.ref_p[j] = Pq
        return phi, g

    def _inside(self, x):
        """Per collider with vertices inside the hull at x (n,3) m: (collider index, vertex ids
        (a,), positions (a,3) m, phi (a,) m, grad (a,3)); every other eligible vertex is proven
        outside. Positions that are not finite always count as inside (their energy is nan)."""
        P = self._P
        _embed(self.w, self.nodes, np.ascontiguousarray(x, dtype=np.float64), P)
        for ci in range(len(self.colliders)):
            f = self.facts[ci]
            if not len(f.elig):
                continue
            if not f.known:
                self._first_bounds(ci, P)
                f.known = True
            nq = _to_query(P, f.elig, f.ref_p, f.bound, f.lip, self.delta, self._qbuf)
            if nq == 0:
                continue
            j = self._qbuf[:nq].copy()
            Pq = P[f.elig[j]]
            phi, g = self._query(ci, j, Pq)
            act = ~(phi >= self.delta)
            if act.any():
                yield ci, j[act], Pq[act], phi[act], g[act]

    def _start_normals(self, ci: int, j: np.ndarray) -> np.ndarray:
        """(a,3): the collider's normals at the step's start positions of vertices elig[j]."""
        f = self.facts[ci]
        need = j[~f.nvalid[j]]
        if len(need):
            f.nstart[need] = self.colliders[ci].phi_grad(self.p_start[f.elig[need]])[1]
            f.nvalid[need] = True
        return f.nstart[j]

    def energy(self, x: np.ndarray) -> float:
        e = 0.0
        for ci, j, p, phi, g in self._inside(x):
            pen = self.delta - phi
            e += 0.5 * self.k * float(pen @ pen)
            if self.c:
                nf = self._start_normals(ci, j)
                d = np.einsum("ij,ij->i", p - self.p_start[self.facts[ci].elig[j]], nf)
                e += 0.5 * self.k * self.c / self.h * float(d @ d)
        return e

    def add(self, x, grad, node_blocks):
        e = 0.0
        blocks = []
        active = 0
        for ci, j, p, phi, g in self._inside(x):
            ia = self.facts[ci].elig[j]
            pen = self.delta - phi
            active += len(ia)
            e += 0.5 * self.k * float(pen @ pen)
            f = -self.k * pen[:, None] * g                     # dE/dp
            # Gauss-Newton blocks: k (w w^T) (x) (n n^T) (+ damping k c/h (w w^T) (x) (n_f n_f^T))
            nn = self.k * (g[:, :, None] * g[:, None, :])
            if self.c:
                nf = self._start_normals(ci, j)
                d = np.einsum("ij,ij->i", p - self.p_start[ia], nf)
                kc = self.k * self.c / self.h
                e += 0.5 * kc * float(d @ d)
                f += (kc * d)[:, None] * nf
                nn += kc * (nf[:, :, None] * nf[:, None, :])
            B = np.empty((len(ia), 12, 12))
            _spread(np.ascontiguousarray(self.nodes[ia]), np.ascontiguousarray(self.w[ia]), f, nn, grad, B)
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
