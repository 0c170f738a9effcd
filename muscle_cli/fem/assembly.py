"""Fixed CSR sparsity pattern of the 3n x 3n FEM system and numba scatter of element terms.

Built once per mesh (and per set of fixed DOFs) by :func:`build_pattern`: the CSR structure of
all 12x12 element blocks (every node also gets its own 3x3 diagonal block, so a node in no tet
still has a diagonal for its mass) and a scatter map ``(m, 12, 12) int64`` from element-Hessian
entries to CSR data indices. Hard-constrained (fixed) DOFs are eliminated in the pattern itself:
their rows and columns are absent, the scatter map holds -1 for every entry touching them, and
the Newton system is filled directly in reduced form each iteration (no scipy slicing).

The CSR rows are sorted and duplicate-free (canonical); ``indptr``/``indices`` are int32 when
they fit (scipy keeps int32 index arrays as they are, int64 ones that fit in int32 it would copy
and downcast), so ``scipy.sparse.csr_matrix((data, indices, indptr), shape)`` wraps the arrays
without copying (see :func:`to_csr`).

DOF numbering: node ``i`` owns DOFs ``3i, 3i+1, 3i+2`` (x, y, z); element DOFs are node-major
like the kernels' (m, 12) gradients.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class Pattern(NamedTuple):
    """CSR structure of the (reduced) system plus the maps that fill it.

    indptr : (n_dof + 1,) int32/int64
    indices : (nnz,) int32/int64, column (reduced) DOF per entry, sorted within each row
    shape : (n_dof, n_dof) with n_dof the number of free DOFs
    scatter : (m, 12, 12) int64, CSR data index of element entry (i, j), or -1 (fixed DOF)
    dof_map : (m, 12) int64, (reduced) DOF of element DOF i, or -1 (fixed)
    diag : (n_dof,) int64, CSR data index of each diagonal entry
    free : (n_dof,) int64, full DOF id of each reduced DOF (``x.ravel()[free]``)
    full_to_reduced : (3 n_nodes,) int64, reduced DOF of each full DOF, or -1 (fixed)
    n_nodes : int
    """

    indptr: np.ndarray
    indices: np.ndarray
    shape: tuple
    scatter: np.ndarray
    dof_map: np.ndarray
    diag: np.ndarray
    free: np.ndarray
    full_to_reduced: np.ndarray
    n_nodes: int

    @property
    def nnz(self):
        return int(self.indices.shape[0])


@njit(cache=True)
def _expand_rows(nptr, ncols, keep_dof, indptr, indices, entry_map):
    """Expand the node-level CSR (nptr, ncols) to DOF level, dropping DOFs with keep_dof < 0.
    keep_dof (3n,) int64 = reduced DOF id or -1. Fills indptr (nd+1,), indices (nnz,) and
    entry_map (9 * nnz_nodes,): for the full DOF-level entry (node row i, comp c, position p in
    the node row, comp d) at 9*nptr[i] + 3*c*deg_i + 3*(p - nptr[i]) + d, its reduced data
    index or -1."""
    n = nptr.shape[0] - 1
    k = 0
    r = 0
    indptr[0] = 0
    for i in range(n):
        lo = nptr[i]
        hi = nptr[i + 1]
        deg = hi - lo
        for c in range(3):
            row = keep_dof[3 * i + c]
            base = 9 * lo + 3 * c * deg
            for p in range(lo, hi):
                j = ncols[p]
                for d in range(3):
                    full = base + 3 * (p - lo) + d
                    col = keep_dof[3 * j + d]
                    if row >= 0 and col >= 0:
                        indices[k] = col
                        entry_map[full] = k
                        k += 1
                    else:
                        entry_map[full] = -1
            if row >= 0:
                r += 1
                indptr[r] = k
    return k


@njit(cache=True)
def _scatter_map(tets, pos, nptr, entry_map, red, scatter, dof_map):
    """scatter[e, 3A+c, 3B+d] = entry_map[full entry of (node A, comp c) x (node B, comp d)],
    dof_map[e, 3A+c] = red[3 tets[e, A] + c]. pos (m, 4, 4) = node-pair index of (A, B)."""
    m = tets.shape[0]
    for e in range(m):
        for A in range(4):
            i = tets[e, A]
            lo = nptr[i]
            deg = nptr[i + 1] - lo
            for c in range(3):
                dof_map[e, 3 * A + c] = red[3 * i + c]
                row_base = 9 * lo + 3 * c * deg
                for B in range(4):
                    base = row_base + 3 * (pos[e, A, B] - lo)
                    for d in range(3):
                        scatter[e, 3 * A + c, 3 * B + d] = entry_map[base + d]


def _fixed_mask(fixed_dofs, n_dof_full):
    mask = np.zeros(n_dof_full, dtype=bool)
    if fixed_dofs is None:
        return mask
    f = np.asarray(fixed_dofs)
    if f.dtype == bool:
        if f.shape != (n_dof_full,):
            raise ValueError(f"fixed_dofs: boolean mask must have shape ({n_dof_full},), "
                             f"got {f.shape}")
        return f.copy()
    f = f.astype(np.int64).ravel()
    if f.size and (f.min() < 0 or f.max() >= n_dof_full):
        raise ValueError(f"fixed_dofs: DOF indices must be in [0, {n_dof_full})")
    mask[f] = True
    return mask


def build_pattern(tets, n_nodes, fixed_dofs=None):
    """CSR pattern + scatter map of the 3n x 3n system of a tet mesh, fixed DOFs eliminated.

    Parameters
    ----------
    tets : (m, 4) int64
        Node indices in [0, n_nodes).
    n_nodes : int
    fixed_dofs : (k,) int DOF indices (3*node + axis), or (3 n_nodes,) bool mask, optional
        Hard-constrained DOFs to leave out of the system.

    Returns
    -------
    Pattern
    """
    tets = np.ascontiguousarray(tets, dtype=np.int64)
    n = int(n_nodes)
    if tets.ndim != 2 or tets.shape[1] != 4:
        raise ValueError(f"tets: expected shape (m, 4), got {tets.shape}")
    if tets.size and (tets.min() < 0 or tets.max() >= n):
        raise ValueError(f"tets: node indices must be in [0, {n})")
    m = tets.shape[0]
    fixed = _fixed_mask(fixed_dofs, 3 * n)
    red = np.full(3 * n, -1, dtype=np.int64)
    free = np.nonzero(~fixed)[0].astype(np.int64)
    red[free] = np.arange(free.size, dtype=np.int64)

    # node-level pattern: every (a, b) node pair of every tet, plus all self pairs
    rows = np.repeat(tets, 4, axis=1).ravel()
    cols = np.tile(tets, (1, 4)).ravel()
    keys = rows * n + cols
    allkeys = np.unique(np.concatenate([keys, np.arange(n, dtype=np.int64) * (n + 1)]))
    nrow = allkeys // n
    ncol = np.ascontiguousarray(allkeys % n)
    nptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(nrow, minlength=n), out=nptr[1:])
    pos = np.searchsorted(allkeys, keys).reshape(m, 4, 4)  # node-pair index of (A, B)

    # DOF level (reduced)
    nnz_full = 9 * allkeys.size
    nd = free.size
    idx_dtype = np.int32 if max(nnz_full, nd) < 2**31 - 1 else np.int64
    indptr = np.empty(nd + 1, dtype=idx_dtype)
    indices = np.empty(nnz_full, dtype=idx_dtype)
    entry_map = np.empty(nnz_full, dtype=np.int64)
    nnz = _expand_rows(nptr, ncol, red, indptr, indices, entry_map)
    indices = indices[:nnz].copy()

    scatter = np.empty((m, 12, 12), dtype=np.int64)
    dof_map = np.empty((m, 12), dtype=np.int64)
    _scatter_map(tets, np.ascontiguousarray(pos), nptr, entry_map, red, scatter, dof_map)

    # diagonal entries (present for every DOF by construction)
    row_of = np.repeat(np.arange(nd, dtype=np.int64), np.diff(indptr.astype(np.int64)))
    diag = np.nonzero(row_of == indices)[0].astype(np.int64)
    if diag.size != nd:  # cannot happen: every node has its self block
        raise RuntimeError("build_pattern: a free DOF has no diagonal entry")
    return Pattern(indptr, indices, (nd, nd), scatter, dof_map, diag, free, red, n)


def reduced_entries(full: Pattern, red: Pattern) -> np.ndarray:
    """(red.nnz,) int64: the data index in ``full`` of each entry of ``red``, a pattern of the
    same elements with DOFs eliminated (its rows and columns are the free full DOFs, in order),
    so ``full_data[map]`` is the reduced matrix's data (`gather`)."""
    import scipy.sparse as sp

    ids = sp.csr_matrix((np.arange(1, full.nnz + 1, dtype=np.float64), full.indices, full.indptr), shape=full.shape)
    sub = ids[red.free][:, red.free].tocsr()
    sub.sort_indices()
    if not (np.array_equal(sub.indptr, red.indptr) and np.array_equal(sub.indices, red.indices)):
        raise AssertionError("the reduced pattern is not the free-free block of the full one")
    return np.ascontiguousarray(sub.data.astype(np.int64) - 1)


@njit(cache=True)
def gather(src, idx, out):
    """``out[k] = src[idx[k]]`` (CSR data (nnz,) float64 of a reduced pattern from a full one)."""
    for k in range(idx.shape[0]):
        out[k] = src[idx[k]]


@njit(cache=True)
def fill_csr(scatter, hess, data):
    """CSR data from element matrices: ``data[:] = 0; data[scatter[e,i,j]] += hess[e,i,j]``
    (entries with scatter -1 skipped).

    scatter (m, 12, 12) int64; hess (m, 12, 12) float64 (N/m for stiffness, kg for mass);
    data (nnz,) float64, overwritten.

    Serial on purpose. Measured on the 2-core target (48k tets, 1.16M nonzeros, best of 7):
    this serial pass 11.9 ms; an atomic-free parallel gather over CSR entries (inverse map,
    prange over entries) 15.5 ms; a greedy-coloured parallel scatter (28 colours, prange within
    a colour) 11.0 ms, or 9.0 ms only if the caller stores its elements sorted by colour. The
    pass is memory-bound (it streams 2 x 1152 bytes per element), so two threads barely help;
    the colour bookkeeping is not worth ~8%. The fill costs about a third of a parallel
    element_terms call.
    """
    for k in range(data.shape[0]):
        data[k] = 0.0
    add_csr(scatter, hess, 1.0, data)   # scaling by 1.0 is exact: same sums as a plain scatter


@njit(cache=True)
def add_csr(scatter, hess, scale, data):
    """``data[scatter[e,i,j]] += scale * hess[e,i,j]`` without zeroing (to add e.g. the consistent
    mass / h^2 or a damping term to an already filled system). Shapes as :func:`fill_csr`."""
    m = scatter.shape[0]
    for e in range(m):
        for i in range(12):
            for j in range(12):
                k = scatter[e, i, j]
                if k >= 0:
                    data[k] += scale * hess[e, i, j]


@njit(cache=True)
def add_csr_rows(scatter, rows, blocks, data):
    """``data[scatter[rows[b], i, j]] += blocks[b, i, j]``: blocks (k,12,12) float64 on the
    elements (or couplings) ``rows`` (k,) int64 of the scatter map (-1 entries skipped); a term's
    contributions inside some tets, without gathering their scatter rows first."""
    for b in range(rows.shape[0]):
        e = rows[b]
        for i in range(12):
            for j in range(12):
                k = scatter[e, i, j]
                if k >= 0:
                    data[k] += 1.0 * blocks[b, i, j]


@njit(cache=True)
def scatter_vector(dof_map, grad, out):
    """``out[:] = 0; out[dof_map[e,i]] += grad[e,i]`` (entries with -1 skipped).

    dof_map (m, 12) int64; grad (m, 12) float64 (N); out (n_dof,) float64, overwritten."""
    for k in range(out.shape[0]):
        out[k] = 0.0
    m = dof_map.shape[0]
    for e in range(m):
        for i in range(12):
            k = dof_map[e, i]
            if k >= 0:
                out[k] += grad[e, i]


def fill(pattern, hess, out=None):
    """Assemble element matrices (m, 12, 12) float64 into CSR data (nnz,) float64 of
    ``pattern`` (reduced form). ``out``: optional preallocated (nnz,) float64."""
    hess = np.ascontiguousarray(hess, dtype=np.float64)
    if hess.shape != pattern.scatter.shape:
        raise ValueError(f"hess: expected shape {pattern.scatter.shape}, got {hess.shape}")
    data = np.empty(pattern.nnz) if out is None else out
    if data.dtype != np.float64 or data.shape != (pattern.nnz,) or not data.flags.c_contiguous:
        raise ValueError(f"out: expected a C-contiguous float64 array of shape ({pattern.nnz},)")
    fill_csr(pattern.scatter, hess, data)
    return data


def gradient(pattern, grad, out=None):
    """Assemble element gradients (m, 12) float64 (N) into the (reduced) DOF vector
    (n_dof,) float64. ``out``: optional preallocated (n_dof,) float64."""
    grad = np.ascontiguousarray(grad, dtype=np.float64)
    if grad.shape != pattern.dof_map.shape:
        raise ValueError(f"grad: expected shape {pattern.dof_map.shape}, got {grad.shape}")
    vec = np.empty(pattern.shape[0]) if out is None else out
    if vec.dtype != np.float64 or vec.shape != (pattern.shape[0],) or not vec.flags.c_contiguous:
        raise ValueError(f"out: expected a C-contiguous float64 array of shape "
                         f"({pattern.shape[0]},)")
    scatter_vector(pattern.dof_map, grad, vec)
    return vec


def to_csr(pattern, data):
    """Wrap CSR data (nnz,) float64 as a scipy.sparse.csr_matrix sharing ``data``,
    ``pattern.indices`` and ``pattern.indptr`` (no copy)."""
    import scipy.sparse as sp

    A = sp.csr_matrix((data, pattern.indices, pattern.indptr), shape=pattern.shape, copy=False)
    A.has_sorted_indices = True
    A.has_canonical_format = True
    return A
