"""Penalty contact with an offset hull, on the embedded render vertices (the paper's method;
docs/REFERENCES.md "Contact").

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

Contacts that start inside (``ramp`` > 0). A render vertex that starts at ``phi0 < delta``
(inside the offset hull: scan data overlaps its bones, a template sinks into its neighbour)
would feel ``k (delta - phi0)`` at once: with the default 2,000 N/m and a vertex 1 mm inside,
2 N on a vertex of ~10 mg, and a thousand such vertices store ~1 mJ of spring energy that the
first implicit step turns into a fling of the whole muscle (the real biceps of issue #14 moved
16 mm on average for a 5 mm manipulator move). So each such vertex gets its own offset
``delta_i(t) = phi0 + (delta - phi0) s((t - t0) / ramp)``, ``s(u) = 3u^2 - 2u^3`` clamped to
[0, 1] (smoothstep: the hull starts on the vertex and grows to ``delta`` at zero rate at both
ends, so nothing is kicked at the start or when the ramp ends), and ``delta`` from ``t0 +
ramp`` on; the vertex is eased out at a rate of at most ``1.5 (delta - phi0) / ramp``. The
offset is taken at the step's end time ``t1`` and held for the step, so the energy stays one
fixed function per step. ``delta_i <= delta``, so the queries' proofs of being outside
(against ``delta``) still hold. Every other vertex has ``delta`` throughout (the paper's hull);
``ramp`` = 0 is the plain penalty, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from muscle_cli.fem.colliders import flip_to_winding


@njit(cache=True)
def _embed(w, nodes, x, out):
    """out (k,3) m = sum_j w[:, j] x[nodes[:, j]] for weights w (k,4), nodes (k,4) int64, x (n,3) m."""
    for i in range(w.shape[0]):
        a, b, c, d = nodes[i, 0], nodes[i, 1], nodes[i, 2], nodes[i, 3]
        wa, wb, wc, wd = w[i, 0], w[i, 1], w[i, 2], w[i, 3]
        for k in range(3):
            out[i, k] = wa * x[a, k] + wb * x[b, k] + wc * x[c, k] + wd * x[d, k]


@njit(cache=True)
def _gather_queries(P, elig, ref_p, bound, seed, lip, delta, J, PQ, SQ):
    """The eligible vertices not proven outside the hull, ``bound[j] - lip |P[elig[j]] -
    ref_p[j]| > delta`` failing (a nan bound or position is never proven outside): their
    indices j into ``elig`` to ``J``, positions to ``PQ`` (.,3), seeds to ``SQ``; returns how
    many."""
    n = 0
    for j in range(elig.shape[0]):
        i = elig[j]
        dx = P[i, 0] - ref_p[j, 0]
        dy = P[i, 1] - ref_p[j, 1]
        dz = P[i, 2] - ref_p[j, 2]
        lo = bound[j] - lip * math.sqrt(dx * dx + dy * dy + dz * dz)
        if not lo > delta:
            J[n] = j
            PQ[n, 0] = P[i, 0]
            PQ[n, 1] = P[i, 1]
            PQ[n, 2] = P[i, 2]
            SQ[n] = seed[j]
            n += 1
    return n


@njit(cache=True)
def _record(J, PQ, PHI, SQ, lip, R, bound, ref_p, seed, UNK):
    """Facts from the answers of queried vertices ``J`` at ``PQ`` (phi ``PHI``, nan for
    nothing within ``R``; new seeds ``SQ``). A miss is outside (phi > R) when the old bound
    says phi > -R: its bound becomes R and its ``PHI`` inf; else it goes to ``UNK`` (indices
    into J, count returned) for an unbounded query, which always finds the surface."""
    nu = 0
    for n in range(J.shape[0]):
        j = J[n]
        seed[j] = SQ[n]
        phi = PHI[n]
        if phi != phi:
            dx = PQ[n, 0] - ref_p[j, 0]
            dy = PQ[n, 1] - ref_p[j, 1]
            dz = PQ[n, 2] - ref_p[j, 2]
            lo = bound[j] - lip * math.sqrt(dx * dx + dy * dy + dz * dz)
            if lo > -R:
                bound[j] = R
                PHI[n] = np.inf
            else:
                UNK[nu] = n
                nu += 1
        else:
            bound[j] = phi
        ref_p[j, 0] = PQ[n, 0]
        ref_p[j, 1] = PQ[n, 1]
        ref_p[j, 2] = PQ[n, 2]
    return nu


@njit(cache=True)
def _actives(PHI, J, DV, A):
    """Indices n with PHI[n] below the offset ``DV[J[n]]`` of their vertex (or nan) to ``A``;
    returns how many."""
    na = 0
    for n in range(PHI.shape[0]):
        if not PHI[n] >= DV[J[n]]:
            A[na] = n
            na += 1
    return na


@njit(cache=True)
def _energy_and_spread(A, PQ, PHI, G, ids, nodes, w, k, DA, kc, NF, PS, want, grad, B):
    """Energy (J) of the active vertices (``A``: indices into the query arrays; ``ids`` their
    render vertex ids; ``DA`` (a,) m their offsets) and, when ``want``: their gradient spread
    to the cage nodes (``grad`` (n,3) N) and Gauss-Newton blocks ``B`` (a,12,12): ``f = -k pen
    n (+ kc d n_f)``, ``pen = DA - phi``, ``B = (w w^T) (x) (k n n^T (+ kc n_f n_f^T))``;
    damping (``kc`` > 0) with the start normals ``NF`` (a,3) and start positions ``PS`` (a,3)."""
    e = 0.0
    for a in range(A.shape[0]):
        n = A[a]
        i = ids[a]
        pen = DA[a] - PHI[n]
        e += 0.5 * k * (pen * pen)
        dd = 0.0
        if kc != 0.0:
            dd = ((PQ[n, 0] - PS[a, 0]) * NF[a, 0] + (PQ[n, 1] - PS[a, 1]) * NF[a, 1]
                  + (PQ[n, 2] - PS[a, 2]) * NF[a, 2])
            e += 0.5 * kc * (dd * dd)
        if not want:
            continue
        f0 = -k * pen * G[n, 0]
        f1 = -k * pen * G[n, 1]
        f2 = -k * pen * G[n, 2]
        if kc != 0.0:
            f0 += kc * dd * NF[a, 0]
            f1 += kc * dd * NF[a, 1]
            f2 += kc * dd * NF[a, 2]
        for q in range(4):
            nq = nodes[i, q]
            wq = w[i, q]
            grad[nq, 0] += wq * f0
            grad[nq, 1] += wq * f1
            grad[nq, 2] += wq * f2
        for r in range(3):
            for c in range(3):
                v = k * (G[n, r] * G[n, c])
                if kc != 0.0:
                    v += kc * (NF[a, r] * NF[a, c])
                for qa in range(4):
                    for qb in range(4):
                        B[a, 3 * qa + r, 3 * qb + c] = (w[i, qa] * w[i, qb]) * v
    return e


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
        # winding-number signs (surfaces with ``winding_sign``): valid at a point closer to
        # sgn_p than sgn_r minus how far the surface moved since (sgn_moved)
        self.sgn = np.ones(len(elig))
        self.sgn_p = np.zeros((len(elig), 3))
        self.sgn_r = np.full(len(elig), -1.0)
        self.sgn_moved = np.zeros(len(elig))
        self.known = False                        # bounds set (`ContactTerm._first_bounds`)
        self.dv = np.empty(len(elig))             # each vertex's offset for the step, m
        self.ramped = np.zeros(0, dtype=np.int64)  # indices into elig of vertices that start inside
        self.phi0 = np.zeros(0)                   # their phi at the start, m
        # query work arrays
        self.J = np.empty(len(elig), dtype=np.int64)
        self.PQ = np.empty((len(elig), 3))
        self.SQ = np.empty(len(elig), dtype=np.int64)
        self.UNK = np.empty(len(elig), dtype=np.int64)
        self.A = np.empty(len(elig), dtype=np.int64)


class ContactTerm:
    """Penalty contact of one body's embedded render vertices against a list of colliders.

    embed_tet (k,) int64 and embed_weights (k,4) float64 place the render vertices in the cage
    (the cage's tets (m,4) int64); ``offset`` delta in m, ``stiffness`` k in N/m, ``damping`` c
    in s; ``margin`` (m): queries look for the surface within offset + margin (farther vertices
    learn only that they are that far, which keeps them unqueried until they have moved
    about a margin). ``exclude``: per collider (or one for all) a (k,) bool mask of render
    vertices that never collide with it (e.g. at attachments: a tendon glued to the bone it
    inserts on must not be pushed off it). ``ramp`` (s, >= 0): vertices inside the hull at the
    initial positions ``x0`` (n,3) m and time ``t0`` (s) are eased out to it over ``ramp``
    seconds (module doc); ``start_inside`` then says, per collider, how many and how deep.
    """

    name = "contact"
    node_blocks = False   # its Hessian lives in tet blocks only

    def __init__(self, tets, embed_tet, embed_weights, colliders, offset: float, stiffness: float,
                 damping: float = 0.0, h: float = 0.01, margin: float | None = None, names=None, exclude=None,
                 ramp: float = 0.0, x0=None, t0: float = 0.0):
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
        self._P = np.empty((len(self.etet), 3))
        self._none3 = np.zeros((0, 3))
        self._none12 = np.zeros((0, 12, 12))
        self.p_start = None
        self.started = False
        self.queries = 0           # vertex queries so far (all colliders)
        self.active_count = 0
        if not (ramp >= 0.0 and math.isfinite(ramp)):
            raise ValueError(f"ramp: expected a time >= 0 s, got {ramp}")
        self.ramp = float(ramp)
        self.t0 = float(t0)
        for f in self.facts:
            f.dv[:] = self.delta
        if self.ramp > 0.0:
            if x0 is None:
                raise ValueError("ramp > 0 needs the initial positions x0")
            self._start_inside(x0)

    def _start_inside(self, x0) -> None:
        """The vertices inside the hull at x0 (n,3) m and t0, per collider, and their phi there
        (every eligible vertex queried once, exactly)."""
        P0 = self.points(x0)
        for col, f in zip(self.colliders, self.facts):
            if hasattr(col, "begin_step"):   # a keyed bone's pose, another body's surface, at t0
                col.begin_step(np.ascontiguousarray(x0, dtype=np.float64), self.t0)
            if not len(f.elig):
                continue
            phi = np.asarray(col.phi_grad(P0[f.elig])[0], dtype=np.float64)
            f.ramped = np.flatnonzero(phi < self.delta).astype(np.int64)
            f.phi0 = np.ascontiguousarray(phi[f.ramped])

    @property
    def start_inside(self) -> list[dict]:
        """Per collider: render vertices inside the offset hull at the start that the ramp eases
        out (``vertices``), the deepest one's depth below the hull (``max_depth_in_hull_m``,
        delta - phi0) and inside the collider (``max_depth_m``, -phi0, 0 when none is inside)."""
        out = []
        for f in self.facts:
            d = self.delta - f.phi0
            out.append({"vertices": int(len(f.ramped)), "max_depth_in_hull_m": float(d.max()) if len(d) else 0.0,
                        "max_depth_m": float(max(0.0, -f.phi0.min())) if len(d) else 0.0})
        return out

    def ramp_fraction(self, t: float) -> float:
        """s((t - t0) / ramp) in [0, 1]: how far the start-inside vertices' offsets have grown
        from their initial phi to delta at time t s (1 without a ramp)."""
        if self.ramp <= 0.0:
            return 1.0
        u = min(max((t - self.t0) / self.ramp, 0.0), 1.0)
        return u * u * (3.0 - 2.0 * u)

    def _set_offsets(self, t1) -> None:
        """Each eligible vertex's offset for a step ending at t1 (s; None: the start)."""
        if self.ramp <= 0.0:
            return
        s = self.ramp_fraction(self.t0 if t1 is None else float(t1))
        for f in self.facts:
            if len(f.ramped):
                f.dv[f.ramped] = self.delta if s >= 1.0 else f.phi0 + (self.delta - f.phi0) * s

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
        vertex first needs one). With a ramp, the offsets of the vertices that started inside,
        at t1."""
        self.h = float(h)
        self._set_offsets(t1)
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

    def _query(self, ci: int, nq: int):
        """phi (q,), grad (q,3) at the gathered positions ``PQ[:nq]`` of the vertices
        ``elig[J[:nq]]``, exact below the query radius (inf beyond, where the facts prove the
        vertex outside); their facts are updated."""
        col = self.colliders[ci]
        f = self.facts[ci]
        R = self.delta + self.margin
        self.queries += nq
        J, PQ, SQ = f.J[:nq], f.PQ[:nq], f.SQ[:nq]
        q = getattr(col, "query", None)
        if q is None:
            phi, g = col.phi_grad(PQ)
            phi = np.array(phi, dtype=np.float64)
            g = np.ascontiguousarray(g, dtype=np.float64)
        else:
            phi, g = q(PQ, R, SQ)
            if hasattr(col, "winding_sign"):
                self._winding_signs(col, f, J, PQ, phi, g)
        nu = _record(J, PQ, phi, SQ, f.lip, R, f.bound, f.ref_p, f.seed, f.UNK)
        if nu:
            unk = f.UNK[:nu]
            pu, gu = col.phi_grad(PQ[unk])
            phi[unk] = pu
            g[unk] = gu
            f.bound[J[unk]] = pu
        return phi, g

    @staticmethod
    def _winding_signs(col, f, J, PQ, phi, g) -> None:
        """Correct the pseudonormal signs of a surface's answers (phi (q,) m, g (q,3) at PQ (q,3)
        m for the vertices elig[J]) to its winding-number signs. Off the surface the sign can
        only change by crossing it, and none of it is nearer a point than its distance |phi|, so
        a vertex's sign holds while it stays within |phi| of where it was taken (less what the
        surface has moved since): a winding number is computed only when a vertex leaves that
        ball, a few per Newton iteration once contact has formed."""
        hit = np.flatnonzero(np.isfinite(phi))
        if not len(hit):
            return
        j = J[hit]
        off = PQ[hit] - f.sgn_p[j]
        d = np.sqrt(np.einsum("ij,ij->i", off, off))
        need = hit[~(d + (col.moved_total - f.sgn_moved[j]) < f.sgn_r[j])]
        if len(need):
            jn = J[need]
            f.sgn[jn] = col.winding_sign(np.ascontiguousarray(PQ[need]))
            f.sgn_p[jn] = PQ[need]
            f.sgn_r[jn] = np.abs(phi[need])
            f.sgn_moved[jn] = col.moved_total
        ph, gh = phi[hit], g[hit]
        flip_to_winding(ph, gh, f.sgn[j])
        phi[hit], g[hit] = ph, gh

    def _inside(self, x):
        """Per collider with vertices inside the hull at x (n,3) m: (collider index, indices A
        (a,) into its query arrays, their render vertex ids (a,), phi (q,) m and grad (q,3) of
        the queried vertices); every other eligible vertex is proven outside. Positions that
        are not finite always count as inside (their energy is nan)."""
        P = self._P
        _embed(self.w, self.nodes, np.ascontiguousarray(x, dtype=np.float64), P)
        for ci in range(len(self.colliders)):
            f = self.facts[ci]
            if not len(f.elig):
                continue
            if not f.known:
                self._first_bounds(ci, P)
                f.known = True
            nq = _gather_queries(P, f.elig, f.ref_p, f.bound, f.seed, f.lip, self.delta, f.J, f.PQ, f.SQ)
            if nq == 0:
                continue
            phi, g = self._query(ci, nq)
            na = _actives(phi, f.J, f.dv, f.A)
            if na:
                A = f.A[:na]
                yield ci, A, f.elig[f.J[A]], phi, g

    def _damping(self, ci: int, A: np.ndarray, ids: np.ndarray):
        """(kc, start normals (a,3), start positions (a,3)) of active vertices (kc = 0: none)."""
        if not self.c:
            return 0.0, self._none3, self._none3
        f = self.facts[ci]
        j = f.J[A]
        need = j[~f.nvalid[j]]
        if len(need):
            f.nstart[need] = self.colliders[ci].phi_grad(self.p_start[f.elig[need]])[1]
            f.nvalid[need] = True
        return self.k * self.c / self.h, np.ascontiguousarray(f.nstart[j]), np.ascontiguousarray(self.p_start[ids])

    def energy(self, x: np.ndarray) -> float:
        e = 0.0
        for ci, A, ids, phi, g in self._inside(x):
            kc, NF, PS = self._damping(ci, A, ids)
            f = self.facts[ci]
            e += _energy_and_spread(A, f.PQ, phi, g, ids, self.nodes, self.w, self.k, f.dv[f.J[A]], kc, NF, PS, False,
                                    self._none3, self._none12)
        return e

    def add(self, x, grad, node_blocks):
        e = 0.0
        blocks = []
        active = 0
        for ci, A, ids, phi, g in self._inside(x):
            kc, NF, PS = self._damping(ci, A, ids)
            B = np.empty((len(A), 12, 12))
            f = self.facts[ci]
            e += _energy_and_spread(A, f.PQ, phi, g, ids, self.nodes, self.w, self.k, f.dv[f.J[A]], kc, NF, PS, True,
                                    grad, B)
            blocks.append((self.etet[ids], B))
            active += len(A)
        self.active_count = active
        return e, blocks

    def penetration(self, x: np.ndarray, which: str = "all") -> list[float]:
        """Max depth (m, >= 0) inside each collider at cage positions x (n,3) m, of the render
        vertices ``which`` says: "all", "colliding" (those that collide with it) or "excluded"
        (those ``exclude`` keeps from it; 0 when none)."""
        if which not in ("all", "colliding", "excluded"):
            raise ValueError(f"which: expected all, colliding or excluded, got {which!r}")
        p = self.points(x)
        out = []
        for col, f in zip(self.colliders, self.facts):
            idx = None
            if which != "all":
                keep = np.zeros(len(p), dtype=bool)
                keep[f.elig] = True
                idx = np.flatnonzero(keep if which == "colliding" else ~keep)
            q = p if idx is None else np.ascontiguousarray(p[idx])
            phi = col.phi_grad(q)[0] if len(q) else np.zeros(0)
            out.append(float(max(0.0, -phi.min())) if len(phi) else 0.0)
        return out
