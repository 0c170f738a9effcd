"""The winding-number solid behind robust cages: marching tetrahedra, debris, self-intersections,
thickness, and the mesh repairs the cage surface relies on (valence-3 removal, grading, slivers)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from muscle_cli.geometry.isosurface import zero_level_set
from muscle_cli.geometry.solid import shells, solid_of, thickened_field, thickness
from muscle_cli.geometry.surface import signed_volume, topology


def _sphere(r=0.01, center=(0, 0, 0), subdiv=4):
    m = trimesh.creation.icosphere(subdivisions=subdiv, radius=r)
    return np.asarray(m.vertices) + center, np.asarray(m.faces, dtype=np.int64)


def _grid(h, lo, hi):
    x = np.arange(lo, hi + h / 2, h)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    return x, X, Y, Z


# --- marching tetrahedra -----------------------------------------------------------------------
def test_level_set_of_a_sphere_is_a_closed_outward_sphere():
    h = 0.05
    x, X, Y, Z = _grid(h, -1.2, 1.2)
    V, F = zero_level_set(np.sqrt(X**2 + Y**2 + Z**2) - 1.0, np.full(3, x[0]), h)
    topo = topology(F, len(V))
    assert topo.closed and topo.manifold and topo.oriented and topo.components == 1
    assert len(V) - len(F) // 2 == 2  # Euler characteristic V - E + F = V - F/2 = 2
    # vertices are linear interpolants of the distance on cell edges: off by at most the
    # interpolation error of |x| - 1 over an edge of length <= sqrt(3) h, h^2 * 3 / (8 r) = 1e-3
    assert np.abs(np.linalg.norm(V, axis=1) - 1.0).max() < 1.0e-3
    # volume of the inscribed polyhedron: below the sphere's by about the chordal loss (~0.1 %)
    assert 0.0 < 4 / 3 * np.pi - signed_volume(V, F) < 0.01


def test_level_set_of_a_torus_has_genus_one_and_exact_zero_nodes_do_not_break_it():
    h = 0.04
    x, X, Y, Z = _grid(h, -1.6, 1.6)
    phi = np.sqrt((np.sqrt(X**2 + Y**2) - 1.0) ** 2 + Z**2) - 0.4
    phi[np.abs(phi) < 0.02] = 0.0  # many nodes exactly on the level: nudged to the positive side
    V, F = zero_level_set(phi, np.full(3, x[0]), h)
    topo = topology(F, len(V))
    assert topo.closed and topo.manifold and topo.oriented and topo.components == 1
    assert len(V) - len(F) // 2 == 0
    assert signed_volume(V, F) > 0


# --- the solid ---------------------------------------------------------------------------------
def test_debris_outside_is_dropped_and_a_cavity_inside_is_filled():
    V1, F1 = _sphere(0.02)
    V2, F2 = _sphere(0.002, center=(0.05, 0, 0), subdiv=2)          # debris outside
    V3, F3 = _sphere(0.004, center=(0.005, 0, 0), subdiv=2)         # a shell inside, inward
    F3 = F3[:, [0, 2, 1]]
    V = np.concatenate([V1, V2, V3])
    F = np.concatenate([F1, F2 + len(V1), F3 + len(V1) + len(V2)])
    sh = shells(V, F)
    assert [s["triangles"] for s in sh] == [len(F1), len(F3), len(F2)]
    assert sh[1]["volume_m3"] < 0 < sh[2]["volume_m3"]
    sol = solid_of(V, F, 0.001)
    kinds = sorted(d["kind"] for d in sol.dropped)
    assert kinds == ["cavity", "outside"]
    topo = topology(sol.F, len(sol.V))
    assert topo.closed and topo.components == 1
    # the kept piece is the big sphere: its volume within the 1 mm voxel's chordal and smoothing
    # error (a few %), far from the 16 % the cavity would take out
    assert sol.volume_m3 == pytest.approx(4 / 3 * np.pi * 0.02**3, rel=0.03)


def test_self_overlapping_shells_give_their_union():
    """Two spheres in one mesh that cross each other: the solid is their union (winding number
    >= 1), one closed surface, volume that of the union."""
    r, d = 0.01, 0.01
    V1, F1 = _sphere(r)
    V2, F2 = _sphere(r, center=(d, 0, 0))
    V = np.concatenate([V1, V2])
    F = np.concatenate([F1, F2 + len(V1)])
    sol = solid_of(V, F, 0.0005)
    cap = np.pi * (r - d / 2) ** 2 * (3 * r - (r - d / 2)) / 3  # one spherical cap of the lens
    union = 2 * 4 / 3 * np.pi * r**3 - 2 * cap
    assert len(shells(sol.V, sol.F)) == 1
    # 0.5 mm voxels on 10 mm spheres: the level set is within ~1 % of the union's volume
    assert sol.volume_m3 == pytest.approx(union, rel=0.015)


def test_banded_distances_give_the_same_level_set_as_full_ones():
    from muscle_cli.geometry.sdf import GridSDF

    V, F = _sphere(0.01, subdiv=3)
    full = GridSDF.build(V, F, 0.001, 0.003)
    band = GridSDF.build(V, F, 0.001, 0.003, band=0.002)
    near = np.abs(full.values) < 0.002
    assert np.array_equal(full.values[near], band.values[near])
    assert np.array_equal(np.sign(full.values), np.sign(band.values))
    a = zero_level_set(full.values, full.origin, full.voxel)
    b = zero_level_set(band.values, band.origin, band.voxel)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_thickness_of_a_rod_and_of_a_sheet_rim():
    rod = trimesh.creation.cylinder(radius=0.002, height=0.05, sections=64).subdivide_to_size(0.001)
    V, F = np.asarray(rod.vertices), np.asarray(rod.faces, dtype=np.int64)
    sol = solid_of(V, F, 0.0005)
    t = thickness(sol.V, sol.F, sol.depth, 0.04)
    side = np.abs(sol.V[:, 2]) < 0.02
    # a 4 mm rod on a 0.5 mm grid: the depth is good to a fraction of a voxel, so the thickness
    # (twice the inscribed radius) to about one voxel
    assert np.median(t[side]) == pytest.approx(0.004, abs=0.0005)
    assert t[side].min() > 0.003
    # a 3 mm slab, 30 mm wide: its rim points get the slab's thickness, not the rim's
    slab = trimesh.creation.box(extents=(0.03, 0.03, 0.003)).subdivide_to_size(0.001)
    V, F = np.asarray(slab.vertices), np.asarray(slab.faces, dtype=np.int64)
    sol = solid_of(V, F, 0.0004)
    t = thickness(sol.V, sol.F, sol.depth, 0.04)
    rim = np.max(np.abs(sol.V[:, :2]), axis=1) > 0.0145
    assert np.median(t[rim]) == pytest.approx(0.003, abs=0.0006)


def test_thickening_makes_a_thin_rod_a_rod_of_the_given_radius_and_leaves_thick_parts():
    rod = trimesh.creation.cylinder(radius=0.001, height=0.04, sections=48).subdivide_to_size(0.001)
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.008)
    ball.apply_translation([0, 0, 0.025])
    V = np.concatenate([rod.vertices, ball.vertices])
    F = np.concatenate([rod.faces, ball.faces + len(rod.vertices)]).astype(np.int64)
    sol = solid_of(V, F, 0.0004, pad=0.003)
    s = sol.surface(0.002)
    mid = np.abs(s.V[:, 2]) < 0.01
    # the rod's surface now sits ~2 mm from its axis (within the smoothing of the offset, a voxel)
    assert np.median(np.linalg.norm(s.V[mid, :2], axis=1)) == pytest.approx(0.002, abs=0.0004)
    # the ball (8 mm radius) is not touched: its far side stays within a voxel of 8 mm
    top = s.V[:, 2] > 0.03
    assert np.abs(np.linalg.norm(s.V[top] - [0, 0, 0.025], axis=1) - 0.008).max() < 0.0005
    assert s.thickened_m3 > 0
    # no thin part: the field is the solid's own
    assert np.array_equal(thickened_field(sol, 0.0), sol.phi.values)


# --- repairs the cage surface relies on ---------------------------------------------------------
def test_valence3_vertices_are_removed_and_the_surface_stays_closed():
    from muscle_cli.geometry.remesh import _vertex_faces, remove_valence3

    V, F = _sphere(1.0, subdiv=2)
    # poke a valence-3 vertex into three faces (a spike)
    rng = np.random.default_rng(0)
    n0, extra = len(V), []
    V = list(V)
    F = F.tolist()
    for f in rng.choice(len(F), 5, replace=False).tolist():
        a, b, c = F[f]
        p = (np.asarray(V[a]) + V[b] + V[c]) / 3 * 1.2
        V.append(p)
        v = len(V) - 1
        F[f] = [a, b, v]
        F += [[b, c, v], [c, a, v]]
        extra.append(v)
    V, F = np.asarray(V), np.asarray(F, dtype=np.int64)
    off, _ = _vertex_faces(F, len(V))
    assert (np.diff(off) == 3).sum() == 5
    V2, F2, _, _, n = remove_valence3(V, F, np.zeros(len(V)), np.zeros((len(V), 3)))
    assert n == 5 and len(V2) == n0
    topo = topology(F2, len(V2))
    assert topo.closed and topo.manifold and topo.oriented
    assert np.allclose(V2, V[:n0])


def test_graded_sizing_is_the_relaxation_fixed_point():
    """The Dijkstra grading equals the edge-by-edge relaxation it replaced (to rounding: sums of
    the same edge lengths in another order)."""
    from muscle_cli.geometry.remesh import _edges, graded

    V, F = _sphere(1.0, subdiv=3)
    E, _ = _edges(F)
    d = np.linalg.norm(V[E[:, 1]] - V[E[:, 0]], axis=1)
    L = np.random.default_rng(1).uniform(0.05, 0.5, len(V))
    ref = L.copy()
    for _ in range(1000):
        old = ref.copy()
        np.minimum.at(ref, E[:, 0], ref[E[:, 1]] + 0.5 * d)
        np.minimum.at(ref, E[:, 1], ref[E[:, 0]] + 0.5 * d)
        if np.array_equal(ref, old):
            break
    assert np.allclose(graded(L, V, E, d, 0.5), ref, rtol=0, atol=1e-12)


def test_self_intersections_match_brute_force():
    from muscle_cli.geometry.remesh import _pairs_intersect, self_intersections

    V1, F1 = _sphere(1.0, subdiv=2)
    V2, F2 = _sphere(0.7, center=(1.2, 0.1, 0.05), subdiv=2)
    V = np.concatenate([V1, V2])
    F = np.concatenate([F1, F2 + len(V1)])
    i, j = np.triu_indices(len(F), 1)
    allp = np.ascontiguousarray(np.stack([i, j], 1).astype(np.int64))
    brute = allp[_pairs_intersect(V, F, allp)]
    got = self_intersections(V, F)
    assert len(got) > 0 and np.array_equal(got, brute)
