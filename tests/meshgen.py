"""Structured tet meshes for tests and benchmarks (plain arrays)."""

from __future__ import annotations

import itertools

import numpy as np


def box_tets(nx: int, ny: int, nz: int, size=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0)):
    """A box split into nx*ny*nz hexes of 6 tets each (Kuhn split, conforming across hexes).

    Returns X (n,3) float64 m and tets (6 nx ny nz, 4) int64, all positively oriented.
    """
    xs = [np.linspace(o, o + s, k + 1) for o, s, k in zip(origin, size, (nx, ny, nz))]
    gx, gy, gz = np.meshgrid(*xs, indexing="ij")
    X = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)

    def nid(i, j, k):
        return (i * (ny + 1) + j) * (nz + 1) + k

    I, J, Kk = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    I, J, Kk = I.ravel(), J.ravel(), Kk.ravel()
    c = [nid(I + (b >> 0 & 1), J + (b >> 1 & 1), Kk + (b >> 2 & 1)) for b in range(8)]
    # Kuhn: the 6 monotone paths from corner 0 to corner 7 through the cube's vertices
    paths = [(0, 1, 3, 7), (0, 1, 5, 7), (0, 2, 3, 7), (0, 2, 6, 7), (0, 4, 5, 7), (0, 4, 6, 7)]
    T = np.concatenate([np.stack([c[p[0]], c[p[1]], c[p[2]], c[p[3]]], axis=1) for p in paths])
    a = X[T[:, 0]]
    vol = np.einsum("ij,ij->i", X[T[:, 1]] - a, np.cross(X[T[:, 2]] - a, X[T[:, 3]] - a))
    T[vol < 0] = T[vol < 0][:, [0, 2, 1, 3]]
    return X, T.astype(np.int64)


def jittered_grid(nc, size=0.01, seed=0, jitter=0.15, shuffle=False):
    """A jittered nc^3-cube grid of side ``size`` m, 6 Kuhn tets per cube, positively oriented:
    X (n,3) float64 m, T (6 nc^3, 4) int64. With ``shuffle`` the node and element numbering is
    permuted so a sparsity pattern is not accidentally banded."""
    rng = np.random.default_rng(seed)
    g = np.arange(nc + 1)
    X = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) * (size / nc)
    X = X + jitter * size / nc * rng.uniform(-1, 1, X.shape)

    def nid(ijk):
        return (ijk[:, 0] * (nc + 1) + ijk[:, 1]) * (nc + 1) + ijk[:, 2]

    cubes = np.stack(np.meshgrid(*(np.arange(nc),) * 3, indexing="ij"), -1).reshape(-1, 3)
    tets = []
    for perm in itertools.permutations(range(3)):
        o = np.zeros(3, int)
        verts = [nid(cubes)]
        for ax in perm:
            o[ax] += 1
            verts.append(nid(cubes + o))
        tets.append(np.stack(verts, 1))
    T = np.concatenate(tets)
    if shuffle:
        p = rng.permutation(len(X))
        inv = np.empty_like(p)
        inv[p] = np.arange(len(X))
        X = X[p]
        T = inv[T][rng.permutation(len(T))]
    d = np.linalg.det(np.stack([X[T[:, a]] - X[T[:, 0]] for a in (1, 2, 3)], -1))
    T[d < 0] = T[d < 0][:, [0, 2, 1, 3]]
    return X, T
