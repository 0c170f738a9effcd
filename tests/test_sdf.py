"""Grid SDF of a closed mesh (issue #5): values, signs, trilinear gradient, cache."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from trimesh.ray.ray_triangle import RayMeshIntersector

from muscle_cli.errors import InputError
from muscle_cli.geometry.bvh import BVH
from muscle_cli.geometry.sdf import GridSDF, default_voxel
from muscle_cli.io.sdf import read_sdf, write_sdf
from muscle_cli.workflows.sdf_cache import load_or_build

R = 0.05        # sphere radius, m
H = 0.0025      # voxel, m
# padding, m: the lattice is centred on the bounding box (+-R here), and with (0.1 + 2 * 0.0105)
# / H = 48.4 -> 50 nodes a side, the sphere's centre falls in the middle of a cell, the worst place
# for the kink of |p| there (not conveniently on a node)
PAD = 0.0105
C = np.array([0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def sphere():
    m = trimesh.creation.icosphere(subdivisions=5, radius=R)
    V, T = np.ascontiguousarray(m.vertices + C), np.ascontiguousarray(m.faces, np.int64)
    bvh = BVH.build(V, T)
    grid = GridSDF.build(V, T, H, PAD, bvh=bvh)
    n = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    # the polygonal approximation: the faces lie inside the sphere by at most `sagitta`, and
    # adjacent face normals differ by at most `jump` (the creases of the mesh's distance field)
    sagitta = R - np.abs(np.einsum("ij,ij->i", V[T[:, 0]] - C, n)).min()
    fa = m.face_adjacency
    jump = float(np.linalg.norm(n[fa[:, 0]] - n[fa[:, 1]], axis=1).max())
    return V, T, bvh, grid, m, sagitta, jump


def inside_box(grid, k, seed):
    lo, hi = grid.bounds
    return np.random.default_rng(seed).uniform(lo, hi, (k, 3))


def test_grid_covers_mesh_and_padding(sphere):
    V, T, bvh, grid, *_ = sphere
    lo, hi = grid.bounds
    # (1e-15 m: the box corner is computed as min - padding - slack / 2, rounded)
    assert np.all(lo <= V.min(0) - PAD + 1e-15) and np.all(hi >= V.max(0) + PAD - 1e-15)
    u = (C - grid.origin) / H
    assert np.allclose(u - np.floor(u), 0.5, atol=1e-9)  # the centre in mid-cell, see PAD
    assert np.all(hi - lo < V.max(0) - V.min(0) + 2 * PAD + H)  # at most one voxel of slack
    assert grid.shape == grid.values.shape and grid.voxel == H


def test_node_values_are_the_exact_signed_distance(sphere):
    V, T, bvh, grid, m, sagitta, _ = sphere
    P = grid.node_points()
    phi = grid.values.reshape(-1)
    d = bvh.closest(P)[1]
    assert np.array_equal(np.abs(phi), d)  # bitwise: the node values are BVH distances
    # signs: the winding number's (on a random fifth of the nodes, ~5 s for all of them; all nodes
    # here are >= 1e-7 m off the surface, so w is 0 or 1 to rounding)
    assert d.min() > 1e-7
    fifth = np.random.default_rng(1).choice(len(P), len(P) // 5, replace=False)
    assert np.array_equal(phi[fifth] < 0, bvh.winding_number(P[fifth]) > 0.5)
    # and the analytic sphere's outside the thin shell between the mesh and the sphere
    r = np.linalg.norm(P - C, axis=1)
    clear = np.abs(r - R) > sagitta
    assert np.array_equal((phi < 0)[clear], (r < R)[clear])
    # and trimesh's ray-parity containment on a subset (it is slow: ~5 ms a point here)
    sub = np.random.default_rng(0).choice(len(P), 600, replace=False)
    assert np.array_equal(phi[sub] < 0, RayMeshIntersector(m).contains_points(P[sub]))
    assert grid.info["n_sign_fixed"] == 0  # a clean mesh: pseudonormals were right everywhere


def test_trilinear_value_near_the_analytic_distance(sphere):
    V, T, bvh, grid, m, sagitta, jump = sphere
    P = inside_box(grid, 100_000, 1)
    phi, _ = grid.value_grad(P)
    r = np.linalg.norm(P - C, axis=1)
    exact = bvh.signed_distance(P)[0]
    # Interpolation error bound of a field with Hessian trace <= 2/rho (|p| has eigenvalues 0,
    # 1/r, 1/r) is h^2/8 * 2/rho, rho = the smallest r in the cell >= r - sqrt(3) h; the mesh's
    # field has in addition creases with gradient jumps <= `jump` (~0.025 here), which add at most
    # sqrt(3)/2 h * jump / 2. Valid away from the centre (the one kink of |p|).
    away = r > 3 * H
    rho = r[away] - np.sqrt(3) * H
    bound = H * H / (4 * rho) + np.sqrt(3) / 4 * H * jump
    assert np.all(np.abs(phi - exact)[away] <= bound)
    # hence within half a voxel of the analytic |p| - R there (bound <= 0.47 h at r = 3 h; plus the
    # sagitta, 1.4e-5 m, by which the mesh differs from the sphere)
    assert np.abs(phi - (r - R))[away].max() <= H / 2
    # near the centre only the Lipschitz bound holds: the interpolant at a point is a weighted mean
    # of corner values within sqrt(3)/2 h of it
    assert np.abs(phi - (r - R)).max() <= np.sqrt(3) / 2 * H + sagitta
    # at the centre, in mid-cell, all eight corners are sqrt(3)/2 h away: the bound is attained
    centre = grid.value_grad(C)[0][0]
    assert abs(centre - (-R + np.sqrt(3) / 2 * H)) <= sagitta + 1e-12


def test_sign_right_away_from_the_surface(sphere):
    V, T, bvh, grid, *_ = sphere
    P = inside_box(grid, 200_000, 2)
    phi, _ = grid.value_grad(P)
    exact = bvh.signed_distance(P)[0]
    # A probe farther than sqrt(3) h (the cell diagonal) from the surface has every corner of its
    # cell on its own side, so the sign is guaranteed; on this smooth surface the interpolant is
    # within ~1e-4 m of the exact field, so one voxel is already far enough (the bar)
    far = np.abs(exact) > H
    assert far.sum() > 150_000
    assert np.array_equal(phi[far] < 0, exact[far] < 0)


def test_gradient_is_the_derivative_of_the_interpolant(sphere):
    V, T, bvh, grid, *_ = sphere
    P = inside_box(grid, 5000, 3)
    lo, hi = grid.bounds
    # include points outside the grid box (the clamped continuation) in every direction
    rng = np.random.default_rng(4)
    out = rng.uniform(lo - 0.02, hi + 0.02, (5000, 3))
    out = out[np.any((out < lo) | (out > hi), axis=1)]
    P = np.concatenate([P, out])
    phi, g = grid.value_grad(P)
    d = 1e-6 * H
    # trilinear is linear in each coordinate inside a cell (and so is the continuation along a
    # clamped axis, to O(d^2 / distance)), so central differences are exact up to rounding
    # ~1e-16 * 0.1 m / d ~ 4e-9; skip probes within d of a cell face or of the grid box
    u = (P - grid.origin) / H
    frac = u - np.floor(u)
    ok = np.all((frac > 1e-5) & (frac < 1 - 1e-5), axis=1) & np.all(np.abs(P - lo) > 2 * d, axis=1) \
        & np.all(np.abs(P - hi) > 2 * d, axis=1)
    fd = np.stack([(grid.value_grad(P + d * e)[0] - grid.value_grad(P - d * e)[0]) / (2 * d) for e in np.eye(3)], 1)
    assert ok.sum() > 7000
    assert np.abs(fd - g)[ok].max() <= 1e-6
    # outside: the value grows by the distance to the box, the gradient points outward
    isout = np.any((P < lo) | (P > hi), axis=1)
    Pc = np.clip(P[isout], lo, hi)
    phic, _ = grid.value_grad(Pc)
    assert np.allclose(phi[isout], phic + np.linalg.norm(P[isout] - Pc, axis=1), rtol=0, atol=1e-15)
    assert np.all(np.einsum("ij,ij->i", g[isout], P[isout] - Pc) > 0)


def test_gradient_near_the_surface_is_the_normal(sphere):
    V, T, bvh, grid, *_ = sphere
    rng = np.random.default_rng(5)
    n = rng.standard_normal((20000, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    P = C + n * (R + rng.uniform(-4 * H, 4 * H, (len(n), 1)))
    _, g = grid.value_grad(P)
    # the interpolant's gradient is piecewise bilinear: |g| within 5% of 1 and its direction within
    # 3 degrees of the normal (measured: 3.2%, 2.5 deg at h = R / 20), contact forces are that good
    gn = np.linalg.norm(g, axis=1)
    assert np.all(np.abs(gn - 1) <= 0.05)
    cos = np.einsum("ij,ij->i", g, n) / gn
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() <= 3.0


def test_winding_number_fixes_signs_of_a_self_intersecting_mesh():
    """Two overlapping spheres in one mesh: inside one sphere next to the other's (internal)
    surface, the pseudonormal says outside; the winding number (1 or 2) says inside and wins."""
    a = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    b = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    V = np.concatenate([a.vertices, b.vertices + [0.03, 0.0, 0.0]])
    T = np.concatenate([a.faces, b.faces + len(a.vertices)]).astype(np.int64)
    h = 0.003
    grid = GridSDF.build(V, T, h, 0.006)
    P = grid.node_points()
    inside = (np.linalg.norm(P, axis=1) < 0.03) | (np.linalg.norm(P - [0.03, 0, 0], axis=1) < 0.03)
    bvh = BVH.build(V, T)
    w = bvh.winding_number(P)
    phi = grid.values.reshape(-1)
    assert np.array_equal(phi < 0, w > 0.5)
    assert grid.info["n_sign_fixed"] > 0
    # the polygonal spheres lie within 0.4 mm of the analytic ones
    clear = np.abs(np.minimum(np.linalg.norm(P, axis=1), np.linalg.norm(P - [0.03, 0, 0], axis=1)) - 0.03) > 4e-4
    assert np.array_equal((phi < 0)[clear], inside[clear])
    assert (bvh.signed_distance(P)[0] < 0).sum() < (phi < 0).sum()  # the pseudonormal alone gets some wrong


def test_default_voxel():
    from conftest import SAMPLE

    from muscle_cli.io.meshes import read_surface

    h = read_surface(SAMPLE / "humerus.obj")
    assert default_voxel(h.vertices) == 1e-3               # 0.32 m diagonal: the 1 mm cap
    small = h.vertices * 0.1
    assert default_voxel(small) == pytest.approx(np.linalg.norm(np.ptp(small, 0)) / 256)
    huge = h.vertices * 30                                  # a 10 m bone: the node budget
    v = default_voxel(huge)
    assert v > 1e-3 and np.prod(np.ceil(np.ptp(huge, 0) / v) + 17) <= 2**25


def test_save_load_roundtrip(sphere, tmp_path):
    grid = sphere[3]
    p = tmp_path / "g.npz"
    write_sdf(p, grid)
    g2 = read_sdf(p)
    assert np.array_equal(g2.values, grid.values) and np.array_equal(g2.origin, grid.origin)
    assert g2.voxel == grid.voxel and g2.info["n_winding"] == grid.info["n_winding"]
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError):
        read_sdf(tmp_path / "bad.npz")


def test_load_or_build_cache(tmp_path, monkeypatch):
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    V, T = np.ascontiguousarray(m.vertices), np.ascontiguousarray(m.faces, np.int64)
    g1, hit1 = load_or_build(V, T, 0.004, 0.005, tmp_path)
    assert not hit1
    files = sorted(tmp_path.iterdir())
    assert len(files) == 1 and files[0].suffix == ".npz"  # no temporary file left behind

    def no_build(*a, **k):
        raise AssertionError("rebuilt on a cache hit")

    with monkeypatch.context() as mp:
        mp.setattr(GridSDF, "build", classmethod(no_build))
        g2, hit2 = load_or_build(V.copy(), T.copy(), 0.004, 0.005, tmp_path)
    assert hit2 and np.array_equal(g1.values, g2.values) and np.array_equal(g1.origin, g2.origin)
    # any change of the mesh or of the settings misses
    V2 = V.copy()
    V2[0, 0] += 1e-12
    for args in [(V2, T, 0.004, 0.005), (V, T[:, [0, 2, 1]], 0.004, 0.005), (V, T, 0.0041, 0.005),
                 (V, T, 0.004, 0.006)]:
        _, hit = load_or_build(*args, tmp_path)
        assert not hit
    assert len(list(tmp_path.iterdir())) == 5
    # a damaged cache file is rebuilt
    files[0].write_bytes(b"garbage")
    g3, hit3 = load_or_build(V, T, 0.004, 0.005, tmp_path)
    assert not hit3 and np.array_equal(g3.values, g1.values)
    assert load_or_build(V, T, 0.004, 0.005, tmp_path)[1]


def test_bad_settings():
    m = trimesh.creation.icosphere(subdivisions=1, radius=0.03)
    for vox, pad in [(0.0, 0.01), (-1e-3, 0.01), (np.nan, 0.01), (1e-3, -0.01), (1e-7, 0.01)]:
        with pytest.raises(InputError):
            GridSDF.build(m.vertices, m.faces, vox, pad)


@pytest.mark.slow
def test_humerus_default_voxel():
    from conftest import SAMPLE

    from muscle_cli.io.meshes import read_surface

    h = read_surface(SAMPLE / "humerus.obj")
    V, T = h.vertices, h.triangles
    vox = default_voxel(V)
    grid = GridSDF.build(V, T, vox, 0.005)
    P = grid.node_points()
    phi = grid.values.reshape(-1)
    sub = np.random.default_rng(6).choice(len(P), 20000, replace=False)
    far = np.abs(phi[sub]) > 1e-4  # ray parity is unreliable closer than that
    tm = trimesh.Trimesh(V, T, process=False)
    few = sub[far][:1000]  # trimesh's contains costs ~10 ms a point on this mesh
    assert np.array_equal(phi[few] < 0, RayMeshIntersector(tm).contains_points(P[few]))
    bvh = BVH.build(V, T)
    w = bvh.winding_number(P[sub])
    assert np.array_equal(phi[sub] < 0, w > 0.5)
