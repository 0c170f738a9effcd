"""Sparse assembly: fixed CSR pattern, scatter map, reduced (fixed-DOF-eliminated) systems."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from meshgen import jittered_grid

from muscle_cli.fem import assembly as A
from muscle_cli.fem import kernels as K
from muscle_cli.fem import materials as M


def _grid(nc, size=0.01, seed=0, jitter=0.15, shuffle=True):
    """The shared jittered grid, numbering shuffled by default here (see meshgen)."""
    return jittered_grid(nc, size=size, seed=seed, jitter=jitter, shuffle=shuffle)


def _dense_assembly(T, H, n):
    K_ = np.zeros((3 * n, 3 * n))
    for e in range(len(T)):
        dofs = (3 * T[e][:, None] + np.arange(3)).ravel()
        K_[np.ix_(dofs, dofs)] += H[e]
    return K_


@pytest.fixture(scope="module")
def mesh():
    X, T = _grid(3, seed=1)
    Dmi, vol = M.rest_state(X, T)
    rng = np.random.default_rng(2)
    x = X @ (np.eye(3) + 0.25 * rng.standard_normal((3, 3))).T
    x += 0.0005 * rng.standard_normal(x.shape)
    m = len(T)
    fib = rng.standard_normal((m, 3))
    fib /= np.linalg.norm(fib, axis=1)[:, None]
    prm = M.element_params(m, "muscle", 5e4, 0.4)
    _, g, H = K.element_terms(x, T, Dmi, vol, K.MUSCLE, prm, fib, 0.5, True, False)
    return X, T, g, H


def test_full_assembly_matches_dense(mesh):
    X, T, g, H = mesh
    n = len(X)
    pat = A.build_pattern(T, n)
    assert pat.shape == (3 * n, 3 * n)
    data = A.fill(pat, H)
    Kmat = A.to_csr(pat, data)
    dense = _dense_assembly(T, H, n)
    assert np.abs(Kmat.toarray() - dense).max() <= 1e-12 * np.abs(dense).max()
    # symmetric bit for bit: K_ij and K_ji sum the same mirrored element values in one order
    assert (Kmat - Kmat.T).count_nonzero() == 0
    # the pattern has exactly the structural nonzeros of the dense assembly
    nodes = np.zeros((n, n), bool)
    for t in T:
        nodes[np.ix_(t, t)] = True
    assert pat.nnz == 9 * nodes.sum()
    # random (non-symmetric) element matrices land in the right places too
    R = np.random.default_rng(0).standard_normal(H.shape)
    assert np.allclose(A.to_csr(pat, A.fill(pat, R)).toarray(), _dense_assembly(T, R, n),
                       rtol=0, atol=1e-12)


def test_csr_is_canonical_and_wrapped_without_copy(mesh):
    X, T, g, H = mesh
    pat = A.build_pattern(T, len(X))
    data = A.fill(pat, H)
    Kmat = A.to_csr(pat, data)
    assert np.shares_memory(Kmat.data, data)
    assert np.shares_memory(Kmat.indices, pat.indices)
    assert np.shares_memory(Kmat.indptr, pat.indptr)
    ref = sp.csr_matrix(Kmat.toarray())
    ref.sum_duplicates()
    check = Kmat.copy()
    check.has_sorted_indices = False
    check.sort_indices()
    assert np.array_equal(check.indices, pat.indices)
    assert Kmat.nnz == pat.nnz
    # refilling in place updates the wrapped matrix
    A.fill(pat, 2.0 * H, out=data)
    assert np.allclose(Kmat.toarray(), 2.0 * _dense_assembly(T, H, len(X)))
    # diagonal indices
    assert np.array_equal(pat.indices[pat.diag], np.arange(pat.shape[0]))


def test_gradient_scatter(mesh):
    X, T, g, H = mesh
    n = len(X)
    pat = A.build_pattern(T, n)
    ref = np.zeros((n, 3))
    np.add.at(ref, T, g.reshape(-1, 4, 3))
    assert np.allclose(A.gradient(pat, g), ref.ravel(), rtol=0, atol=1e-14 * np.abs(g).max())


@pytest.mark.parametrize("as_mask", [False, True])
def test_reduced_system_equals_sliced_full(mesh, as_mask):
    X, T, g, H = mesh
    n = len(X)
    rng = np.random.default_rng(4)
    # whole nodes and single components, unsorted with a duplicate
    fixed = np.concatenate([(3 * rng.choice(n, 6, replace=False)[:, None]
                             + np.arange(3)).ravel(), rng.choice(3 * n, 5), [7, 7]])
    fixed_arg = fixed
    if as_mask:
        fixed_arg = np.zeros(3 * n, bool)
        fixed_arg[fixed] = True
    full = A.build_pattern(T, n)
    red = A.build_pattern(T, n, fixed_arg)
    free = np.setdiff1d(np.arange(3 * n), fixed)
    assert np.array_equal(red.free, free)
    assert red.shape == (free.size, free.size)
    assert np.all(red.full_to_reduced[fixed] == -1)
    assert np.array_equal(red.full_to_reduced[free], np.arange(free.size))
    K_full = A.to_csr(full, A.fill(full, H))
    K_red = A.to_csr(red, A.fill(red, H))
    assert np.array_equal(K_red.toarray(), K_full[free][:, free].toarray())
    assert (K_red - K_red.T).count_nonzero() == 0
    g_full = A.gradient(full, g)
    assert np.array_equal(A.gradient(red, g), g_full[free])
    assert np.array_equal(red.indices[red.diag], np.arange(red.shape[0]))
    # structure: exactly the sliced full pattern
    S_full = sp.csr_matrix((np.ones(full.nnz), full.indices, full.indptr), shape=full.shape)
    assert red.nnz == S_full[free][:, free].nnz
    # the reduced data gathered from the full fill: bitwise the reduced fill (the same element
    # contributions added in the same order)
    full_data = np.empty(full.nnz)
    A.fill_csr(full.scatter, H, full_data)
    red_data = np.empty(red.nnz)
    A.gather(full_data, A.reduced_entries(full, red), red_data)
    assert np.array_equal(red_data, A.fill(red, H))
    # blocks on some elements (a contact term's), repeated ones included: bitwise the plain
    # scatter of the gathered rows
    rows = np.array([3, 0, 3, len(T) - 1], dtype=np.int64)
    blocks = rng.normal(size=(len(rows), 12, 12))
    a, b = red_data.copy(), red_data.copy()
    A.add_csr_rows(red.scatter, rows, blocks, a)
    A.add_csr(np.ascontiguousarray(red.scatter[rows]), blocks, 1.0, b)
    assert np.array_equal(a, b) and not np.array_equal(a, red_data)


def test_add_csr_mass_and_isolated_node():
    X, T = _grid(1, shuffle=False)
    n = len(X) + 1  # one node that belongs to no tet still gets a diagonal block
    Dmi, vol = M.rest_state(X, T)
    pat = A.build_pattern(T, n, fixed_dofs=[0, 1, 2])
    Me = M.consistent_mass_elements(vol, 1000.0)
    data = np.zeros(pat.nnz)
    A.add_csr(pat.scatter, Me, 2.0, data)
    Mred = A.to_csr(pat, data).toarray()
    Mfull = 2.0 * _dense_assembly(T, Me, n)
    assert np.allclose(Mred, Mfull[3:, 3:], rtol=1e-14, atol=0)
    last = pat.full_to_reduced[3 * (n - 1):]
    assert np.all(last >= 0)
    assert np.all(data[pat.diag[last]] == 0.0)
    # lumped mass on the diagonal makes the isolated node's block regular
    data[pat.diag] += 1.0
    assert np.all(np.linalg.eigvalsh(A.to_csr(pat, data).toarray()) > 0)


def test_pattern_validation():
    X, T = _grid(1)
    with pytest.raises(ValueError, match="tets"):
        A.build_pattern(T[:, :3], len(X))
    with pytest.raises(ValueError, match="tets"):
        A.build_pattern(T, len(X) - 1)
    with pytest.raises(ValueError, match="fixed_dofs"):
        A.build_pattern(T, len(X), [3 * len(X)])
    with pytest.raises(ValueError, match="fixed_dofs"):
        A.build_pattern(T, len(X), np.zeros(5, bool))
    pat = A.build_pattern(T, len(X))
    with pytest.raises(ValueError, match="hess"):
        A.fill(pat, np.zeros((1, 12, 12)))


def test_newton_step_on_reduced_system():
    """Use as the solver will: fix the x = min face, pull the opposite face, one Newton step
    on the reduced PSD system decreases the energy (sanity of signs and reduction)."""
    X, T = _grid(2, seed=3, shuffle=False)
    n, m = len(X), len(T)
    Dmi, vol = M.rest_state(X, T)
    prm = M.element_params(m, "fixed_corotated", 1e5, 0.3)
    left = np.nonzero(X[:, 0] < X[:, 0].min() + 1e-3)[0]
    right = np.nonzero(X[:, 0] > X[:, 0].max() - 1e-3)[0]
    fixed = np.concatenate([(3 * left[:, None] + np.arange(3)).ravel(),
                            (3 * right[:, None] + np.arange(3)).ravel()])
    pat = A.build_pattern(T, n, fixed)
    x = X.copy()
    x[right, 0] += 0.003
    psi0, g, H = K.element_terms(x, T, Dmi, vol, K.FIXED_COROTATED, prm, None, None, True, True)
    Kr = A.to_csr(pat, A.fill(pat, H))
    gr = A.gradient(pat, g)
    import scipy.sparse.linalg as spla

    dx = spla.spsolve(Kr.tocsc(), -gr)
    x1 = x.ravel().copy()
    x1[pat.free] += dx
    psi1 = K.element_energy(x1.reshape(-1, 3), T, Dmi, vol, K.FIXED_COROTATED, prm)
    assert psi1.sum() < psi0.sum()
    assert np.all(x1.reshape(-1, 3)[right] == x[right])
