"""Isotropic remeshing of a closed triangle surface (Botsch & Kobbelt 2004), for tet cages.

A cage is much coarser than the render mesh it carries (400-5,000 tets against a 5k-20k-triangle
render surface), and TetGen keeps every boundary triangle, so the cage surface is made first: a
copy of the surface remeshed to a target edge length ``h``. Quadric decimation leaves long thin
triangles (at thin tendons in particular) on which TetGen's quality refinement explodes; an
isotropic remesh gives near-equilateral triangles of the size asked for.

The algorithm ("A remeshing approach to multiresolution modeling", Botsch & Kobbelt, SGP 2004),
repeated ``iterations`` times:

1. split every edge longer than 4/3 L (red-green templates, all at once, until none is left);
2. collapse edges shorter than 4/5 L into their midpoint, unless that would make an edge longer
   than 4/3 L, break the link condition (non-manifold result), flip or flatten a triangle;
3. flip edges that bring the valences of their four vertices closer to 6;
4. tangential relaxation: each vertex moves to the centroid of its neighbours within its tangent
   plane;
5. projection back onto the input surface (exact closest point).

``L`` is a sizing field, not a constant: ``h`` on flat parts, and down to ``min_frac * h`` where the
surface curves tightly (L <= 1/kappa_max, the local radius), graded so that neighbouring sizes
differ by at most ``grade`` times their distance. A thin tendon then keeps a round cross-section
(about six edges around) where a uniform remesh at the belly's size would flatten it.

Collapses and flips run sequentially in numba in a fixed order with "locked" one-rings (a vertex
whose faces changed is skipped until the pass ends and the adjacency is rebuilt), so the result
is deterministic. All functions take and return plain arrays: ``V`` (n,3) float64 m, ``T`` (t,3)
int64 vertex indices, counter-clockwise seen from outside.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from muscle_cli.geometry.closest import TriangleMesh

SPLIT = 4.0 / 3.0
COLLAPSE = 4.0 / 5.0


# --- adjacency -------------------------------------------------------------------------------
def _edges(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique undirected edges (e,2) int64 (sorted pairs, lexicographic) and, for every
    (triangle, local edge k) the edge id (t,3); local edge k runs T[:,k] -> T[:,(k+1)%3]."""
    a = T.reshape(-1)
    b = T[:, [1, 2, 0]].reshape(-1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    n = int(T.max()) + 1 if len(T) else 1
    key, inv = np.unique(lo * n + hi, return_inverse=True)
    E = np.stack([key // n, key % n], axis=1)
    return E, inv.reshape(-1, 3)


def _vertex_faces(T: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR of the faces around each vertex: offsets (n+1,) and face ids, in face order."""
    v = T.reshape(-1)
    f = np.repeat(np.arange(len(T), dtype=np.int64), 3)
    order = np.argsort(v, kind="stable")
    off = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(v, minlength=n), out=off[1:])
    return off, f[order]


def vertex_normals(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(n,3) float64 unit area-weighted vertex normals of ``V`` (n,3) m, ``T`` (t,3)."""
    fn = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    N = np.zeros_like(V)
    for k in range(3):
        np.add.at(N, T[:, k], fn)
    nrm = np.linalg.norm(N, axis=1, keepdims=True)
    return N / np.where(nrm > 0, nrm, 1.0)


def compact(V: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop unused vertices, keeping the order of the rest: (V', T')."""
    used = np.zeros(len(V), dtype=bool)
    used[T.reshape(-1)] = True
    new = np.cumsum(used) - 1
    return np.ascontiguousarray(V[used]), new[T].astype(np.int64)


# --- sizing field ----------------------------------------------------------------------------
def sizing_field(V: np.ndarray, T: np.ndarray, h: float, *, min_frac: float = 0.5,
                 grade: float = 0.5, cap: np.ndarray | None = None, scale: float = 0.0) -> np.ndarray:
    """(n,) float64 m: target edge length at each vertex of the surface ``V`` (n,3) m, ``T`` (t,3).

    ``h`` (m) where the surface is flat; ``1/kappa`` (the local radius of curvature, estimated
    from the turn of the vertex normals along each edge) where that is smaller, but never below
    ``min_frac * h``; no longer than ``cap`` (n,) float64 m where given (a thickness bound,
    which may go below ``min_frac * h``); then graded: ``L_i <= L_j + grade * |x_i - x_j|``
    along edges. ``scale`` (m, > 0): the curvature is averaged over about that radius first (on a
    surface that is fine against ``h`` with noisy normals, a voxel staircase smoothed, the
    edge-to-edge turn of the normals is noise and would call every vertex curved).
    """
    N = vertex_normals(V, T)
    E, _ = _edges(T)
    d = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", N[E[:, 0]], N[E[:, 1]]), -1.0, 1.0))
    kappa_e = turn / np.maximum(d, 1e-300)
    kappa = np.zeros(len(V))
    np.maximum.at(kappa, E[:, 0], kappa_e)
    np.maximum.at(kappa, E[:, 1], kappa_e)
    if scale > 0.0:
        kappa = _diffuse(kappa, E, len(V), scale / max(float(np.mean(d)), 1e-300))
    with np.errstate(divide="ignore"):
        L = np.where(kappa > 0, 1.0 / kappa, np.inf)
    L = np.clip(L, min_frac * h, h)
    if cap is not None:
        L = np.minimum(L, np.asarray(cap, dtype=np.float64))
    return graded(L, V, E, d, grade)


def _diffuse(f: np.ndarray, E: np.ndarray, n: int, radius_edges: float) -> np.ndarray:
    """(n,) ``f`` averaged over about ``radius_edges`` edges around each vertex: k = radius^2
    Jacobi steps of the one-ring mean (a random walk of k steps spreads over sqrt(k) edges), k at
    most 400."""
    import scipy.sparse as sp

    k = int(min(400, np.ceil(radius_edges**2)))
    if k <= 0:
        return f
    deg = np.bincount(E.reshape(-1), minlength=n).astype(np.float64)
    w = 1.0 / np.maximum(deg, 1.0)
    W = sp.csr_matrix((np.concatenate([w[E[:, 0]], w[E[:, 1]]]),
                       (np.concatenate([E[:, 0], E[:, 1]]), np.concatenate([E[:, 1], E[:, 0]]))), shape=(n, n))
    for _ in range(k):
        f = 0.5 * (f + W @ f)
    return f


def graded(L: np.ndarray, V: np.ndarray, E: np.ndarray, d: np.ndarray, grade: float) -> np.ndarray:
    """(n,) float64 m: the largest field ``<= L`` (n,) m with ``L_i <= L_j + grade * d_ij`` along
    the edges ``E`` (e,2) of lengths ``d`` (e,) m: ``min_j L_j + grade * path(i, j)``, one
    Dijkstra from a virtual source joined to every vertex j by an edge of length ``L_j``."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import dijkstra

    n = len(L)
    src = np.full(n, n)
    rows = np.concatenate([E[:, 0], E[:, 1], src])
    cols = np.concatenate([E[:, 1], E[:, 0], np.arange(n)])
    # a zero-length edge would vanish from the sparse matrix: the floor keeps it (rounding-level)
    w = np.concatenate([grade * d, grade * d, L])
    w = np.maximum(w, 1e-300)
    G = sp.csr_matrix((w, (rows, cols)), shape=(n + 1, n + 1))
    out = dijkstra(G, directed=True, indices=n)[:n]
    return np.minimum(out, L)


# --- 1. split ----------------------------------------------------------------------------------
def split_long_edges(V: np.ndarray, T: np.ndarray, L: np.ndarray, N: np.ndarray | None = None,
                     factor: float = SPLIT):
    """Split every edge longer than ``factor`` times its target length (mean of ``L`` (n,) m at
    its ends) at its midpoint, all at once with red-green templates; ``N`` (n,3) reference normals
    are averaged onto the midpoints. Returns (V, T, L, N, n_split)."""
    E, fe = _edges(T)
    Le = 0.5 * (L[E[:, 0]] + L[E[:, 1]])
    long_ = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1) > factor * Le
    ns = int(long_.sum())
    if ns == 0:
        return V, T, L, N, 0
    mid = np.full(len(E), -1, dtype=np.int64)
    mid[long_] = len(V) + np.arange(ns)
    V = np.concatenate([V, 0.5 * (V[E[long_, 0]] + V[E[long_, 1]])])
    L = np.concatenate([L, Le[long_]])
    if N is not None:
        nm = N[E[long_, 0]] + N[E[long_, 1]]
        N = np.concatenate([N, nm / np.maximum(np.linalg.norm(nm, axis=1, keepdims=True), 1e-300)])
    M = mid[fe]  # (t,3): midpoint on local edge k (T[k] -> T[k+1]) or -1
    out = [T[(M < 0).all(axis=1)]]
    cnt = (M >= 0).sum(axis=1)
    # one split: rotate so that the split edge is local edge 0 (a->b, midpoint m, apex c)
    for k in range(3):
        s = (cnt == 1) & (M[:, k] >= 0)
        a, b, c, m = T[s, k], T[s, (k + 1) % 3], T[s, (k + 2) % 3], M[s, k]
        out += [np.stack([a, m, c], 1), np.stack([m, b, c], 1)]
    # two splits: the unsplit edge is local edge k (c->a); split edges a->b (m1) and b->c (m2)
    for k in range(3):
        s = (cnt == 2) & (M[:, k] < 0)
        c, a, b = T[s, k], T[s, (k + 1) % 3], T[s, (k + 2) % 3]
        m1, m2 = M[s, (k + 1) % 3], M[s, (k + 2) % 3]
        out.append(np.stack([m1, b, m2], 1))
        # quad a, m1, m2, c: cut along its shorter diagonal
        d1 = np.linalg.norm(V[a] - V[m2], axis=1)
        d2 = np.linalg.norm(V[m1] - V[c], axis=1)
        use1 = d1 <= d2
        out += [np.stack([a, m1, m2], 1)[use1], np.stack([a, m2, c], 1)[use1],
                np.stack([a, m1, c], 1)[~use1], np.stack([m1, m2, c], 1)[~use1]]
    s = cnt == 3
    a, b, c = T[s, 0], T[s, 1], T[s, 2]
    m0, m1, m2 = M[s, 0], M[s, 1], M[s, 2]
    out += [np.stack([a, m0, m2], 1), np.stack([m0, b, m1], 1), np.stack([m2, m1, c], 1),
            np.stack([m0, m1, m2], 1)]
    return V, np.concatenate(out).astype(np.int64), L, N, ns


# --- 2. collapse -------------------------------------------------------------------------------
@njit(cache=True)
def _collapse_pass(V, T, L, N, cand, vf_off, vf_idx, hi, min_cos, ref_cos):
    nv = V.shape[0]
    nt = T.shape[0]
    locked = np.zeros(nv, dtype=np.bool_)
    face_alive = np.ones(nt, dtype=np.bool_)
    vert_alive = np.ones(nv, dtype=np.bool_)
    mark = np.zeros(nv, dtype=np.int64)  # stamp per vertex for ring intersections
    stamp = 0
    done = 0
    ring_a = np.empty(64, dtype=np.int64)
    for ci in range(cand.shape[0]):
        a = cand[ci, 0]
        b = cand[ci, 1]
        if locked[a] or locked[b]:
            continue
        na = vf_off[a + 1] - vf_off[a]
        nb = vf_off[b + 1] - vf_off[b]
        if na + nb > 60:
            continue
        # ring of a
        stamp += 1
        nra = 0
        for q in range(vf_off[a], vf_off[a + 1]):
            f = vf_idx[q]
            for k in range(3):
                w = T[f, k]
                if w != a and mark[w] != stamp:
                    mark[w] = stamp
                    ring_a[nra] = w
                    nra += 1
        # common neighbours of a and b; faces containing both
        ncommon = 0
        nshared = 0
        opp0 = -1
        opp1 = -1
        stamp_a = stamp
        stamp += 1
        for q in range(vf_off[b], vf_off[b + 1]):
            f = vf_idx[q]
            has_a = T[f, 0] == a or T[f, 1] == a or T[f, 2] == a
            if has_a:
                nshared += 1
                for k in range(3):
                    w = T[f, k]
                    if w != a and w != b:
                        if opp0 < 0:
                            opp0 = w
                        else:
                            opp1 = w
            for k in range(3):
                w = T[f, k]
                if w != b and w != a and mark[w] == stamp_a:
                    mark[w] = stamp  # count once
                    ncommon += 1
        if nshared != 2 or ncommon != 2 or opp0 < 0 or opp1 < 0:
            continue  # link condition (closed manifold: exactly the two opposite vertices)
        if (vf_off[opp0 + 1] - vf_off[opp0]) <= 3 or (vf_off[opp1 + 1] - vf_off[opp1]) <= 3:
            continue
        if na <= 3 or nb <= 3:
            continue
        p = 0.5 * (V[a] + V[b])
        ok = True
        # new edges no longer than hi * L; faces neither flipped nor flattened
        for side in range(2):
            u = a if side == 0 else b
            for q in range(vf_off[u], vf_off[u + 1]):
                f = vf_idx[q]
                i0 = T[f, 0]
                i1 = T[f, 1]
                i2 = T[f, 2]
                hasa = i0 == a or i1 == a or i2 == a
                hasb = i0 == b or i1 == b or i2 == b
                if hasa and hasb:
                    continue
                P0 = V[i0].copy()
                P1 = V[i1].copy()
                P2 = V[i2].copy()
                n_old = np.cross(P1 - P0, P2 - P0)
                if i0 == u:
                    P0 = p
                elif i1 == u:
                    P1 = p
                else:
                    P2 = p
                n_new = np.cross(P1 - P0, P2 - P0)
                lo_ = np.sqrt(np.sum(n_old * n_old))
                ln_ = np.sqrt(np.sum(n_new * n_new))
                if ln_ <= 1e-30 or np.sum(n_old * n_new) < min_cos * lo_ * ln_:
                    ok = False
                    break
                # the new face must still face the way the reference surface does under it
                rn = N[i0] + N[i1] + N[i2] - N[u] + 0.5 * (N[a] + N[b])
                lr = np.sqrt(np.sum(rn * rn))
                if lr > 0 and np.sum(rn * n_new) < ref_cos * lr * ln_:
                    ok = False
                    break
                for k in range(3):
                    w = T[f, k]
                    if w != u:
                        d = V[w] - p
                        lim = hi * 0.5 * (L[w] + 0.5 * (L[a] + L[b]))
                        if np.sum(d * d) > lim * lim:
                            ok = False
                            break
                if not ok:
                    break
            if not ok:
                break
        if not ok:
            continue
        # apply: b merges into a at the midpoint
        V[a] = p
        L[a] = 0.5 * (L[a] + L[b])
        nn = N[a] + N[b]
        ln = np.sqrt(np.sum(nn * nn))
        if ln > 0:
            N[a] = nn / ln
        for q in range(vf_off[b], vf_off[b + 1]):
            f = vf_idx[q]
            if T[f, 0] == a or T[f, 1] == a or T[f, 2] == a:
                face_alive[f] = False
            else:
                for k in range(3):
                    if T[f, k] == b:
                        T[f, k] = a
        vert_alive[b] = False
        locked[a] = True
        locked[b] = True
        for i in range(nra):
            locked[ring_a[i]] = True
        for q in range(vf_off[b], vf_off[b + 1]):
            f = vf_idx[q]
            for k in range(3):
                locked[T[f, k]] = True
        done += 1
    return done, face_alive


def collapse_short_edges(V: np.ndarray, T: np.ndarray, L: np.ndarray, N: np.ndarray, lo: float = COLLAPSE,
                         hi: float = SPLIT, min_cos: float = 0.8, ref_cos: float = 0.5, max_passes: int = 50):
    """Collapse edges shorter than ``lo`` times their target length (``L`` (n,) m per vertex),
    shortest (relative) first, in passes until none can go. ``N`` (n,3) are the reference surface's
    unit normals under the vertices: a collapse may not turn a face away from them by more than
    acos(ref_cos). Returns (V, T, L, N, n_collapsed)."""
    V = V.copy()
    L = L.copy()
    N = N.copy()
    total = 0
    for _ in range(max_passes):
        E, _ = _edges(T)
        Le = 0.5 * (L[E[:, 0]] + L[E[:, 1]])
        r = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1) / Le
        sel = np.flatnonzero(r < lo)
        if len(sel) == 0:
            break
        sel = sel[np.lexsort((sel, r[sel]))]
        off, idx = _vertex_faces(T, len(V))
        T = T.copy()
        n, alive = _collapse_pass(V, T, L, N, np.ascontiguousarray(E[sel]), off, idx, hi, min_cos, ref_cos)
        T = T[alive]
        total += n
        if n == 0:
            break
        used = np.zeros(len(V), dtype=bool)
        used[np.unique(T)] = True
        L, N = L[used], N[used]
        V, T = compact(V, T)
    return V, T, L, N, total


# --- 3. flip -----------------------------------------------------------------------------------
@njit(cache=True)
def _flip_pass(V, T, E, EF, valence, min_cos, max_turn_cos, quality, N, ref_cos):
    nv = V.shape[0]
    locked = np.zeros(nv, dtype=np.bool_)
    done = 0
    for e in range(E.shape[0]):
        a = E[e, 0]
        b = E[e, 1]
        f0 = EF[e, 0]
        f1 = EF[e, 1]
        if f0 < 0 or f1 < 0 or locked[a] or locked[b]:
            continue
        # orient: f0 has a->b
        k0 = -1
        for k in range(3):
            if T[f0, k] == a and T[f0, (k + 1) % 3] == b:
                k0 = k
        if k0 < 0:
            tmp = a
            a = b
            b = tmp
            for k in range(3):
                if T[f0, k] == a and T[f0, (k + 1) % 3] == b:
                    k0 = k
        if k0 < 0:
            continue
        c = T[f0, (k0 + 2) % 3]
        d = -1
        for k in range(3):
            w = T[f1, k]
            if w != a and w != b:
                d = w
        if d < 0 or c == d or locked[c] or locked[d]:
            continue
        va = valence[a]
        vb = valence[b]
        vc = valence[c]
        vd = valence[d]
        if va <= 3 or vb <= 3:
            continue
        if quality:
            # Delaunay-like: flip when it raises the smaller of the two triangles' min angles
            old_q = min(_min_angle_cos(V[a], V[b], V[c]), _min_angle_cos(V[b], V[a], V[d]))
            new_q = min(_min_angle_cos(V[c], V[a], V[d]), _min_angle_cos(V[d], V[b], V[c]))
            if new_q <= old_q + 1e-12:
                continue
        else:
            before = (va - 6) ** 2 + (vb - 6) ** 2 + (vc - 6) ** 2 + (vd - 6) ** 2
            after = (va - 7) ** 2 + (vb - 7) ** 2 + (vc - 5) ** 2 + (vd - 5) ** 2
            if after >= before:
                continue
        # geometry: the two old faces nearly coplanar, the new ones keep their orientation
        n0 = np.cross(V[b] - V[a], V[c] - V[a])
        n1 = np.cross(V[a] - V[b], V[d] - V[b])
        l0 = np.sqrt(np.sum(n0 * n0))
        l1 = np.sqrt(np.sum(n1 * n1))
        if l0 <= 0 or l1 <= 0 or np.sum(n0 * n1) < max_turn_cos * l0 * l1:
            continue
        m0 = np.cross(V[a] - V[c], V[d] - V[c])
        m1 = np.cross(V[b] - V[d], V[c] - V[d])
        lm0 = np.sqrt(np.sum(m0 * m0))
        lm1 = np.sqrt(np.sum(m1 * m1))
        nsum = n0 / l0 + n1 / l1
        if lm0 <= 0 or lm1 <= 0:
            continue
        ls = np.sqrt(np.sum(nsum * nsum))
        if np.sum(m0 * nsum) < min_cos * lm0 * ls or np.sum(m1 * nsum) < min_cos * lm1 * ls:
            continue
        r0 = N[a] + N[c] + N[d]
        r1 = N[b] + N[c] + N[d]
        lr0 = np.sqrt(np.sum(r0 * r0))
        lr1 = np.sqrt(np.sum(r1 * r1))
        if np.sum(m0 * r0) < ref_cos * lm0 * lr0 or np.sum(m1 * r1) < ref_cos * lm1 * lr1:
            continue
        T[f0, 0] = c
        T[f0, 1] = a
        T[f0, 2] = d
        T[f1, 0] = d
        T[f1, 1] = b
        T[f1, 2] = c
        valence[a] -= 1
        valence[b] -= 1
        valence[c] += 1
        valence[d] += 1
        locked[a] = True
        locked[b] = True
        locked[c] = True
        locked[d] = True
        done += 1
    return done


@njit(cache=True)
def _min_angle_cos(p, q, r):
    # a monotone stand-in for the smallest angle of triangle pqr: its sine-free measure
    # 1 - max cos(corner), larger is better (0 for a degenerate triangle)
    best = -2.0
    for k in range(3):
        if k == 0:
            o, u, w = p, q, r
        elif k == 1:
            o, u, w = q, r, p
        else:
            o, u, w = r, p, q
        x = u - o
        y = w - o
        den = np.sqrt(np.sum(x * x) * np.sum(y * y))
        c = np.sum(x * y) / den if den > 0 else 1.0
        if c > best:
            best = c
    return 1.0 - best


def flip_edges(V: np.ndarray, T: np.ndarray, N: np.ndarray, min_cos: float = 0.2, max_turn_deg: float = 30.0,
               passes: int = 3, quality: bool = False, ref_cos: float = 0.5):
    """Flip edges that bring their four vertices' valences closer to 6 (Botsch & Kobbelt) or,
    with ``quality``, that raise the smaller minimum angle of the two triangles, without flipping
    across a crease sharper than ``max_turn_deg`` or folding a face. Returns (T, n_flipped)."""
    T = T.copy()
    total = 0
    for _ in range(passes):
        E, fe = _edges(T)
        EF = np.full((len(E), 2), -1, dtype=np.int64)
        eid = fe.reshape(-1)
        f = np.repeat(np.arange(len(T)), 3)
        order = np.argsort(eid, kind="stable")
        se, sf = eid[order], f[order]
        first = np.ones(len(se), dtype=bool)
        first[1:] = se[1:] != se[:-1]
        EF[se[first], 0] = sf[first]
        EF[se[~first], 1] = sf[~first]
        # an edge whose flip would duplicate an existing edge: mark it unflippable by
        # checking c-d against the edge set after computing the opposite vertices
        opp = _opposite_vertices(T, E, EF)
        key = E[:, 0] * len(V) + E[:, 1]
        ok = (opp[:, 0] >= 0) & (opp[:, 1] >= 0)
        cd = np.sort(opp, axis=1)
        dup = np.isin(cd[:, 0] * len(V) + cd[:, 1], key) & ok
        EF[dup] = -1
        valence = np.bincount(T.reshape(-1), minlength=len(V)).astype(np.int64)
        n = _flip_pass(V, T, E, EF, valence, min_cos, np.cos(np.radians(max_turn_deg)), quality, N, ref_cos)
        total += n
        if n == 0:
            break
    return T, total


def _opposite_vertices(T: np.ndarray, E: np.ndarray, EF: np.ndarray) -> np.ndarray:
    """(e,2) int64: the vertex of each of an edge's two faces that is not on the edge."""
    out = np.full((len(E), 2), -1, dtype=np.int64)
    for s in range(2):
        f = EF[:, s]
        ok = f >= 0
        tri = T[f[ok]]
        e = E[ok]
        third = tri.sum(axis=1) - e[:, 0] - e[:, 1]
        out[ok, s] = third
    return out


# --- 4-5. relax and project ----------------------------------------------------------------------
def tangential_relax(V: np.ndarray, T: np.ndarray, weight: float = 1.0) -> np.ndarray:
    """Move each vertex of ``V`` (n,3) m toward the centroid of its neighbours, in its tangent
    plane only (so the surface does not shrink). Returns the new (n,3) positions."""
    E, _ = _edges(T)
    n = len(V)
    S = np.zeros_like(V)
    np.add.at(S, E[:, 0], V[E[:, 1]])
    np.add.at(S, E[:, 1], V[E[:, 0]])
    deg = np.bincount(E.reshape(-1), minlength=n).astype(np.float64)
    c = S / deg[:, None]
    N = vertex_normals(V, T)
    d = c - V
    d -= np.einsum("ij,ij->i", d, N)[:, None] * N
    return V + weight * d


class _Projector:
    """Closest point on the reference surface ``V`` (n,3) m, ``T`` (t,3) among the triangles
    that face the same way as the moving vertex (so that a vertex near a thin sheet or a sharp
    rim is not snapped onto the opposite side, which folds the remesh)."""

    def __init__(self, V: np.ndarray, T: np.ndarray, k: int = 24):
        self.ref = TriangleMesh(V, T)
        self.k = min(k, len(T))
        self.tree = self.ref.ctree

    def __call__(self, X: np.ndarray, N: np.ndarray) -> np.ndarray:
        from muscle_cli.geometry.selectors import closest_points_on_triangles

        r = self.ref
        _, cand = self.tree.query(X, k=self.k)
        cand = cand.reshape(len(X), -1)
        pi = np.repeat(np.arange(len(X)), cand.shape[1])
        ti = cand.reshape(-1)
        q = closest_points_on_triangles(X[pi], r.A[ti], r.B[ti], r.C[ti])
        d2 = np.einsum("ij,ij->i", X[pi] - q, X[pi] - q)
        facing = np.einsum("ij,ij->i", r.face_normal[ti], N[pi]) > 0.0
        d2 = np.where(facing, d2, np.inf).reshape(len(X), -1)
        best = np.argmin(d2, axis=1)
        out = q.reshape(len(X), -1, 3)[np.arange(len(X)), best]
        tri = cand[np.arange(len(X)), best]
        none = ~np.isfinite(d2[np.arange(len(X)), best])
        if none.any():
            q2, _, t2 = r.closest(X[none])
            out[none] = q2
            tri[none] = t2
        return out, r.face_normal[tri]


def face_normals(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(t,3) float64 unit normals of the triangles ``T`` (t,3) over ``V`` (n,3) m."""
    n = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    nrm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(nrm > 0, nrm, 1.0)


def _safe_move(X: np.ndarray, N: np.ndarray, Xnew: np.ndarray, Nnew: np.ndarray, F: np.ndarray,
               min_cos: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``Xnew`` (n,3) with reference normals ``Nnew`` (n,3), except that the vertices of
    faces that would turn by more than acos(min_cos) from their old normal or from the reference
    surface's normal (a fold in the making) keep their old positions ``X`` and normals ``N``."""
    n0 = face_normals(X, F)
    out, nout = Xnew.copy(), Nnew.copy()
    for _ in range(10):
        fn = face_normals(out, F)
        rn = nout[F].sum(axis=1)
        rn /= np.maximum(np.linalg.norm(rn, axis=1, keepdims=True), 1e-300)
        turned = (np.einsum("ij,ij->i", n0, fn) < min_cos) | (np.einsum("ij,ij->i", rn, fn) < min_cos)
        if not turned.any():
            break
        back = np.unique(F[turned])
        out[back] = X[back]
        nout[back] = N[back]
    return out, nout


def remesh(V: np.ndarray, T: np.ndarray, h: float, *, iterations: int = 8, min_frac: float = 0.5,
           grade: float = 0.5, sizing: np.ndarray | None = None, curvature_scale: float = 0.0
           ) -> tuple[np.ndarray, np.ndarray]:
    """Isotropic remesh of the closed surface ``V`` (n,3) float64 m, ``T`` (t,3) int64 toward edge
    length ``h`` (m), finer where the surface curves tightly (see `sizing_field`) and, when
    ``sizing`` (n,) float64 m is given, nowhere longer than it (per input vertex; graded too);
    ``curvature_scale`` (m): see `sizing_field`'s ``scale``.

    Returns (V', T'): (n',3) float64 m on the input surface, (t',3) int64 triangles with the
    input's orientation. The caller checks the result (closed, manifold, no self-intersection).
    """
    V = np.ascontiguousarray(V, dtype=np.float64)
    T = np.ascontiguousarray(T, dtype=np.int64)
    ref = _Projector(V, T)
    L0 = sizing_field(V, T, h, min_frac=min_frac, grade=grade, cap=sizing, scale=curvature_scale)
    size_tree = cKDTree(V)
    X, F = V.copy(), T.copy()
    L = L0.copy()
    N = vertex_normals(V, T)
    for _ in range(iterations):
        for _ in range(8):
            X, F, L, N, ns = split_long_edges(X, F, L, N)
            if ns == 0:
                break
        X, F, L, N, _ = collapse_short_edges(X, F, L, N)
        X, F, L, N, _ = remove_valence3(X, F, L, N)
        F, _ = flip_edges(X, F, N)
        Xp, Np = ref(tangential_relax(X, F), vertex_normals(X, F))
        X, N = _safe_move(X, N, Xp, Np, F)
        _, nearest = size_tree.query(X)
        L = L0[nearest]
    X, F = clean_slivers(X, F, L, N, ref)
    X, F, _, _, _ = remove_valence3(X, F, np.zeros(len(X)), np.zeros((len(X), 3)))
    X, F = repair_sharp(X, F, ref)
    return X, F


def _tri_min_angle(P: np.ndarray) -> np.ndarray:
    """(k,) degrees: smallest corner of triangles ``P`` (k,3,3)."""
    out = np.full(len(P), 180.0)
    for k in range(3):
        u = P[:, (k + 1) % 3] - P[:, k]
        w = P[:, (k + 2) % 3] - P[:, k]
        c = np.einsum("ij,ij->i", u, w) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1), 1e-300)
        out = np.minimum(out, np.degrees(np.arccos(np.clip(c, -1, 1))))
    return out


def _unit_normals(P: np.ndarray) -> np.ndarray:
    n = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


def repair_sharp(V: np.ndarray, T: np.ndarray, ref: _Projector | None = None, target: float = 10.0,
                 rounds: int = 12, max_turn_deg: float = 60.0) -> tuple[np.ndarray, np.ndarray]:
    """Mend the few triangles with a corner under ``target`` degrees that a remesh leaves where it
    is constrained (tendon tips, rods a few edges around): a cap (a corner over 120 degrees) has
    its longest edge flipped, a needle its shortest edge collapsed (into whichever of its ends or
    midpoint leaves the best corners), each only if the worst corner of the faces it touches gets
    better, no face turns by more than ``max_turn_deg`` and the surface stays a closed manifold
    (link condition; no vertex left with fewer than three faces). Moved vertices go back onto
    ``ref``. ``V`` (n,3) m, ``T`` (t,3); returns (V', T')."""
    V = V.copy()
    T = [list(f) for f in np.asarray(T).tolist()]
    cos_turn = np.cos(np.radians(max_turn_deg))
    for _ in range(rounds):
        V, Ta, _, _, _ = remove_valence3(V, np.asarray(T, dtype=np.int64), np.zeros(len(V)), np.zeros((len(V), 3)))
        T = Ta.tolist()
        ang = _tri_min_angle(V[Ta])
        bad = np.flatnonzero(ang < target)
        if len(bad) == 0:
            break
        vf: dict[int, set] = {}
        for i, f in enumerate(T):
            for v in f:
                vf.setdefault(v, set()).add(i)
        dead: set = set()
        touched: set = set()
        moved: set = set()
        for f in bad[np.argsort(ang[bad], kind="stable")].tolist():
            if f in touched or f in dead:
                continue
            a, b, c = T[f]
            P = V[[a, b, c]]
            e = [np.linalg.norm(P[(k + 1) % 3] - P[k]) for k in range(3)]  # edge k: corner k -> k+1
            cosines = [np.dot(P[(k + 1) % 3] - P[k], P[(k + 2) % 3] - P[k]) / max(e[k] * e[(k + 2) % 3], 1e-300)
                       for k in range(3)]
            done = False
            if min(cosines) < -0.5:  # a cap: flip the edge opposite the obtuse corner
                k = int(np.argmin(cosines))
                done = _try_flip(V, T, vf, f, (k + 1) % 3, cos_turn, dead, touched)
            for k in np.argsort(e, kind="stable").tolist() if not done else []:
                # a needle (or a cap that would not flip): collapse its shortest edge that may go
                if _try_collapse(V, T, vf, T[f][k], T[f][(k + 1) % 3], cos_turn, dead, touched, moved):
                    break
        if not touched:
            break
        T = [f for i, f in enumerate(T) if i not in dead]
        if ref is not None and moved:
            Ta = np.asarray(T, dtype=np.int64)
            idx = np.array(sorted(moved), dtype=np.int64)
            Vp, _ = ref(V[idx], vertex_normals(V, Ta)[idx])
            V[idx] = Vp
        # (a collapse can leave a vertex of valence 3: the next round removes it first)
        V, Ta = compact(V, np.asarray(T, dtype=np.int64))
        T = Ta.tolist()
    Ta = np.asarray(T, dtype=np.int64)
    return compact(V, Ta)


def _try_flip(V, T, vf, f, k, cos_turn, dead, touched) -> bool:
    """Flip the edge from corner k of face f to corner k+1 (its other face g), if it improves."""
    a, b = T[f][k], T[f][(k + 1) % 3]
    c = T[f][(k + 2) % 3]
    gs = [g for g in vf[a] & vf[b] if g != f and g not in dead]
    if len(gs) != 1 or gs[0] in touched:
        return False
    g = gs[0]
    d = [v for v in T[g] if v not in (a, b)][0]
    if c == d or (vf[c] & vf[d]) - dead:  # the edge c-d exists already
        return False
    old = V[np.array([[a, b, c], T[g]])]
    new_f = [a, d, c]
    new_g = [d, b, c]
    new = V[np.array([new_f, new_g])]
    if _tri_min_angle(new).min() <= _tri_min_angle(old).min():
        return False
    n_old = _unit_normals(old).sum(axis=0)
    n_old /= max(np.linalg.norm(n_old), 1e-300)
    nn = _unit_normals(new)
    if (nn @ n_old < cos_turn).any() or nn[0] @ nn[1] < cos_turn:
        return False
    T[f], T[g] = new_f, new_g
    vf[b].discard(f)
    vf[a].discard(g)
    vf[d].add(f)
    vf[c].add(g)
    touched.update((f, g))
    return True


def _try_collapse(V, T, vf, a, b, cos_turn, dead, touched, moved) -> bool:
    """Collapse edge a-b into the best of a, b and their midpoint, if it improves."""
    fa = vf[a] - dead
    fb = vf[b] - dead
    shared = fa & fb
    if len(shared) != 2 or (fa | fb) & touched:
        return False
    opp = [[v for v in T[s] if v not in (a, b)][0] for s in shared]
    ring_a = {v for s in fa for v in T[s]} - {a}
    ring_b = {v for s in fb for v in T[s]} - {b}
    if ring_a & ring_b != set(opp) or any(len(vf[o] - dead) <= 3 for o in opp):
        return False
    rest = sorted((fa | fb) - shared)
    F0 = np.asarray([T[i] for i in rest], dtype=np.int64)
    old_min = min(_tri_min_angle(V[F0]).min(), _tri_min_angle(V[np.asarray([T[s] for s in shared])]).min())
    n0 = _unit_normals(V[F0])
    F1 = np.where(F0 == b, a, F0)
    best, best_p = old_min, None
    for p in (V[a].copy(), V[b].copy(), 0.5 * (V[a] + V[b])):
        keep = V[a].copy()
        V[a] = p
        P = V[F1]
        V[a] = keep
        nn = _unit_normals(P)
        if (np.einsum("ij,ij->i", nn, n0) < cos_turn).any():
            continue
        m = _tri_min_angle(P).min()
        if m > best:
            best, best_p = m, p
    if best_p is None:
        return False
    V[a] = best_p
    for i in rest:
        T[i] = [a if v == b else v for v in T[i]]
        if i in vf[b]:
            vf[a].add(i)
    for s in shared:
        dead.add(s)
        for v in T[s]:
            vf[v].discard(s)
    vf[b] = set()
    touched.update(rest)
    moved.add(a)
    return True


def untangle(V: np.ndarray, T: np.ndarray, rounds: int = 20, rings: int = 2) -> tuple[np.ndarray, int]:
    """Smooth away the folds of a remesh that crosses itself: the vertices of the crossing
    triangles and their ``rings``-ring move halfway to the mean of their neighbours (off the
    reference surface: a cage surface only has to approximate the muscle), repeated while any
    pair still crosses, at most ``rounds`` times. ``V`` (n,3) m, ``T`` (t,3). Returns (V', the
    pairs still crossing)."""
    V = V.copy()
    E, _ = _edges(T)
    n = len(V)
    deg = np.bincount(E.reshape(-1), minlength=n).astype(np.float64)[:, None]
    pairs = self_intersections(V, T)
    for _ in range(rounds):
        if len(pairs) == 0:
            break
        sel = np.zeros(n, dtype=bool)
        sel[T[np.unique(pairs)].reshape(-1)] = True
        for _ in range(rings):
            grow = sel.copy()
            grow[E[:, 0]] |= sel[E[:, 1]]
            grow[E[:, 1]] |= sel[E[:, 0]]
            sel = grow
        S = np.zeros_like(V)
        np.add.at(S, E[:, 0], V[E[:, 1]])
        np.add.at(S, E[:, 1], V[E[:, 0]])
        V[sel] += 0.5 * (S[sel] / deg[sel] - V[sel])
        pairs = self_intersections(V, T)
    return V, int(len(pairs))


def remove_valence3(V: np.ndarray, T: np.ndarray, L: np.ndarray, N: np.ndarray):
    """Remove the vertices of valence 3 (three faces, a tiny tetrahedral cap or a spike: an
    isotropic remesh never wants them, and collapses refuse them): their three faces become one
    triangle over their three neighbours, when that triangle is not already a face and every
    neighbour keeps valence >= 3. Non-adjacent ones at a time, repeated while any goes.
    ``V`` (n,3) m, ``T`` (t,3), ``L`` (n,) m and ``N`` (n,3) per-vertex data carried along.
    Returns (V, T, L, N, n_removed)."""
    total = 0
    for _ in range(8):
        off, idx = _vertex_faces(T, len(V))
        val = np.diff(off)
        cand = np.flatnonzero(val == 3)
        if len(cand) == 0:
            break
        faces = set(map(tuple, np.sort(T, axis=1).tolist()))
        alive = np.ones(len(T), dtype=bool)
        busy = np.zeros(len(V), dtype=bool)
        new = []
        for v in cand.tolist():
            fs = idx[off[v]:off[v + 1]]
            ring = set(T[fs].reshape(-1).tolist()) - {v}
            if len(ring) != 3 or busy[v] or any(busy[r] for r in ring) or not alive[fs].all():
                continue
            if tuple(sorted(ring)) in faces or any(val[r] - 1 < 3 for r in ring):
                continue
            f0 = T[fs[0]].tolist()
            k = f0.index(v)
            a, b = f0[(k + 1) % 3], f0[(k + 2) % 3]
            (c,) = ring - {a, b}
            # the faces around v run (v,a,b), (v,b,c), (v,c,a): the cap closes as (a,b,c)
            new.append((a, b, c))
            faces.add(tuple(sorted((a, b, c))))
            alive[fs] = False
            busy[v] = True
            for r in ring:
                busy[r] = True
                val[r] -= 1
        if not new:
            break
        T = np.concatenate([T[alive], np.array(new, dtype=np.int64)])
        used = np.zeros(len(V), dtype=bool)
        used[T.reshape(-1)] = True
        L, N = L[used], N[used]
        V, T = compact(V, T)
        total += len(new)
    return V, T, L, N, total


def clean_slivers(V: np.ndarray, T: np.ndarray, L: np.ndarray, N: np.ndarray, ref: _Projector | None = None,
                  min_angle: float = 15.0, rounds: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Remove the few bad triangles an isotropic remesh can leave where it is constrained (thin
    tendons, poles): quality flips (caps, an angle near 180 degrees) and collapses of the shortest
    edge of needles (min angle below ``min_angle`` degrees), then reprojection onto ``ref``.
    ``V`` (n,3) m, ``T`` (t,3), ``L`` (n,) m target lengths, ``N`` (n,3) reference normals.
    Returns (V', T')."""
    for _ in range(rounds):
        T, _ = flip_edges(V, T, N, max_turn_deg=40.0, quality=True)
        ang = triangle_min_angles(V, T)
        bad = np.flatnonzero(ang < min_angle)
        if len(bad) == 0:
            break
        P = V[T[bad]]
        el = np.stack([np.linalg.norm(P[:, (k + 1) % 3] - P[:, k], axis=1) for k in range(3)], 1)
        k = np.argmin(el, axis=1)
        a, b = T[bad, k], T[bad, (k + 1) % 3]
        # a needle has one edge much shorter than the others; a cap is left to the flips
        needle = el[np.arange(len(bad)), k] < 0.5 * np.median(el, axis=1)
        if not needle.any():
            continue
        cand = np.unique(np.sort(np.stack([a[needle], b[needle]], 1), axis=1), axis=0)
        off, idx = _vertex_faces(T, len(V))
        V = V.copy()
        T = T.copy()
        Lc = L.copy()
        Nc = N.copy()
        n, alive = _collapse_pass(V, T, Lc, Nc, np.ascontiguousarray(cand), off, idx, 2.0, 0.0, 0.3)
        if n == 0:
            continue
        T = T[alive]
        used = np.zeros(len(V), dtype=bool)
        used[np.unique(T)] = True
        L, N = Lc[used], Nc[used]
        V, T = compact(V, T)
        if ref is not None:
            Vp, Np = ref(V, vertex_normals(V, T))
            V, N = _safe_move(V, N, Vp, Np, T)
    return V, T


# --- checks ------------------------------------------------------------------------------------
@njit(cache=True)
def _orient(a, b, c, d):
    # sign of the volume of (a, b, c, d): > 0 when d lies on the side a->b->c turns toward
    ab0 = b[0] - a[0]
    ab1 = b[1] - a[1]
    ab2 = b[2] - a[2]
    ac0 = c[0] - a[0]
    ac1 = c[1] - a[1]
    ac2 = c[2] - a[2]
    ad0 = d[0] - a[0]
    ad1 = d[1] - a[1]
    ad2 = d[2] - a[2]
    return ab0 * (ac1 * ad2 - ac2 * ad1) - ab1 * (ac0 * ad2 - ac2 * ad0) + ab2 * (ac0 * ad1 - ac1 * ad0)


@njit(cache=True)
def _segment_crosses(p, q, a, b, c):
    # strict crossing of segment pq through the interior of triangle abc (touching excluded)
    sp = _orient(a, b, c, p)
    sq = _orient(a, b, c, q)
    if (sp > 0.0 and sq > 0.0) or (sp < 0.0 and sq < 0.0) or sp == 0.0 or sq == 0.0:
        return False
    s1 = _orient(p, q, a, b)
    s2 = _orient(p, q, b, c)
    s3 = _orient(p, q, c, a)
    return (s1 > 0.0 and s2 > 0.0 and s3 > 0.0) or (s1 < 0.0 and s2 < 0.0 and s3 < 0.0)


@njit(cache=True)
def _pairs_intersect(V, T, pairs):
    out = np.zeros(pairs.shape[0], dtype=np.bool_)
    for k in range(pairs.shape[0]):
        i = pairs[k, 0]
        j = pairs[k, 1]
        # shared vertices
        nshared = 0
        for r in range(3):
            for s in range(3):
                if T[i, r] == T[j, s]:
                    nshared += 1
        if nshared >= 2:
            continue  # edge neighbours cannot cross without folding (TetGen reports that)
        hit = False
        if nshared == 1:
            # only the edge opposite the shared vertex can cross the other triangle
            for side in range(2):
                f = i if side == 0 else j
                g = j if side == 0 else i
                for r in range(3):
                    v = T[f, r]
                    if v == T[g, 0] or v == T[g, 1] or v == T[g, 2]:
                        p = V[T[f, (r + 1) % 3]]
                        q = V[T[f, (r + 2) % 3]]
                        if _segment_crosses(p, q, V[T[g, 0]], V[T[g, 1]], V[T[g, 2]]):
                            hit = True
                if hit:
                    break
        else:
            for side in range(2):
                f = i if side == 0 else j
                g = j if side == 0 else i
                for r in range(3):
                    p = V[T[f, r]]
                    q = V[T[f, (r + 1) % 3]]
                    if _segment_crosses(p, q, V[T[g, 0]], V[T[g, 1]], V[T[g, 2]]):
                        hit = True
                        break
                if hit:
                    break
        out[k] = hit
    return out


@njit(cache=True)
def _box_pairs(lo, hi, order):
    """Pairs (i, j) of boxes ``lo``/``hi`` (t,3) that overlap (closed), by sweep and prune along
    axis 0 in the sorted ``order`` (by lo[:, 0]); each pair once, as visited."""
    cap = 1024
    out = np.empty((cap, 2), np.int64)
    n = 0
    t = order.shape[0]
    for a in range(t):
        i = order[a]
        for b in range(a + 1, t):
            j = order[b]
            if lo[j, 0] > hi[i, 0]:
                break
            if lo[j, 1] > hi[i, 1] or lo[i, 1] > hi[j, 1] or lo[j, 2] > hi[i, 2] or lo[i, 2] > hi[j, 2]:
                continue
            if n == cap:
                cap *= 2
                o2 = np.empty((cap, 2), np.int64)
                o2[:n] = out[:n]
                out = o2
            out[n, 0] = min(i, j)
            out[n, 1] = max(i, j)
            n += 1
    return out[:n].copy()


def self_intersections(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(k,2) int64 pairs of triangles of ``T`` (t,3) over ``V`` (n,3) m that cross each other
    (i < j, sorted). Touching is not crossing; neighbours that share an edge are not tested.

    Broad phase: sweep and prune of the triangles' bounding boxes along the axis of the mesh's
    largest extent (cost about the pairs whose boxes overlap, whatever the spread of triangle
    sizes); narrow phase: exact-sign segment/triangle crossing tests in numba (two non-coplanar
    triangles cross iff an edge of one crosses the other).
    """
    V = np.ascontiguousarray(V, dtype=np.float64)
    T = np.ascontiguousarray(T, dtype=np.int64)
    if len(T) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    P = V[T]  # (t,3,3)
    lo, hi = P.min(axis=1), P.max(axis=1)
    ax = int(np.argmax(hi.max(axis=0) - lo.min(axis=0)))
    perm = [ax] + [k for k in range(3) if k != ax]
    lo, hi = np.ascontiguousarray(lo[:, perm]), np.ascontiguousarray(hi[:, perm])
    order = np.argsort(lo[:, 0], kind="stable").astype(np.int64)
    pairs = _box_pairs(lo, hi, order)
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    hit = _pairs_intersect(V, T, np.ascontiguousarray(pairs))
    out = pairs[hit]
    return out[np.lexsort((out[:, 1], out[:, 0]))]


def triangle_min_angles(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(t,) float64 degrees: smallest corner angle of each triangle."""
    P = V[T]
    out = np.full(len(T), 180.0)
    for k in range(3):
        u = P[:, (k + 1) % 3] - P[:, k]
        w = P[:, (k + 2) % 3] - P[:, k]
        c = np.einsum("ij,ij->i", u, w) / np.maximum(np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1), 1e-300)
        out = np.minimum(out, np.degrees(np.arccos(np.clip(c, -1, 1))))
    return out


def inflate_to_volume(V: np.ndarray, T: np.ndarray, volume: float, iterations: int = 4) -> np.ndarray:
    """(n,3) float64 m: the surface ``V`` (n,3) m, ``T`` (t,3) moved along its vertex normals by
    one uniform offset so that it encloses ``volume`` (m^3).

    A remesh with its vertices on the input surface is a chordal approximation: its flat
    triangles cut inside every convex bump, so it loses volume (about ``h^2 kappa / 8`` times the
    area) and almost every render vertex ends up just outside it. The offset that restores the
    volume (``(V0 - V) / area`` to first order, iterated) centres the cage on the render surface.
    """
    from muscle_cli.geometry.surface import signed_volume, triangle_areas

    X = V.copy()
    for _ in range(iterations):
        dv = volume - signed_volume(X, T)
        area = float(triangle_areas(X, T).sum())
        if abs(dv) <= 1e-9 * abs(volume):
            break
        X = X + (dv / area) * vertex_normals(X, T)
    return X
