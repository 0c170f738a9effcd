"""Per-element FEM material kernels: numba on plain float64 arrays.

Linear tetrahedra (REFERENCES.md "Linear tetrahedra"): ``Dm = [X1-X0, X2-X0, X3-X0]``,
``F = Ds Dm^-1``, element energy ``vol * Psi(F)``, element gradient ``vol * P(F) : dF/dx`` and
element Hessian ``vol * (dF/dx)^T dP/dF (dF/dx)`` through the constant map ``dF/dx`` given by
``Dm^-1``. The 12 element DOFs are node-major: ``[x0, y0, z0, x1, ..., z3]``.

Materials (``mat_id``, one per call):

``STVK`` (0)
    St. Venant-Kirchhoff ``mu G:G + lam/2 tr(G)^2``, ``G = (F^T F - I)/2``, made invertible as in
    Irving, Teran & Fedkiw 2004: rotation-variant SVD (U, V proper rotations, the sign on the
    smallest singular value), singular values below the per-element threshold ``c`` (column
    ``CLAMP``) are clamped and the energy is continued *multilinearly* past ``c`` (linear in each
    clamped singular value; the mixed terms are the mixed partial derivatives at the clamp point),
    so the energy is C1 in the singular values and its gradient is the clamped stress.
``COROTATIONAL`` (1)
    Linear corotational (VEGA ``CorotationalLinearFEM``, Mueller & Gross 2004):
    ``Psi = mu |S - I|^2 + lam/2 tr(S - I)^2`` with ``F = R S`` (R = U V^T of the rotation-variant
    SVD, so ``S`` may have a negative eigenvalue for an inverted element). ``P = R (2 mu (S-I) +
    lam tr(S-I) I)``, whose element force is VEGA's warped force ``R K_e (R^T x - X)``; the Hessian
    here is the exact tangent (including dR/dx). ``CLAMP`` is ignored.
``FIXED_COROTATED`` (2)
    Stomakhin et al. 2012: ``mu |F - R|^2 + lam/2 (J - 1)^2``. ``CLAMP`` is ignored.
``NEO_HOOKEAN`` (3)
    ``mu/2 (I1 - 3) - mu log J + lam/2 (log J)^2`` written in (clamped) singular values,
    ``I1 = sum s_i^2``, ``log J = sum log s_i``, clamped and continued exactly like StVK. Needs
    ``CLAMP > 0`` (log of the clamp point).
``MUSCLE`` (4)
    Transversely isotropic (Teran et al. 2003, Blemker et al. 2005; REFERENCES.md): the fixed
    corotated matrix with the element's own ``MU``/``LAM`` (tendon elements get a stiffer E from
    the caller) plus a fibre term of ``lambda = |F a0|`` with
    ``dPsi/dlambda = sigma_max (f_pas(l) + alpha f_act(l)) / lambda_ofl``, ``l = lambda/lambda_ofl``,
    integrated in closed form: ``Psi_fibre = sigma_max (int_1^l f_pas + alpha int_1^l f_act)``
    (zero at the rest length ``l = 1``). Tendon elements (``TENDON`` = 1) have no active term.

Isotropic materials are evaluated through signed singular values ``s``: ``P = U diag(dPsi/ds) V^T``
and ``dP/dF`` from its eigensystem (Teran, Sifakis, Irving, Fedkiw 2005; Smith, de Goes, Kim 2019):
the 3x3 Hessian of ``Psi(s)`` acting on ``U diag(.) V^T`` plus, per pair (i, j), a "flip"
eigenvalue ``(psi_i - psi_j)/(s_i - s_j)`` on ``U (e_i e_j^T + e_j e_i^T) V^T / sqrt 2`` and a
"twist" eigenvalue ``(psi_i + psi_j)/(s_i + s_j)`` on ``U (e_i e_j^T - e_j e_i^T) V^T / sqrt 2``.
The divided differences are evaluated in closed form per material, so equal singular values are
exact. As a function of F the energies of the rotation-variant SVD (all but MUSCLE's fibre term)
have one inherent non-smooth set: an inverted element with two singular values of equal magnitude
and opposite sign (``s_i + s_j = 0``), where the rotation is ambiguous and the twist eigenvalue
diverges; it is guarded (``|s_i + s_j| >= 1e-12``) and the projection clamps it. The PSD projection clamps these eigenvalues at 0 (the exact nearest PSD ``dP/dF``, and
the element Hessian ``(dF/dx)^T dP/dF (dF/dx)`` is PSD iff ``dP/dF`` is, dF/dx having rank 9).

For the muscle, the fibre term adds ``psi''(lambda) (n a0^T)(n a0^T) + psi'(lambda)/lambda
(I - n n^T) (x) a0 a0^T``, ``n = F a0 / lambda`` (``psi' >= 0`` always). Projection (per-element
flag ``project``): ``PROJECT_NONE`` (0) none; ``PROJECT_CLAMP`` (1) leaves the combined 9x9
``dP/dF`` unchanged when it is PSD (Cholesky test, ~0.1 us) and otherwise projects the isotropic
part and the fibre term separately (negative ``psi''`` clamped to 0; PSD, but not the nearest
PSD matrix); ``PROJECT_EXACT`` (2) instead eigen-projects the combined 9x9 (Jacobi, ~10 us per
element that needs it). Both leave an already PSD Hessian unchanged; for the isotropic materials
the two modes coincide.

Parameter array ``params`` (m, NP) float64, NP = 9, columns (module constants):

- ``MU`` = 0: Lame mu of the isotropic part, Pa
- ``LAM`` = 1: Lame lambda of the isotropic part, Pa
- ``CLAMP`` = 2: singular-value clamp c (StVK, neo-Hookean only), dimensionless
- ``SIGMA_MAX`` = 3: maximum isometric fibre stress, Pa
- ``LAMBDA_OFL`` = 4: optimal fibre stretch lambda_ofl, dimensionless
- ``LAMBDA_STAR`` = 5: stretch lambda* where f_pas turns linear, dimensionless
- ``P1`` = 6, ``P2`` = 7: passive exponential scale and rate, dimensionless
- ``TENDON`` = 8: 1.0 for a tendon element (no active term), else 0.0

Columns 3..8 are read only by ``MUSCLE``. Build the array with
:func:`muscle_cli.fem.materials.element_params`, which also validates the values.

All kernels are ``@njit(cache=True, error_model="numpy")`` (a degenerate element yields inf/nan
instead of raising inside a parallel loop). Element loops run in chunks; with ``parallel=True``
the chunks are distributed with ``prange`` (each element writes only its own output rows).
"""

from __future__ import annotations

import math

import numpy as np
from numba import get_num_threads, njit, prange

# Material ids.
STVK = 0
COROTATIONAL = 1
FIXED_COROTATED = 2
NEO_HOOKEAN = 3
MUSCLE = 4
N_MATERIALS = 5

# Columns of the per-element parameter array.
MU = 0
LAM = 1
CLAMP = 2
SIGMA_MAX = 3
LAMBDA_OFL = 4
LAMBDA_STAR = 5
P1 = 6
P2 = 7
TENDON = 8
NP = 9

# Hessian projection modes (per-element flag ``project``).
PROJECT_NONE = 0
PROJECT_CLAMP = 1
PROJECT_EXACT = 2

# Guard for s_i + s_j -> 0 in the twist eigenvalue: that is the genuine singularity of dR/dF of
# the polar decomposition (two singular values of opposite sign and equal magnitude).
_DEN_EPS = 1e-12
# Below this relative gap, the divided difference across the clamp point uses the mean of the
# one-sided second derivatives instead of a difference quotient.
_TIE = 1e-9
_NO_CLAMP = -1.0e300
_INV_SQRT2 = 1.0 / math.sqrt(2.0)

# Pairs (i, j) with the third index k, in a fixed order.
_PI = (0, 0, 1)
_PJ = (1, 2, 2)
_PK = (2, 1, 0)

_JIT = dict(cache=True, error_model="numpy")


# ----------------------------------------------------------------------------------------------
# Rest data
# ----------------------------------------------------------------------------------------------
@njit(**_JIT)
def rest_data(X, tets):
    """Rest shape data of linear tets.

    Parameters
    ----------
    X : (n, 3) float64, m
        Rest node positions.
    tets : (m, 4) int64
        Node indices per tet.

    Returns
    -------
    Dm_inv : (m, 3, 3) float64, 1/m
        Inverse of ``Dm = [X1-X0, X2-X0, X3-X0]`` (columns); nan for a degenerate tet.
    vol : (m,) float64, m^3
        Signed rest volume ``det(Dm)/6`` (negative for an inverted tet; the caller checks).
    """
    m = tets.shape[0]
    Dm_inv = np.empty((m, 3, 3))
    vol = np.empty(m)
    D = np.empty((3, 3))
    for e in range(m):
        i0 = tets[e, 0]
        for a in range(3):
            ia = tets[e, a + 1]
            for r in range(3):
                D[r, a] = X[ia, r] - X[i0, r]
        c00 = D[1, 1] * D[2, 2] - D[1, 2] * D[2, 1]
        c01 = D[1, 2] * D[2, 0] - D[1, 0] * D[2, 2]
        c02 = D[1, 0] * D[2, 1] - D[1, 1] * D[2, 0]
        det = D[0, 0] * c00 + D[0, 1] * c01 + D[0, 2] * c02
        vol[e] = det / 6.0
        if det == 0.0:
            for r in range(3):
                for c in range(3):
                    Dm_inv[e, r, c] = np.nan
            continue
        inv = 1.0 / det
        Dm_inv[e, 0, 0] = c00 * inv
        Dm_inv[e, 1, 0] = c01 * inv
        Dm_inv[e, 2, 0] = c02 * inv
        Dm_inv[e, 0, 1] = (D[0, 2] * D[2, 1] - D[0, 1] * D[2, 2]) * inv
        Dm_inv[e, 1, 1] = (D[0, 0] * D[2, 2] - D[0, 2] * D[2, 0]) * inv
        Dm_inv[e, 2, 1] = (D[0, 1] * D[2, 0] - D[0, 0] * D[2, 1]) * inv
        Dm_inv[e, 0, 2] = (D[0, 1] * D[1, 2] - D[0, 2] * D[1, 1]) * inv
        Dm_inv[e, 1, 2] = (D[0, 2] * D[1, 0] - D[0, 0] * D[1, 2]) * inv
        Dm_inv[e, 2, 2] = (D[0, 0] * D[1, 1] - D[0, 1] * D[1, 0]) * inv
    return Dm_inv, vol


# ----------------------------------------------------------------------------------------------
# Small dense linear algebra
# ----------------------------------------------------------------------------------------------
@njit(**_JIT)
def _jacobi_eigh(A, V, n):
    """Cyclic Jacobi eigensolver for a symmetric (n, n) float64 ``A`` (overwritten: its diagonal
    holds the eigenvalues on return); ``V`` (n, n) receives the eigenvectors as columns."""
    for i in range(n):
        for j in range(n):
            V[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(60):
        off = 0.0
        dia = 0.0
        for p in range(n):
            dia += A[p, p] * A[p, p]
            for q in range(p + 1, n):
                off += A[p, q] * A[p, q]
        if off <= 1e-34 * dia or off < 1e-300:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = A[p, q]
                if apq == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0.0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp = A[k, p]
                    akq = A[k, q]
                    A[k, p] = c * akp - s * akq
                    A[k, q] = s * akp + c * akq
                for k in range(n):
                    apk = A[p, k]
                    aqk = A[q, k]
                    A[p, k] = c * apk - s * aqk
                    A[q, k] = s * apk + c * aqk
                A[p, q] = 0.0
                A[q, p] = 0.0
                for k in range(n):
                    vkp = V[k, p]
                    vkq = V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq


@njit(**_JIT)
def _swap_cols(V, C, a, b):
    t = C[a, a]
    C[a, a] = C[b, b]
    C[b, b] = t
    for r in range(3):
        t = V[r, a]
        V[r, a] = V[r, b]
        V[r, b] = t


@njit(**_JIT)
def _svd3(F, U, s, V, C):
    """Rotation-variant SVD ``F = U diag(s) V^T`` of a (3, 3) float64 matrix: U, V proper
    rotations, ``s[0] >= s[1] >= |s[2]|`` with the sign of det F carried by ``s[2]``.
    ``C`` (3, 3) is scratch. V from a Jacobi eigensolve of F^T F, U by Gram-Schmidt on F V."""
    for i in range(3):
        for j in range(i, 3):
            acc = F[0, i] * F[0, j] + F[1, i] * F[1, j] + F[2, i] * F[2, j]
            C[i, j] = acc
            C[j, i] = acc
    _jacobi_eigh(C, V, 3)
    if C[0, 0] < C[1, 1]:
        _swap_cols(V, C, 0, 1)
    if C[0, 0] < C[2, 2]:
        _swap_cols(V, C, 0, 2)
    if C[1, 1] < C[2, 2]:
        _swap_cols(V, C, 1, 2)
    detv = (V[0, 0] * (V[1, 1] * V[2, 2] - V[1, 2] * V[2, 1])
            - V[0, 1] * (V[1, 0] * V[2, 2] - V[1, 2] * V[2, 0])
            + V[0, 2] * (V[1, 0] * V[2, 1] - V[1, 1] * V[2, 0]))
    if detv < 0.0:
        for r in range(3):
            V[r, 2] = -V[r, 2]
    # b_j = F v_j
    b0x = F[0, 0] * V[0, 0] + F[0, 1] * V[1, 0] + F[0, 2] * V[2, 0]
    b0y = F[1, 0] * V[0, 0] + F[1, 1] * V[1, 0] + F[1, 2] * V[2, 0]
    b0z = F[2, 0] * V[0, 0] + F[2, 1] * V[1, 0] + F[2, 2] * V[2, 0]
    b1x = F[0, 0] * V[0, 1] + F[0, 1] * V[1, 1] + F[0, 2] * V[2, 1]
    b1y = F[1, 0] * V[0, 1] + F[1, 1] * V[1, 1] + F[1, 2] * V[2, 1]
    b1z = F[2, 0] * V[0, 1] + F[2, 1] * V[1, 1] + F[2, 2] * V[2, 1]
    b2x = F[0, 0] * V[0, 2] + F[0, 1] * V[1, 2] + F[0, 2] * V[2, 2]
    b2y = F[1, 0] * V[0, 2] + F[1, 1] * V[1, 2] + F[1, 2] * V[2, 2]
    b2z = F[2, 0] * V[0, 2] + F[2, 1] * V[1, 2] + F[2, 2] * V[2, 2]
    n0 = math.sqrt(b0x * b0x + b0y * b0y + b0z * b0z)
    if n0 > 1e-300:
        u0x = b0x / n0
        u0y = b0y / n0
        u0z = b0z / n0
    else:
        u0x = 1.0
        u0y = 0.0
        u0z = 0.0
    d = u0x * b1x + u0y * b1y + u0z * b1z
    wx = b1x - d * u0x
    wy = b1y - d * u0y
    wz = b1z - d * u0z
    n1 = math.sqrt(wx * wx + wy * wy + wz * wz)
    if not (n1 > 1e-13 * n0 and n1 > 1e-300):
        # rank <= 1: any unit vector orthogonal to u0 (the axis least aligned with u0)
        ax = abs(u0x)
        ay = abs(u0y)
        az = abs(u0z)
        if ax <= ay and ax <= az:
            wx = 1.0 - u0x * u0x
            wy = -u0x * u0y
            wz = -u0x * u0z
        elif ay <= az:
            wx = -u0y * u0x
            wy = 1.0 - u0y * u0y
            wz = -u0y * u0z
        else:
            wx = -u0z * u0x
            wy = -u0z * u0y
            wz = 1.0 - u0z * u0z
        n1 = math.sqrt(wx * wx + wy * wy + wz * wz)
    u1x = wx / n1
    u1y = wy / n1
    u1z = wz / n1
    u2x = u0y * u1z - u0z * u1y
    u2y = u0z * u1x - u0x * u1z
    u2z = u0x * u1y - u0y * u1x
    U[0, 0] = u0x
    U[1, 0] = u0y
    U[2, 0] = u0z
    U[0, 1] = u1x
    U[1, 1] = u1y
    U[2, 1] = u1z
    U[0, 2] = u2x
    U[1, 2] = u2y
    U[2, 2] = u2z
    s[0] = u0x * b0x + u0y * b0y + u0z * b0z
    s[1] = u1x * b1x + u1y * b1y + u1z * b1z
    s[2] = u2x * b2x + u2y * b2y + u2z * b2z


# ----------------------------------------------------------------------------------------------
# Isotropic energies in signed singular values
# ----------------------------------------------------------------------------------------------
@njit(**_JIT)
def _sum_base(mat, s, mu):
    """Separable parts of a 'sum type' energy Psi = sum a(s_k) + lam/2 (sum h(s_k))^2:
    returns (a, a', a'', h, h', h'') at s."""
    if mat == STVK:
        q = 0.5 * (s * s - 1.0)
        return mu * q * q, 2.0 * mu * q * s, mu * (3.0 * s * s - 1.0), q, s, 1.0
    elif mat == NEO_HOOKEAN:
        inv = 1.0 / s
        return (0.5 * mu * (s * s - 1.0) - mu * math.log(s), mu * (s - inv),
                mu * (1.0 + inv * inv), math.log(s), inv, -inv * inv)
    else:  # COROTATIONAL
        d = s - 1.0
        return mu * d * d, 2.0 * mu * d, 2.0 * mu, d, 1.0, 0.0


@njit(**_JIT)
def _sum_1d(mat, s, c, mu, lam, w, k):
    """Clamped 1-D functions into w[k, 0:6]. Below the clamp c the multilinear continuation of
    Psi equals a sum-type energy with a~(s) = a(c) + a'(c) d - lam/2 h'(c)^2 d^2 and
    h~(s) = h(c) + h'(c) d, d = s - c (exactly linear in s in total)."""
    if s < c:
        a, a1, a2, h, h1, h2 = _sum_base(mat, c, mu)
        d = s - c
        kk = lam * h1 * h1
        w[k, 0] = a + a1 * d - 0.5 * kk * d * d
        w[k, 1] = a1 - kk * d
        w[k, 2] = -kk
        w[k, 3] = h + h1 * d
        w[k, 4] = h1
        w[k, 5] = 0.0
    else:
        a, a1, a2, h, h1, h2 = _sum_base(mat, s, mu)
        w[k, 0] = a
        w[k, 1] = a1
        w[k, 2] = a2
        w[k, 3] = h
        w[k, 4] = h1
        w[k, 5] = h2


@njit(**_JIT)
def _guard(den):
    if abs(den) < _DEN_EPS:
        return _DEN_EPS if den >= 0.0 else -_DEN_EPS
    return den


@njit(**_JIT)
def _iso(mat, s, mu, lam, c, want_h, g, H, flip, twist, w):
    """Energy density of an isotropic material at signed singular values s (3,); fills
    g (3,) = dPsi/ds and, when want_h, H (3, 3) = d2Psi/ds2 and the pair eigenvalues
    flip (3,), twist (3,) for the pairs (0,1), (0,2), (1,2). mat is STVK, COROTATIONAL,
    FIXED_COROTATED or NEO_HOOKEAN (c used only by STVK and NEO_HOOKEAN)."""
    if mat == FIXED_COROTATED:
        s0 = s[0]
        s1 = s[1]
        s2 = s[2]
        J = s0 * s1 * s2
        Jm = J - 1.0
        J0 = s1 * s2
        J1 = s0 * s2
        J2 = s0 * s1
        psi = mu * ((s0 - 1.0) ** 2 + (s1 - 1.0) ** 2 + (s2 - 1.0) ** 2) + 0.5 * lam * Jm * Jm
        g[0] = 2.0 * mu * (s0 - 1.0) + lam * Jm * J0
        g[1] = 2.0 * mu * (s1 - 1.0) + lam * Jm * J1
        g[2] = 2.0 * mu * (s2 - 1.0) + lam * Jm * J2
        if want_h:
            H[0, 0] = 2.0 * mu + lam * J0 * J0
            H[1, 1] = 2.0 * mu + lam * J1 * J1
            H[2, 2] = 2.0 * mu + lam * J2 * J2
            H[0, 1] = lam * (J0 * J1 + Jm * s2)
            H[0, 2] = lam * (J0 * J2 + Jm * s1)
            H[1, 2] = lam * (J1 * J2 + Jm * s0)
            H[1, 0] = H[0, 1]
            H[2, 0] = H[0, 2]
            H[2, 1] = H[1, 2]
            for p in range(3):
                i = _PI[p]
                j = _PJ[p]
                k = _PK[p]
                flip[p] = 2.0 * mu - lam * Jm * s[k]
                twist[p] = 2.0 * mu - 4.0 * mu / _guard(s[i] + s[j]) + lam * Jm * s[k]
        return psi

    if mat != STVK and mat != NEO_HOOKEAN:
        c = _NO_CLAMP
    psi = 0.0
    Z = 0.0
    for k in range(3):
        _sum_1d(mat, s[k], c, mu, lam, w, k)
        psi += w[k, 0]
        Z += w[k, 3]
    psi += 0.5 * lam * Z * Z
    for k in range(3):
        g[k] = w[k, 1] + lam * Z * w[k, 4]
    if want_h:
        for k in range(3):
            H[k, k] = w[k, 2] + lam * w[k, 4] * w[k, 4] + lam * Z * w[k, 5]
        for p in range(3):
            i = _PI[p]
            j = _PJ[p]
            H[i, j] = lam * w[i, 4] * w[j, 4]
            H[j, i] = H[i, j]
            x = s[i]
            y = s[j]
            cx = x < c
            cy = y < c
            if not cx and not cy:
                if mat == STVK:
                    fa = mu * (x * x + x * y + y * y - 1.0)
                    fh = 1.0
                    ta = mu * (x * x - x * y + y * y - 1.0)
                    th = 1.0
                elif mat == NEO_HOOKEAN:
                    ixy = 1.0 / (x * y)
                    fa = mu * (1.0 + ixy)
                    fh = -ixy
                    ta = mu * (1.0 - ixy)
                    th = ixy
                else:  # COROTATIONAL
                    den = _guard(x + y)
                    fa = 2.0 * mu
                    fh = 0.0
                    ta = 2.0 * mu * (x + y - 2.0) / den
                    th = 2.0 / den
            else:
                if cx and cy:
                    fa = -lam * w[i, 4] * w[i, 4]
                    fh = 0.0
                else:
                    dd = x - y
                    if abs(dd) > _TIE * (1.0 + abs(x) + abs(y)):
                        fa = (w[i, 1] - w[j, 1]) / dd
                        fh = (w[i, 4] - w[j, 4]) / dd
                    else:
                        fa = 0.5 * (w[i, 2] + w[j, 2])
                        fh = 0.5 * (w[i, 5] + w[j, 5])
                den = _guard(x + y)
                ta = (w[i, 1] + w[j, 1]) / den
                th = (w[i, 4] + w[j, 4]) / den
            flip[p] = fa + lam * Z * fh
            twist[p] = ta + lam * Z * th
    return psi


# ----------------------------------------------------------------------------------------------
# Muscle fibre curves (REFERENCES.md "Transversely isotropic muscle"), l = lambda / lambda_ofl
# ----------------------------------------------------------------------------------------------
@njit(**_JIT)
def _g2(l):
    # antiderivative of 1 - 4 (1 - l)^2
    return l + (4.0 / 3.0) * (1.0 - l) ** 3


@njit(**_JIT)
def _fact_cum(l):
    """int_0^l f_act (f_act vanishes below 0.4)."""
    a06 = 3.0 * 0.2 ** 3
    a14 = a06 + _g2(1.4) - _g2(0.6)
    if l <= 0.4:
        return 0.0
    if l <= 0.6:
        return 3.0 * (l - 0.4) ** 3
    if l < 1.4:
        return a06 + _g2(l) - _g2(0.6)
    if l <= 1.6:
        return a14 + 3.0 * (l - 1.6) ** 3 + a06
    return a14 + a06


@njit(**_JIT)
def fibre_active(l):
    """Active force-length curve: returns (f_act(l), f_act'(l), int_1^l f_act) for the
    normalised fibre stretch l (float, dimensionless)."""
    if l < 0.4 or l > 1.6:
        f = 0.0
        df = 0.0
    elif l <= 0.6:
        f = 9.0 * (l - 0.4) ** 2
        df = 18.0 * (l - 0.4)
    elif l < 1.4:
        f = 1.0 - 4.0 * (1.0 - l) ** 2
        df = 8.0 * (1.0 - l)
    else:
        f = 9.0 * (l - 1.6) ** 2
        df = 18.0 * (l - 1.6)
    return f, df, _fact_cum(l) - _fact_cum(1.0)


@njit(**_JIT)
def fibre_passive(l, ls, p1, p2):
    """Passive curve: returns (f_pas(l), f_pas'(l), int_1^l f_pas) for the normalised stretch l,
    ls = lambda*/lambda_ofl (>= 1), P1 = p1, P2 = p2 (> 0)."""
    if l <= 1.0:
        return 0.0, 0.0, 0.0
    if l <= ls:
        ex = math.exp(p2 * (l - 1.0))
        return p1 * (ex - 1.0), p1 * p2 * ex, p1 * ((ex - 1.0) / p2 - (l - 1.0))
    exs = math.exp(p2 * (ls - 1.0))
    p3 = p1 * p2 * exs
    p4 = p1 * (exs - 1.0) - p3 * ls
    cum_s = p1 * ((exs - 1.0) / p2 - (ls - 1.0))
    return (p3 * l + p4, p3,
            cum_s + 0.5 * p3 * (l * l - ls * ls) + p4 * (l - ls))


@njit(**_JIT)
def _terms_to_9x9(lams, Qs, nt, M9):
    """M9 (9, 9) = sum_k lams[k] vec(Qs[k]) vec(Qs[k])^T (row-major vec)."""
    for a in range(9):
        for b in range(9):
            M9[a, b] = 0.0
    for k in range(nt):
        lk = lams[k]
        for a in range(9):
            qa = lk * Qs[k, a // 3, a % 3]
            for b in range(a, 9):
                M9[a, b] += qa * Qs[k, b // 3, b % 3]
    for a in range(9):
        for b in range(a + 1, 9):
            M9[b, a] = M9[a, b]


@njit(**_JIT)
def _is_psd9(M9, L):
    """Cholesky test of M9 + 1e-12 max|M9_ii| I (PSD up to round-off); L (9, 9) scratch."""
    shift = 0.0
    for a in range(9):
        shift = max(shift, abs(M9[a, a]))
    shift *= 1e-12
    if shift == 0.0:
        return True
    for j in range(9):
        acc = M9[j, j] + shift
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if not acc > 0.0:
            return False
        ljj = math.sqrt(acc)
        L[j, j] = ljj
        for i in range(j + 1, 9):
            t = M9[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / ljj
    return True


# ----------------------------------------------------------------------------------------------
# One material point
# ----------------------------------------------------------------------------------------------
@njit(**_JIT)
def _material(mat, F, prm, a0, act, want_h, proj, P, lams, Qs,
              U, V, C, s, g, H, E3, flip, twist, w, M9, V9):
    """Energy density (returned), first Piola-Kirchhoff stress P (3, 3) and, when want_h, the
    eigensystem of dP/dF as ``nt`` terms lams[k] * vec(Qs[k]) vec(Qs[k])^T (nt returned).
    Terms are orthonormal except for the unprojected muscle (iso 9 + fibre 3 terms)."""
    mu = prm[MU]
    lam = prm[LAM]
    _svd3(F, U, s, V, C)
    iso_mat = FIXED_COROTATED if mat == MUSCLE else mat
    psi = _iso(iso_mat, s, mu, lam, prm[CLAMP], want_h, g, H, flip, twist, w)
    for i in range(3):
        for j in range(3):
            P[i, j] = U[i, 0] * g[0] * V[j, 0] + U[i, 1] * g[1] * V[j, 1] + U[i, 2] * g[2] * V[j, 2]
    nt = 0
    if want_h:
        for i in range(3):
            for j in range(3):
                C[i, j] = H[i, j]
        _jacobi_eigh(C, E3, 3)
        for k in range(3):
            lams[k] = C[k, k]
            for i in range(3):
                for j in range(3):
                    Qs[k, i, j] = (U[i, 0] * E3[0, k] * V[j, 0] + U[i, 1] * E3[1, k] * V[j, 1]
                                   + U[i, 2] * E3[2, k] * V[j, 2])
        for p in range(3):
            a = _PI[p]
            b = _PJ[p]
            lams[3 + 2 * p] = flip[p]
            lams[4 + 2 * p] = twist[p]
            for i in range(3):
                for j in range(3):
                    t1 = U[i, a] * V[j, b] * _INV_SQRT2
                    t2 = U[i, b] * V[j, a] * _INV_SQRT2
                    Qs[3 + 2 * p, i, j] = t1 + t2
                    Qs[4 + 2 * p, i, j] = t1 - t2
        nt = 9

    if mat == MUSCLE:
        fx = F[0, 0] * a0[0] + F[0, 1] * a0[1] + F[0, 2] * a0[2]
        fy = F[1, 0] * a0[0] + F[1, 1] * a0[1] + F[1, 2] * a0[2]
        fz = F[2, 0] * a0[0] + F[2, 1] * a0[1] + F[2, 2] * a0[2]
        lf = math.sqrt(fx * fx + fy * fy + fz * fz)
        lofl = prm[LAMBDA_OFL]
        smax = prm[SIGMA_MAX]
        alpha = 0.0 if prm[TENDON] > 0.5 else act
        l = lf / lofl
        fa, dfa, ia = fibre_active(l)
        fp, dfp, ip = fibre_passive(l, prm[LAMBDA_STAR] / lofl, prm[P1], prm[P2])
        psi += smax * (ip + alpha * ia)
        d1 = smax * (fp + alpha * fa) / lofl
        d2 = smax * (dfp + alpha * dfa) / (lofl * lofl)
        if lf > 0.0 and (d1 != 0.0 or d2 != 0.0):
            nx = fx / lf
            ny = fy / lf
            nz = fz / lf
            for j in range(3):
                P[0, j] += d1 * nx * a0[j]
                P[1, j] += d1 * ny * a0[j]
                P[2, j] += d1 * nz * a0[j]
            if want_h:
                # m1, m2: orthonormal complement of n
                ax = abs(nx)
                ay = abs(ny)
                az = abs(nz)
                if ax <= ay and ax <= az:
                    mx = 1.0 - nx * nx
                    my = -nx * ny
                    mz = -nx * nz
                elif ay <= az:
                    mx = -ny * nx
                    my = 1.0 - ny * ny
                    mz = -ny * nz
                else:
                    mx = -nz * nx
                    my = -nz * ny
                    mz = 1.0 - nz * nz
                mn = math.sqrt(mx * mx + my * my + mz * mz)
                mx /= mn
                my /= mn
                mz /= mn
                kx = ny * mz - nz * my
                ky = nz * mx - nx * mz
                kz = nx * my - ny * mx
                lams[9] = d2
                lams[10] = d1 / lf
                lams[11] = d1 / lf
                for j in range(3):
                    Qs[9, 0, j] = nx * a0[j]
                    Qs[9, 1, j] = ny * a0[j]
                    Qs[9, 2, j] = nz * a0[j]
                    Qs[10, 0, j] = mx * a0[j]
                    Qs[10, 1, j] = my * a0[j]
                    Qs[10, 2, j] = mz * a0[j]
                    Qs[11, 0, j] = kx * a0[j]
                    Qs[11, 1, j] = ky * a0[j]
                    Qs[11, 2, j] = kz * a0[j]
                nt = 12

    if want_h and proj != PROJECT_NONE:
        neg = False
        for k in range(nt):
            if lams[k] < 0.0:
                neg = True
        if neg and nt > 9:
            # muscle: the terms are not orthogonal; is their sum PSD anyway?
            _terms_to_9x9(lams, Qs, nt, M9)
            if _is_psd9(M9, V9):
                neg = False
            elif proj == PROJECT_EXACT:
                _jacobi_eigh(M9, V9, 9)
                for k in range(9):
                    lk = M9[k, k]
                    lams[k] = lk if lk > 0.0 else 0.0
                    for a in range(9):
                        Qs[k, a // 3, a % 3] = V9[a, k]
                nt = 9
                neg = False
        if neg:
            # isotropic: exact projection (orthonormal eigensystem); muscle PROJECT_CLAMP: the
            # isotropic part and the fibre term projected separately (psi'' clamped at 0).
            for k in range(nt):
                if lams[k] < 0.0:
                    lams[k] = 0.0
    return psi, nt


# ----------------------------------------------------------------------------------------------
# Batch kernels
# ----------------------------------------------------------------------------------------------
@njit(**_JIT)
def _material_points_range(lo, hi, F, mat, params, fibre, act, want_h, project, psi, P, dPdF):
    Pe = np.empty((3, 3))
    lams = np.empty(12)
    Qs = np.empty((12, 3, 3))
    U = np.empty((3, 3))
    V = np.empty((3, 3))
    C = np.empty((3, 3))
    s = np.empty(3)
    g = np.empty(3)
    H = np.empty((3, 3))
    E3 = np.empty((3, 3))
    flip = np.empty(3)
    twist = np.empty(3)
    w = np.empty((3, 6))
    M9 = np.empty((9, 9))
    V9 = np.empty((9, 9))
    Fe = np.empty((3, 3))
    for e in range(lo, hi):
        for i in range(3):
            for j in range(3):
                Fe[i, j] = F[e, i, j]
        val, nt = _material(mat, Fe, params[e], fibre[e], act[e], want_h, project[e],
                            Pe, lams, Qs, U, V, C, s, g, H, E3, flip, twist, w, M9, V9)
        psi[e] = val
        for i in range(3):
            for j in range(3):
                P[e, i, j] = Pe[i, j]
        if want_h:
            _terms_to_9x9(lams, Qs, nt, M9)
            for a in range(9):
                for b in range(9):
                    dPdF[e, a, b] = M9[a, b]


@njit(**_JIT)
def _elements_range(lo, hi, mode, x, tets, Dm_inv, vol, mat, params, fibre, act, project,
                    psi_out, grad_out, hess_out):
    """Elements lo..hi-1. mode 0: energy, 1: + gradient, 2: + Hessian."""
    want_h = mode == 2
    Pe = np.empty((3, 3))
    lams = np.empty(12)
    Qs = np.empty((12, 3, 3))
    U = np.empty((3, 3))
    V = np.empty((3, 3))
    C = np.empty((3, 3))
    s = np.empty(3)
    g = np.empty(3)
    H = np.empty((3, 3))
    E3 = np.empty((3, 3))
    flip = np.empty(3)
    twist = np.empty(3)
    w = np.empty((3, 6))
    M9 = np.empty((9, 9))
    V9 = np.empty((9, 9))
    Fe = np.empty((3, 3))
    Ds = np.empty((3, 3))
    gv = np.empty(12)
    for e in range(lo, hi):
        i0 = tets[e, 0]
        for a in range(3):
            ia = tets[e, a + 1]
            for r in range(3):
                Ds[r, a] = x[ia, r] - x[i0, r]
        for i in range(3):
            for j in range(3):
                Fe[i, j] = (Ds[i, 0] * Dm_inv[e, 0, j] + Ds[i, 1] * Dm_inv[e, 1, j]
                            + Ds[i, 2] * Dm_inv[e, 2, j])
        val, nt = _material(mat, Fe, params[e], fibre[e], act[e], want_h, project[e],
                            Pe, lams, Qs, U, V, C, s, g, H, E3, flip, twist, w, M9, V9)
        v = vol[e]
        psi_out[e] = v * val
        if mode == 0:
            continue
        # gradient: columns of v * P Dm^-T are the gradients of nodes 1..3
        for r in range(3):
            acc = 0.0
            for a in range(3):
                t = v * (Pe[r, 0] * Dm_inv[e, a, 0] + Pe[r, 1] * Dm_inv[e, a, 1]
                         + Pe[r, 2] * Dm_inv[e, a, 2])
                grad_out[e, 3 * (a + 1) + r] = t
                acc += t
            grad_out[e, r] = -acc
        if not want_h:
            continue
        for i in range(12):
            for j in range(i, 12):
                hess_out[e, i, j] = 0.0
        for k in range(nt):
            lk = v * lams[k]
            if lk == 0.0:
                continue
            for r in range(3):
                acc = 0.0
                for a in range(3):
                    t = (Qs[k, r, 0] * Dm_inv[e, a, 0] + Qs[k, r, 1] * Dm_inv[e, a, 1]
                         + Qs[k, r, 2] * Dm_inv[e, a, 2])
                    gv[3 * (a + 1) + r] = t
                    acc += t
                gv[r] = -acc
            for i in range(12):
                gi = lk * gv[i]
                for j in range(i, 12):
                    hess_out[e, i, j] += gi * gv[j]
        for i in range(12):
            for j in range(i + 1, 12):
                hess_out[e, j, i] = hess_out[e, i, j]


@njit(cache=True, error_model="numpy", parallel=True)
def _elements_parallel(nchunks, mode, x, tets, Dm_inv, vol, mat, params, fibre, act, project,
                       psi_out, grad_out, hess_out):
    m = tets.shape[0]
    for c in prange(nchunks):
        lo = (c * m) // nchunks
        hi = ((c + 1) * m) // nchunks
        _elements_range(lo, hi, mode, x, tets, Dm_inv, vol, mat, params, fibre, act, project,
                        psi_out, grad_out, hess_out)


@njit(**_JIT)
def _elements_serial(mode, x, tets, Dm_inv, vol, mat, params, fibre, act, project,
                     psi_out, grad_out, hess_out):
    _elements_range(0, tets.shape[0], mode, x, tets, Dm_inv, vol, mat, params, fibre, act,
                    project, psi_out, grad_out, hess_out)


# ----------------------------------------------------------------------------------------------
# Python entry points (argument checks + dispatch)
# ----------------------------------------------------------------------------------------------
def _f8(a, shape, name):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    return a


def _per_element(m, fibre, activation, project):
    if fibre is None:
        fibre = np.zeros((m, 3))
    fibre = _f8(fibre, (m, 3), "fibre")
    if activation is None:
        activation = np.zeros(m)
    elif np.ndim(activation) == 0:
        activation = np.full(m, float(activation))
    activation = _f8(activation, (m,), "activation")
    if np.ndim(project) == 0:
        project = np.full(m, int(project), dtype=np.uint8)
    else:
        project = np.ascontiguousarray(project, dtype=np.uint8)
        if project.shape != (m,):
            raise ValueError(f"project: expected shape {(m,)}, got {project.shape}")
    if project.size and project.max() > PROJECT_EXACT:
        raise ValueError("project: values must be 0 (none), 1 (clamp) or 2 (exact)")
    return fibre, activation, project


def _check_out(a, shape, name):
    if (not isinstance(a, np.ndarray) or a.dtype != np.float64 or a.shape != shape
            or not a.flags.c_contiguous or not a.flags.writeable):
        raise ValueError(f"out: {name} must be a writeable C-contiguous float64 array of shape "
                         f"{shape}")
    return a


def _check_mat(mat_id):
    mat_id = int(mat_id)
    if not 0 <= mat_id < N_MATERIALS:
        raise ValueError(f"mat_id: expected 0..{N_MATERIALS - 1}, got {mat_id}")
    return mat_id


def _nchunks(m):
    # A few chunks per thread balances the load (inverted/clamped or projected-muscle elements
    # cost more) without per-chunk scratch allocation showing up.
    return max(1, min(m, 8 * get_num_threads()))


def element_terms(x, tets, Dm_inv, vol, mat_id, params, fibre=None, activation=None,
                  want_hessian=True, project=False, parallel=True, out=None):
    """Energy, gradient and (optionally PSD-projected) Hessian of every element.

    Parameters
    ----------
    x : (n, 3) float64, m
        Current node positions.
    tets : (m, 4) int64
        Node indices per tet.
    Dm_inv : (m, 3, 3) float64, 1/m
        From :func:`rest_data`.
    vol : (m,) float64, m^3
        Positive rest volumes.
    mat_id : int
        One of STVK, COROTATIONAL, FIXED_COROTATED, NEO_HOOKEAN, MUSCLE.
    params : (m, NP) float64
        Per-element parameters (column layout in the module docstring).
    fibre : (m, 3) float64, unit vectors, optional
        Rest fibre direction per element (MUSCLE only; zeros otherwise).
    activation : (m,) float64 in [0, 1] or a scalar, optional
        Muscle activation per element (default 0).
    want_hessian : bool
        Also compute the element Hessians.
    project : bool, int or (m,) uint8
        PSD projection of the Hessian per element: 0/False none, 1/True ``PROJECT_CLAMP``,
        2 ``PROJECT_EXACT`` (differs from 1 only for MUSCLE; see the module docstring).
    parallel : bool
        Distribute element chunks over the numba threads.
    out : tuple (psi, grad, hess) of preallocated arrays, optional
        Shapes (m,), (m, 12), (m, 12, 12) float64 C-contiguous (hess may be None when
        want_hessian is False); reused to avoid allocating per Newton iteration.

    Returns
    -------
    psi : (m,) float64, J
        Element energies ``vol * Psi``.
    grad : (m, 12) float64, N
        ``d(vol Psi)/dx_e`` (node-major), the negative of the elastic nodal forces.
    hess : (m, 12, 12) float64, N/m, or None when want_hessian is False.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    tets = np.ascontiguousarray(tets, dtype=np.int64)
    m = tets.shape[0]
    mat_id = _check_mat(mat_id)
    Dm_inv = _f8(Dm_inv, (m, 3, 3), "Dm_inv")
    vol = _f8(vol, (m,), "vol")
    params = _f8(params, (m, NP), "params")
    fibre, activation, project = _per_element(m, fibre, activation, project)
    if out is None:
        psi = np.empty(m)
        grad = np.empty((m, 12))
        hess = np.empty((m, 12, 12)) if want_hessian else None
    else:
        psi, grad, hess = out
        psi = _check_out(psi, (m,), "psi")
        grad = _check_out(grad, (m, 12), "grad")
        if want_hessian:
            hess = _check_out(hess, (m, 12, 12), "hess")
    hess_arg = hess if want_hessian else np.empty((0, 12, 12))
    mode = 2 if want_hessian else 1
    if parallel and m > 1:
        _elements_parallel(_nchunks(m), mode, x, tets, Dm_inv, vol, mat_id, params, fibre,
                           activation, project, psi, grad, hess_arg)
    else:
        _elements_serial(mode, x, tets, Dm_inv, vol, mat_id, params, fibre, activation,
                         project, psi, grad, hess_arg)
    return psi, grad, (hess if want_hessian else None)


def element_energy(x, tets, Dm_inv, vol, mat_id, params, fibre=None, activation=None,
                   parallel=True, out=None):
    """Energy-only path (for the line search): element energies ``vol * Psi`` (m,) float64 in J.

    Arguments as in :func:`element_terms`; ``out`` an optional (m,) float64 array. Skips the
    gradient scatter and the Hessian but shares the SVD with :func:`element_terms`, so its values
    are bitwise identical to ``element_terms(...)[0]`` and a line search may mix the two; the SVD
    dominates, so it is only ~2x faster than the Hessian path and about as fast as the gradient
    path."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    tets = np.ascontiguousarray(tets, dtype=np.int64)
    m = tets.shape[0]
    mat_id = _check_mat(mat_id)
    Dm_inv = _f8(Dm_inv, (m, 3, 3), "Dm_inv")
    vol = _f8(vol, (m,), "vol")
    params = _f8(params, (m, NP), "params")
    fibre, activation, project = _per_element(m, fibre, activation, False)
    psi = np.empty(m) if out is None else _check_out(out, (m,), "psi")
    g0 = np.empty((0, 12))
    h0 = np.empty((0, 12, 12))
    if parallel and m > 1:
        _elements_parallel(_nchunks(m), 0, x, tets, Dm_inv, vol, mat_id, params, fibre,
                           activation, project, psi, g0, h0)
    else:
        _elements_serial(0, x, tets, Dm_inv, vol, mat_id, params, fibre, activation, project,
                         psi, g0, h0)
    return psi


def material_point(F, mat_id, params, fibre=None, activation=None, want_hessian=True,
                   project=False):
    """Material response at given deformation gradients (tests, stress output, tools).

    Parameters
    ----------
    F : (k, 3, 3) float64
        Deformation gradients.
    mat_id : int
    params : (k, NP) float64
    fibre : (k, 3) float64 unit vectors, optional (MUSCLE)
    activation : (k,) float64 or scalar, optional
    want_hessian, project : as in :func:`element_terms`.

    Returns
    -------
    psi : (k,) float64, Pa (energy density)
    P : (k, 3, 3) float64, Pa (first Piola-Kirchhoff stress)
    dPdF : (k, 9, 9) float64, Pa, or None; row-major vec, ``dPdF[e, 3i+j, 3k+l] =
        dP_ij/dF_kl``.
    """
    F = np.ascontiguousarray(F, dtype=np.float64)
    if F.ndim != 3 or F.shape[1:] != (3, 3):
        raise ValueError(f"F: expected shape (k, 3, 3), got {F.shape}")
    k = F.shape[0]
    mat_id = _check_mat(mat_id)
    params = _f8(params, (k, NP), "params")
    fibre, activation, project = _per_element(k, fibre, activation, project)
    psi = np.empty(k)
    P = np.empty((k, 3, 3))
    dPdF = np.empty((k, 9, 9)) if want_hessian else np.empty((0, 9, 9))
    _material_points_range(0, k, F, mat_id, params, fibre, activation, bool(want_hessian),
                           project, psi, P, dPdF)
    return psi, P, (dPdF if want_hessian else None)
