"""Fibre field and tendon/belly regions of a muscle cage (docs/REFERENCES.md "Fibre field and regions").

A harmonic field ``u`` on the tets (Laplace's equation with ``u = 0`` at the origin nodes and
``u = 1`` at the insertion nodes; Choi & Blemker 2013, Saito, Zhou & Kavan 2015), discretised with
linear tets: the P1 stiffness matrix ``K = sum_e V_e G_e G_e^T`` (``G_e`` the (4,3) gradients of
the barycentric functions), Dirichlet rows eliminated, solved by a sparse direct solve. The fibre
of a tet is ``grad u / |grad u|`` (constant per tet); a tet is tendon (region 1) where its mean
``u`` is below ``f`` or above ``1 - f``, belly (region 0) otherwise.

Default ends: the nodes within ``end_fraction`` of the muscle's length from either extreme along
its principal axis (the largest-variance direction of the nodes).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from muscle_cli.errors import ComputeError


def principal_axis(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid (3,) m and unit principal axis (3,) of the points ``X`` (n,3) m; the axis is
    signed so that its largest component is positive (deterministic)."""
    c = X.mean(axis=0)
    _, _, vt = np.linalg.svd(X - c, full_matrices=False)
    a = vt[0]
    if a[np.argmax(np.abs(a))] < 0:
        a = -a
    return c, a


def default_ends(X: np.ndarray, nodes: np.ndarray, end_fraction: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """(origin, insertion) node indices (sorted int64 arrays): the nodes among ``nodes`` (k,) of
    ``X`` (n,3) m within ``end_fraction`` of the length from the low / high extreme along the
    principal axis. The origin is the low end."""
    _, a = principal_axis(X)
    s = X[nodes] @ a
    lo, hi = s.min(), s.max()
    d = end_fraction * (hi - lo)
    return np.sort(nodes[s <= lo + d]), np.sort(nodes[s >= hi - d])


def barycentric_gradients(X: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per tet: volumes (m,) m^3 and gradients (m,4,3) 1/m of its four barycentric functions."""
    P = X[T]
    D = np.stack([P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], P[:, 3] - P[:, 0]], axis=2)
    Dinv = np.linalg.inv(D)            # rows: gradients of lambda_1..3
    G = np.concatenate([-Dinv.sum(axis=1, keepdims=True), Dinv], axis=1)
    vol = np.linalg.det(D) / 6.0
    return vol, G


def laplacian(X: np.ndarray, T: np.ndarray) -> sp.csr_matrix:
    """(n,n) CSR P1 stiffness (Laplace) matrix of the tet mesh ``X`` (n,3) m, ``T`` (m,4)."""
    vol, G = barycentric_gradients(X, T)
    Ke = np.einsum("e,eid,ejd->eij", vol, G, G)
    rows = np.repeat(T, 4, axis=1).reshape(-1)
    cols = np.tile(T, (1, 4)).reshape(-1)
    n = len(X)
    return sp.coo_matrix((Ke.reshape(-1), (rows, cols)), shape=(n, n)).tocsr()


def harmonic_field(X: np.ndarray, T: np.ndarray, zero: np.ndarray, one: np.ndarray) -> np.ndarray:
    """(n,) float64: the harmonic function with ``u = 0`` on nodes ``zero`` and ``1`` on nodes
    ``one`` (int arrays) over the tet mesh ``X`` (n,3) m, ``T`` (m,4)."""
    n = len(X)
    u = np.zeros(n)
    fixed = np.zeros(n, dtype=bool)
    fixed[zero] = True
    fixed[one] = True
    u[one] = 1.0
    free = np.flatnonzero(~fixed)
    if len(free) == 0:
        return u
    K = laplacian(X, T)
    A = K[free][:, free].tocsc()
    b = -K[free][:, np.flatnonzero(fixed)] @ u[fixed]
    x = spsolve(A, b)
    if not np.all(np.isfinite(x)):
        raise ComputeError("fibre field: the Laplace solve gave non-finite values (is the cage connected?)")
    u[free] = np.clip(x, 0.0, 1.0)  # the maximum principle holds up to round-off
    return u


def fibre_directions(X: np.ndarray, T: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(m,3) float64 unit fibres ``grad u / |grad u|`` per tet. Tets where ``u`` is constant
    (all four nodes on one end) take the mean direction of the tets they share a node with,
    repeated until every tet has one (the principal axis if nothing else is left)."""
    _, G = barycentric_gradients(X, T)
    g = np.einsum("ei,eid->ed", u[T], G)
    nrm = np.linalg.norm(g, axis=1)
    scale = np.median(nrm[nrm > 0]) if np.any(nrm > 0) else 1.0
    good = nrm > 1e-9 * scale
    F = np.zeros_like(g)
    F[good] = g[good] / nrm[good, None]
    if not good.all():
        n = len(X)
        inc = sp.coo_matrix((np.ones(T.size), (np.repeat(np.arange(len(T)), 4), T.reshape(-1))),
                            shape=(len(T), n)).tocsr()
        for _ in range(50):
            if good.all():
                break
            node_sum = inc.T @ (F * good[:, None])
            s = inc @ node_sum
            sn = np.linalg.norm(s, axis=1)
            fill = ~good & (sn > 0)
            F[fill] = s[fill] / sn[fill, None]
            good = good | fill
        if not good.all():
            F[~good] = principal_axis(X)[1]
    return F


def regions(T: np.ndarray, u: np.ndarray, tendon_fraction: float) -> np.ndarray:
    """(m,) int32: 1 (tendon) where the tet's mean ``u`` is below ``tendon_fraction`` or above
    ``1 - tendon_fraction``, else 0 (belly)."""
    ut = u[T].mean(axis=1)
    return ((ut < tendon_fraction) | (ut > 1.0 - tendon_fraction)).astype(np.int32)


# bins of the harmonic coordinate for `tendon_by_geometry` (50: 7 mm per bin along a 0.35 m biceps)
TENDON_BINS = 50


def cross_section_radii(u_points: np.ndarray, P: np.ndarray, bins: int = TENDON_BINS) -> np.ndarray:
    """(bins,) float64 m: the root-mean-square distance of the points ``P`` (k,3) m in each bin of
    their harmonic coordinate ``u_points`` (k,) in [0, 1] from the bin's centroid (a circular
    section of radius R gives R), smoothed by a 3-bin median; bins without points take their
    nearest non-empty neighbour's value."""
    b = np.clip((u_points * bins).astype(np.int64), 0, bins - 1)
    cnt = np.bincount(b, minlength=bins).astype(np.float64)
    c = np.stack([np.bincount(b, weights=P[:, k], minlength=bins) for k in range(3)], axis=1)
    c /= np.maximum(cnt, 1.0)[:, None]
    d2 = np.einsum("ij,ij->i", P - c[b], P - c[b])
    r = np.sqrt(np.bincount(b, weights=d2, minlength=bins) / np.maximum(cnt, 1.0))
    have = np.flatnonzero(cnt > 0)
    if len(have) == 0:
        return np.zeros(bins)
    near = have[np.argmin(np.abs(np.arange(bins)[:, None] - have[None, :]), axis=1)]
    r = r[near]
    pad = np.concatenate([r[:1], r, r[-1:]])
    return np.median(np.stack([pad[:-2], pad[1:-1], pad[2:]]), axis=0)


def tendon_by_geometry(T: np.ndarray, u: np.ndarray, u_points: np.ndarray, P: np.ndarray, ratio: float,
                       bins: int = TENDON_BINS) -> tuple[np.ndarray, dict]:
    """Tendon/belly regions from the muscle's shape (``tetra --tendon auto``): the cross-section
    radius along the harmonic coordinate (`cross_section_radii` of the render vertices ``P`` (k,3)
    m with coordinates ``u_points`` (k,)); the belly is the run of bins around the thickest whose
    radius is at least ``ratio`` times the thickest's, and every bin outside it is tendon (so a
    tendon whose tip flares out, onto its bone, stays tendon). A tet of ``T`` (m,4) is tendon when
    the mean ``u`` (n,) of its nodes falls in a tendon bin.
    Returns (m,) int32 regions (1 tendon, 0 belly) and the figures: the radii (m) per bin, the
    belly radius and the u ranges of the two tendons."""
    r = cross_section_radii(u_points, P, bins)
    top = int(np.argmax(r))
    rb = float(r[top])
    thick = r >= ratio * rb
    lo = top
    while lo > 0 and thick[lo - 1]:
        lo -= 1
    hi = top + 1
    while hi < bins and thick[hi]:
        hi += 1
    tb = np.ones(bins, dtype=bool)
    tb[lo:hi] = False
    ut = np.clip((u[T].mean(axis=1) * bins).astype(np.int64), 0, bins - 1)
    info = {"ratio": float(ratio), "bins": int(bins), "belly_radius_m": rb, "radii_m": [float(x) for x in r],
            "origin_tendon_u": [0.0, lo / bins], "insertion_tendon_u": [hi / bins, 1.0]}
    return tb[ut].astype(np.int32), info
