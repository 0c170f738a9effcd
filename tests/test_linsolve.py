"""The sparse SPD solvers on a fixed pattern (`muscle_cli.fem.linsolve`): every method solves
the same systems, values change between calls on one pattern, a non-SPD matrix gives nan."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from meshgen import box_tets

from muscle_cli.fem import assembly as A
from muscle_cli.fem.linsolve import LinearSolver, available


def _spd_systems(k=3, seed=0):
    """A tet mesh's pattern with 3 DOFs of node 0 eliminated, and k SPD matrices on it
    (random element Gram matrices plus a diagonal shift), with right-hand sides."""
    X, T = box_tets(3, 2, 2, size=(0.3, 0.2, 0.2))
    pat = A.build_pattern(T, len(X), np.arange(3))
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(k):
        G = rng.normal(size=(len(T), 12, 12))
        He = np.einsum("eij,ekj->eik", G, G)                 # element blocks, PSD
        data = A.fill(pat, He)
        data[pat.diag] += 0.5
        out.append((data, rng.normal(size=pat.shape[0])))
    return pat, out


@pytest.mark.parametrize("method", available())
def test_solvers_solve_changing_values_on_one_pattern(method):
    pat, systems = _spd_systems()
    ls = LinearSolver(method, pat.indptr, pat.indices, pat.shape[0])
    for data, b in systems:
        M = sp.csr_matrix((data, pat.indices, pat.indptr), shape=pat.shape)
        x = ls.solve(data, b)
        ref = np.linalg.solve(M.toarray(), b)
        # direct solvers: backward stable, cond ~1e3 here, so ~1e-12 relative; CG stops at its
        # 1e-10 relative residual, ~1e-7 in the solution at this conditioning
        tol = 1e-6 if method == "cg" else 1e-11
        assert np.max(np.abs(x - ref)) <= tol * np.max(np.abs(ref)), method
        assert np.array_equal(ls.solve(data, b), x)           # the same call gives the same bits
        if method == "pardiso":   # PARDISO's defaults refine twice; we ask for none (linsolve)
            assert ls._pardiso.iparm[7] == 0 and ls._pardiso.iparm[6] == 0
            # the ordering kept is the one analysed last and reported, with its factor size
            assert ls.last_info["ordering"] == {0: "minimum degree", 2: "metis"}[int(ls._pardiso.iparm[1])]
            assert ls.last_info["factor_nonzeros"] == int(ls._pardiso.iparm[17]) > 0


@pytest.mark.parametrize("method", [m for m in available() if m != "cg"])
def test_indefinite_matrix_gives_nan_not_garbage(method):
    pat, systems = _spd_systems(k=1)
    data, b = systems[0]
    bad = data.copy()
    bad[pat.diag[5]] = -1e6                                  # a negative pivot: not SPD
    ls = LinearSolver(method, pat.indptr, pat.indices, pat.shape[0])
    x = ls.solve(bad, b)
    if method == "pardiso":   # SPD mode refuses it
        assert np.all(np.isnan(x)) and "error" in ls.last_info
        # and the solver still works for the next (SPD) matrix on the pattern
        ok = ls.solve(data, b)
        M = sp.csr_matrix((data, pat.indices, pat.indptr), shape=pat.shape)
        # residual of a backward-stable solve: ~eps |M| |x| ~ 1e-13 |b| at cond ~1e3; 1e-10 is slack
        assert np.allclose(M @ ok, b, rtol=0, atol=1e-10 * np.abs(b).max())
    else:                     # LU solves indefinite systems: the answer is still the solution
        M = sp.csr_matrix((bad, pat.indices, pat.indptr), shape=pat.shape)
        # the -1e6 pivot makes |M| ~1e6: eps |M| |x| is ~1e-10 |b|, so 1e-8 leaves 100x room
        assert np.allclose(M @ x, b, rtol=0, atol=1e-8 * np.abs(b).max())
