"""The numba AABB tree (issue #5): exact closest points, signed distance, rays, overlap, winding.

References are independent of the tree: brute force over every triangle with numpy (the exact
point-triangle distance of `selectors.closest_points_on_triangles`, the plain sum of solid
angles), trimesh's proximity and ray queries, and embree (through trimesh) when embreex is
installed.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from trimesh.ray.ray_triangle import RayMeshIntersector

from muscle_cli.geometry.bvh import BVH, PARALLEL_MIN_QUERIES
from muscle_cli.geometry.selectors import closest_points_on_triangles


# --- meshes --------------------------------------------------------------------------------------
def jittered_icosphere(seed=0, subdivisions=3, radius=0.05, jitter=0.12):
    """Closed outward icosphere with every vertex moved radially by up to +-jitter (relative) and
    tangentially: irregular, non-convex triangles."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    rng = np.random.default_rng(seed)
    V = m.vertices * (1.0 + jitter * rng.uniform(-1, 1, (len(m.vertices), 1)))
    V = V + 0.2 * radius / 2**subdivisions * rng.standard_normal(V.shape)
    return np.ascontiguousarray(V), np.ascontiguousarray(m.faces, dtype=np.int64)


def torus():
    m = trimesh.creation.torus(major_radius=0.04, minor_radius=0.012, major_sections=40, minor_sections=20)
    R = trimesh.transformations.rotation_matrix(0.3, [1, 2, 3])[:3, :3]
    return np.ascontiguousarray(m.vertices @ R.T + [0.01, -0.02, 0.005]), np.ascontiguousarray(m.faces, np.int64)


def random_hull(seed=1, n=300):
    """Convex hull of random points: long thin triangles, uneven valence."""
    rng = np.random.default_rng(seed)
    m = trimesh.convex.convex_hull(rng.normal(size=(n, 3)) * [0.03, 0.05, 0.02])
    return np.ascontiguousarray(m.vertices), np.ascontiguousarray(m.faces, np.int64)


MESHES = {"jittered_icosphere": jittered_icosphere, "torus": torus, "random_hull": random_hull}


@pytest.fixture(scope="module", params=sorted(MESHES))
def mesh(request):
    V, T = MESHES[request.param]()
    tm = trimesh.Trimesh(V, T, process=False)
    assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
    return V, T, tm, BVH.build(V, T)


def probes(V, k, seed=2, pad=0.3):
    """Random points in the bbox grown by ``pad`` of its size, plus points near the surface."""
    rng = np.random.default_rng(seed)
    lo, hi = V.min(0), V.max(0)
    ext = hi - lo
    P = rng.uniform(lo - pad * ext, hi + pad * ext, (k, 3))
    near = V[rng.integers(0, len(V), k // 4)] + 1e-3 * np.linalg.norm(ext) * rng.standard_normal((k // 4, 3))
    return np.concatenate([P, near])


# --- brute force references ----------------------------------------------------------------------
def brute_closest(P, V, T):
    """(Q, d, tri): for each point the closest point over all triangles (ties: lowest index)."""
    A, B, C = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    t = len(T)
    Q = np.empty_like(P)
    d = np.empty(len(P))
    tri = np.empty(len(P), np.int64)
    for i, p in enumerate(P):
        q = closest_points_on_triangles(np.broadcast_to(p, (t, 3)).copy(), A, B, C)
        dd = np.sqrt(np.einsum("ij,ij->i", q - p, q - p))
        j = int(np.argmin(dd))
        Q[i], d[i], tri[i] = q[j], dd[j], j
    return Q, d, tri


def brute_winding(P, V, T):
    A, B, C = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    out = np.empty(len(P))
    for i, p in enumerate(P):
        a, b, c = A - p, B - p, C - p
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        det = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la \
            + np.einsum("ij,ij->i", c, a) * lb
        out[i] = 2.0 * np.arctan2(det, den).sum() / (4.0 * np.pi)
    return out


def first_hits_trimesh(intersector, O, D):
    """First hit t (units of |D|) per ray from trimesh's all-hits query; inf where none."""
    Dn = D / np.linalg.norm(D, axis=1, keepdims=True)
    loc, ray, _ = intersector.intersects_location(O, Dn, multiple_hits=True)
    t = np.full(len(O), np.inf)
    if len(ray):
        tt = np.einsum("ij,ij->i", loc - O[ray], D[ray]) / np.einsum("ij,ij->i", D[ray], D[ray])
        ok = tt >= 0
        np.minimum.at(t, ray[ok], tt[ok])
    return t


# --- closest point / signed distance -------------------------------------------------------------
def test_closest_equals_brute_force(mesh):
    V, T, tm, bvh = mesh
    P = probes(V, 400)
    Q, d, tri = bvh.closest(P)
    Qb, db, trib = brute_closest(P, V, T)
    # Same exact formula on the same doubles, only the summation order of |P - Q| differs: the
    # distances agree to a few ulp (~1e-17 m); 1e-12 m is the bar.
    assert np.abs(d - db).max() <= 1e-12
    same = tri == trib
    assert np.abs(Q[same] - Qb[same]).max() <= 1e-12
    # elsewhere a tie (a shared vertex or edge): our triangle is at the same distance and holds Q
    if (~same).any():
        A, B, C = (V[T[tri[~same], i]] for i in range(3))
        on = closest_points_on_triangles(Q[~same], A, B, C)
        assert np.abs(on - Q[~same]).max() <= 1e-12
        assert np.abs(Q[~same] - Qb[~same]).max() <= 1e-9  # same point unless two features tie exactly


def test_signed_distance_equals_brute_force(mesh):
    V, T, tm, bvh = mesh
    P = probes(V, 400, seed=5)
    phi, grad, Q, tri = bvh.signed_distance(P)
    _, db, _ = brute_closest(P, V, T)
    w = brute_winding(P, V, T)
    assert np.abs(np.abs(phi) - db).max() <= 1e-12  # as above: the same exact distance
    # sign: the winding number is 0 or 1 to ~1e-13 away from the surface; probes within 1e-9 m of
    # it (none expected at random) would be the only ones whose side is a matter of rounding
    away = db > 1e-9
    assert np.array_equal((phi < 0)[away], (w > 0.5)[away])
    # grad: unit, and sign * (P - Q) / |P - Q|
    assert np.abs(np.linalg.norm(grad, axis=1) - 1).max() <= 1e-12
    r = (P - Q) / db[:, None]
    assert np.abs(grad - np.sign(phi)[:, None] * r).max() <= 1e-12


def test_signed_distance_gradient_is_the_derivative(mesh):
    V, T, tm, bvh = mesh
    P = probes(V, 200, seed=9, pad=0.1)
    phi, grad, _, _ = bvh.signed_distance(P)
    h = 1e-7  # central differences: O(h^2 / R) truncation, O(1e-16 / h) rounding: ~1e-9 here
    fd = np.stack([(bvh.signed_distance(P + h * e)[0] - bvh.signed_distance(P - h * e)[0]) / (2 * h)
                   for e in np.eye(3)], axis=1)
    # the distance is not differentiable on the medial axis: the few probes within h of it differ
    ok = np.abs(fd - grad).max(axis=1) <= 1e-6
    assert ok.mean() >= 0.97


def test_winding_number_equals_brute_force(mesh):
    V, T, tm, bvh = mesh
    P = probes(V, 300, seed=3)
    w = bvh.winding_number(P)
    wb = brute_winding(P, V, T)
    # hierarchical (fan caps over patch boundaries) vs the plain sum: equal in exact arithmetic;
    # each sums ~10^3 solid angles with rounding ~1e-16 each, so 1e-12 leaves two orders spare
    assert np.abs(w - wb).max() <= 1e-12


def test_closest_and_signed_distance_match_trimesh(mesh):
    V, T, tm, bvh = mesh
    P = probes(V, 500, seed=4)
    _, d, _ = bvh.closest(P)
    _, dt, _ = trimesh.proximity.closest_point(tm, P)
    # trimesh's closest_point does not always return the nearest triangle: on these meshes
    # (trimesh 5.2.4) it is farther for 1-4% of such probes, by up to 4e-5 m (up to 39% of the
    # distance), mostly for probes within 1e-3 m of the surface (our answers equal the brute force
    # above). So: ours is never farther (1e-12 m: two implementations of the same exact distance
    # round differently by ~1e-17 m), and equal to 1e-10 m for at least 95% of the probes.
    assert np.all(d <= dt + 1e-12)
    same = np.abs(d - dt) <= 1e-10
    assert same.mean() >= 0.95
    phi, _, _, _ = bvh.signed_distance(P)
    st = trimesh.proximity.signed_distance(tm, P)  # trimesh: positive inside
    # trimesh's sign comes from a ray-parity contains test (float32 if embree is installed):
    # compare signs only 1e-4 m or more from the surface
    far = same & (d > 1e-4)
    assert np.abs(np.abs(phi[same]) - np.abs(st[same])).max() <= 1e-10
    assert np.array_equal(phi[far] < 0, st[far] > 0)


def test_inside_outside_agree_with_trimesh_contains_and_winding(mesh):
    V, T, tm, bvh = mesh
    P = probes(V, 2000, seed=6)
    phi, _, _, _ = bvh.signed_distance(P)
    w = bvh.winding_number(P)
    # away from the surface (1e-4 m: ray parity tests get unreliable near it)
    far = np.abs(phi) > 1e-4
    inside_tm = RayMeshIntersector(tm).contains_points(P[far])
    assert np.array_equal(phi[far] < 0, inside_tm)
    assert np.array_equal(phi[far] < 0, w[far] > 0.5)
    # a closed mesh: the winding number is an integer away from the surface (to rounding)
    assert np.abs(w[far] - np.round(w[far])).max() <= 1e-10


def test_max_dist(mesh):
    V, T, tm, bvh = mesh
    P = probes(V, 400, seed=7)
    Q0, d0, t0 = bvh.closest(P)
    md = float(np.median(d0))
    Q, d, tri = bvh.closest(P, max_dist=md)
    inn = d0 <= md
    assert np.array_equal(tri[inn], t0[inn]) and np.array_equal(d[inn], d0[inn])
    assert np.all(tri[~inn] == -1) and np.all(np.isinf(d[~inn])) and np.all(np.isnan(Q[~inn]))
    phi, grad, _, tri = bvh.signed_distance(P, max_dist=md)
    w = bvh.winding_number(P)
    assert np.all(np.isinf(phi[~inn])) and np.array_equal(phi[~inn] < 0, w[~inn] > 0.5)
    assert np.all(grad[~inn] == 0)


def test_seeded_signed_distance_is_signed_distance_whatever_the_seeds(mesh):
    """The contact's repeated queries: answers bitwise those of `signed_distance` for any seeds
    (none, random triangles, the previous answers), misses nan, seeds updated to the answers."""
    V, T, tm, bvh = mesh
    P = probes(V, 400, seed=21)
    phi0, g0, _, tri0 = bvh.signed_distance(P)
    md = float(np.median(np.abs(phi0)))
    inn = np.abs(phi0) <= md
    rng = np.random.default_rng(5)
    seeds_none = np.full(len(P), -1, dtype=np.int64)
    seeds_rand = rng.integers(0, len(T), len(P)).astype(np.int64)
    for par in (False, True):
        prev = None
        for seeds in (seeds_none.copy(), seeds_rand.copy()):
            phi, g = bvh.signed_distance_seeded(P, md, seeds, parallel=par)
            assert np.array_equal(phi[inn], phi0[inn]) and np.array_equal(g[inn], g0[inn])
            assert np.all(np.isnan(phi[~inn])) and np.all(g[~inn] == 0)
            # the seed left is the answer's tree position (-1 for a miss)
            assert np.array_equal(bvh.order[seeds[inn]], tri0[inn]) and np.all(seeds[~inn] == -1)
            prev = seeds
        # the previous answers as seeds, points moved a little: still exact
        P2 = P + 1e-3 * md * rng.standard_normal(P.shape)
        phi2, g2, _, _ = bvh.signed_distance(P2)
        phi, g = bvh.signed_distance_seeded(P2, np.inf, prev, parallel=par)
        assert np.array_equal(phi, phi2) and np.array_equal(g, g2)
    with pytest.raises(ValueError, match="seeds"):
        bvh.signed_distance_seeded(P, md, seeds_none[:3])


# --- rays ----------------------------------------------------------------------------------------
def random_rays(V, k, seed=8):
    rng = np.random.default_rng(seed)
    lo, hi = V.min(0), V.max(0)
    ext = hi - lo
    O = rng.uniform(lo - 0.5 * ext, hi + 0.5 * ext, (k, 3))
    D = rng.standard_normal((k, 3)) * np.linalg.norm(ext) * rng.uniform(0.2, 2.0, (k, 1))
    return O, D


def test_ray_first_hit_matches_trimesh(mesh):
    V, T, tm, bvh = mesh
    O, D = random_rays(V, 3000)
    t, tri = bvh.ray_first_hit(O, D, tmax=np.inf)
    tt = first_hits_trimesh(RayMeshIntersector(tm), O, D)
    assert np.array_equal(np.isfinite(t), np.isfinite(tt))
    hit = np.isfinite(t)
    assert hit.sum() > 300
    # both solve the same ray-plane equation in double precision: positions agree to ~1e-16 m;
    # 1e-10 m is the bar
    L = np.linalg.norm(D[hit], axis=1)
    assert np.abs((t[hit] - tt[hit]) * L).max() <= 1e-10
    # the reported triangle holds the hit point
    X = O[hit] + t[hit, None] * D[hit]
    A, B, C = (V[T[tri[hit], i]] for i in range(3))
    assert np.abs(closest_points_on_triangles(X, A, B, C) - X).max() <= 1e-12


def test_ray_first_hit_matches_embree(mesh):
    pytest.importorskip("embreex")
    from trimesh.ray.ray_pyembree import RayMeshIntersector as EmbreeIntersector

    V, T, tm, bvh = mesh
    O, D = random_rays(V, 3000, seed=11)
    t, _ = bvh.ray_first_hit(O, D, tmax=np.inf)
    te = first_hits_trimesh(EmbreeIntersector(tm), O, D)
    # embree intersects in float32: hit/miss can differ for rays within ~1e-7 relative of an edge
    # (none expected among 3000 random rays, allow 0.2%), positions agree to float32 rounding of
    # coordinates ~0.1 m: 2^-24 * 0.1 m ~ 6e-9 m, times the ray's conditioning; 1e-6 m
    both = np.isfinite(t) & np.isfinite(te)
    assert (np.isfinite(t) != np.isfinite(te)).mean() <= 2e-3
    L = np.linalg.norm(D[both], axis=1)
    assert np.median(np.abs((t[both] - te[both]) * L)) <= 1e-7
    assert np.abs((t[both] - te[both]) * L).max() <= 1e-6


def test_ray_tmax_and_segments(mesh):
    V, T, tm, bvh = mesh
    O, D = random_rays(V, 2000, seed=12)
    tinf, triinf = bvh.ray_first_hit(O, D, tmax=np.inf)
    t1, tri1 = bvh.ray_first_hit(O, D)  # tmax = 1: the segment O -> O + D
    within = tinf <= 1.0
    assert np.array_equal(np.isfinite(t1), within)
    assert np.array_equal(t1[within], tinf[within]) and np.array_equal(tri1[within], triinf[within])
    assert np.all(tri1[~within] == -1) and np.all(np.isinf(t1[~within]))
    assert np.array_equal(bvh.segments_hit(O, O + D), within)
    # the segment to just before the first hit is free, the one just past it is not
    h = np.flatnonzero(within)
    assert not bvh.segments_hit(O[h], O[h] + (t1[h] * (1 - 1e-9))[:, None] * D[h]).any()
    assert bvh.segments_hit(O[h], O[h] + (t1[h] * (1 + 1e-9))[:, None] * D[h]).all()


def test_rays_through_vertices_and_edges_hit_once():
    """Rays aimed exactly at mesh vertices and edge midpoints (the crack cases) all hit, once: the
    reported triangle is one of those holding the point (the one with the smallest computed t,
    which differs between them by rounding, ~1e-17; then the smallest index)."""
    m = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    V, T = np.ascontiguousarray(m.vertices), np.ascontiguousarray(m.faces, np.int64)
    bvh = BVH.build(V, T)
    E = m.edges_unique
    targets = np.concatenate([V, 0.5 * (V[E[:, 0]] + V[E[:, 1]])])
    O = 3.0 * targets  # from outside, straight at the target through the centre
    D = -3.0 * targets
    t, tri = bvh.ray_first_hit(O, D)
    assert np.all(tri >= 0)
    X = O + t[:, None] * D
    # the hit point is the target (to rounding of a 0.15 m ray: 1e-15 m; 1e-12 m with margin)
    assert np.abs(X - targets).max() <= 1e-12
    A, B, C = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    for i in range(len(targets)):
        q = closest_points_on_triangles(np.broadcast_to(targets[i], (len(T), 3)).copy(), A, B, C)
        touching = np.flatnonzero(np.linalg.norm(q - targets[i], axis=1) <= 1e-12)
        assert len(touching) >= 2 and tri[i] in touching
    # axis-parallel rays (zero direction components) through vertices
    Oa = V + [0.2, 0.0, 0.0]
    Da = np.tile([-0.4, 0.0, 0.0], (len(V), 1))
    ta, _ = bvh.ray_first_hit(Oa, Da)
    assert np.all(np.isfinite(ta))


# --- overlap -------------------------------------------------------------------------------------
def test_overlaps_box(mesh):
    V, T, tm, bvh = mesh
    lo, hi = V.min(0), V.max(0)
    ext = hi - lo
    assert bvh.overlaps_box(lo, hi)
    assert not bvh.overlaps_box(hi + 0.01 * ext, hi + 0.02 * ext)
    # conservative: a box around any surface point overlaps
    rng = np.random.default_rng(13)
    X = V[rng.integers(0, len(V), 100)]
    assert all(bvh.overlaps_box(x - 1e-9, x + 1e-9) for x in X)
    # tighter than the root box: the torus's hole and the empty middle of a box pair
    LO = rng.uniform(lo - 0.2 * ext, hi, (500, 3))
    HI = LO + rng.uniform(0, 0.1, (500, 1)) * ext
    got = bvh.overlaps_boxes(LO, HI)
    assert np.array_equal(got, [bvh.overlaps_box(a, b) for a, b in zip(LO, HI)])
    # reference: the union of every triangle's own box (a leaf box holds its triangles' boxes)
    tlo, thi = V[T].min(axis=1), V[T].max(axis=1)
    tri_any = np.array([np.any(np.all((tlo <= b) & (thi >= a), axis=1)) for a, b in zip(LO, HI)])
    root = np.all((lo <= HI) & (hi >= LO), axis=1)
    assert np.all(got[tri_any])           # never misses a triangle's box
    assert np.all(~got[~root])            # never outside the root box
    assert got.sum() <= root.sum()


# --- refit / determinism -------------------------------------------------------------------------
def deform(V):
    """A smooth bend and twist, large enough to reorder the median splits."""
    c = V.mean(0)
    X = V - c
    s = np.linalg.norm(V.max(0) - V.min(0))
    ang = 2.0 * X[:, 2] / s
    ca, sa = np.cos(ang), np.sin(ang)
    Y = np.stack([ca * X[:, 0] - sa * X[:, 1], sa * X[:, 0] + ca * X[:, 1], X[:, 2]], 1)
    Y[:, 0] += 3.0 * Y[:, 2] ** 2 / s
    return np.ascontiguousarray(Y + c + [0.01, 0.0, -0.02])


def test_refit_equals_fresh_build(mesh):
    V, T, tm, _ = mesh
    V1 = deform(V)
    refit = BVH.build(V, T)
    refit.refit(V1)
    fresh = BVH.build(V1, T)
    assert not np.array_equal(refit.order, fresh.order)  # different trees...
    P = probes(V1, 1000, seed=14)
    for a, b in zip(refit.closest(P), fresh.closest(P)):
        assert np.array_equal(a, b)                      # ...bitwise the same answers
    for a, b in zip(refit.signed_distance(P), fresh.signed_distance(P)):
        assert np.array_equal(a, b)
    O, D = random_rays(V1, 1000, seed=15)
    for a, b in zip(refit.ray_first_hit(O, D, tmax=np.inf), fresh.ray_first_hit(O, D, tmax=np.inf)):
        assert np.array_equal(a, b)
    assert np.array_equal(refit.segments_hit(O, O + D), fresh.segments_hit(O, O + D))
    # the winding number sums in tree order: equal to rounding (see the brute-force test)
    assert np.abs(refit.winding_number(P) - fresh.winding_number(P)).max() <= 1e-12
    assert np.array_equal(refit.box[0], fresh.box[0])


def test_serial_and_parallel_are_identical(mesh):
    V, T, tm, bvh = mesh
    P = probes(V, 4 * PARALLEL_MIN_QUERIES + 17, seed=16)
    for name in ("closest", "signed_distance", "winding_number"):
        a = getattr(bvh, name)(P, parallel=False)
        b = getattr(bvh, name)(P, parallel=True)
        for x, y in zip(a if isinstance(a, tuple) else (a,), b if isinstance(b, tuple) else (b,)):
            assert np.array_equal(x, y, equal_nan=True)
    O, D = random_rays(V, len(P), seed=17)
    for x, y in zip(bvh.ray_first_hit(O, D, parallel=False), bvh.ray_first_hit(O, D, parallel=True)):
        assert np.array_equal(x, y)
    assert np.array_equal(bvh.segments_hit(O, O + D, parallel=False), bvh.segments_hit(O, O + D, parallel=True))


def test_build_is_deterministic_and_well_formed(mesh):
    V, T, tm, bvh = mesh
    again = BVH.build(V.copy(), T.copy())
    for name in ("order", "left", "right", "start", "count", "box", "bptr", "bedge"):
        assert np.array_equal(getattr(bvh, name), getattr(again, name))
    assert np.array_equal(np.sort(bvh.order), np.arange(len(T)))
    leaf = bvh.left < 0
    assert bvh.count[leaf].max() <= 4 and bvh.count[leaf].sum() == len(T)
    inner = np.flatnonzero(~leaf)
    assert np.array_equal(bvh.left[inner], inner + 1)
    # children's boxes inside the parent's, ranges split the parent's
    for nd in inner:
        l, r = bvh.left[nd], bvh.right[nd]
        assert bvh.start[l] == bvh.start[nd] and bvh.start[r] == bvh.start[nd] + bvh.count[l]
        assert bvh.count[l] + bvh.count[r] == bvh.count[nd]
        for c in (l, r):
            assert np.all(bvh.box[c, 0] >= bvh.box[nd, 0]) and np.all(bvh.box[c, 1] <= bvh.box[nd, 1])
    # a closed mesh: the root patch has no boundary
    assert bvh.bptr[1] == 0


def test_pseudonormals_on_a_cube():
    """Sign at the features where face normals alone fail: just outside a cube's edges and
    corners, and just inside them."""
    m = trimesh.creation.box(extents=(0.02, 0.02, 0.02))
    V, T = np.ascontiguousarray(m.vertices), np.ascontiguousarray(m.faces, np.int64)
    bvh = BVH.build(V, T)
    c = np.array([[1, 1, 1], [1, 1, 0], [1, 0, 0], [-1, 1, -1], [0, -1, 1]], float) * 0.01
    out = c * (1 + 1e-6)
    inn = c * (1 - 1e-6)
    assert np.all(bvh.signed_distance(out)[0] > 0)
    assert np.all(bvh.signed_distance(inn)[0] < 0)
    # exactly on a corner: phi = 0 and the gradient is the (unit) vertex pseudonormal
    phi, g, _, _ = bvh.signed_distance(c[:1])
    assert phi[0] == 0 and np.allclose(g[0], np.ones(3) / np.sqrt(3), atol=1e-12)


def test_bad_inputs():
    V, T = jittered_icosphere(subdivisions=1)
    with pytest.raises(ValueError):
        BVH.build(V, T[:0])
    with pytest.raises(ValueError):
        BVH.build(V, T + len(V))
    bvh = BVH.build(V, T)
    with pytest.raises(ValueError):
        bvh.refit(V[:-1])
    with pytest.raises(ValueError):
        bvh.closest(np.zeros((2, 2)))
    q, d, t = bvh.closest(np.zeros((0, 3)))
    assert q.shape == (0, 3) and d.shape == (0,) and t.shape == (0,)


@pytest.mark.slow
def test_humerus_against_brute_force():
    from conftest import SAMPLE

    from muscle_cli.io.meshes import read_surface

    h = read_surface(SAMPLE / "humerus.obj")
    V, T = h.vertices, h.triangles
    bvh = BVH.build(V, T)
    P = probes(V, 800, seed=18, pad=0.1)
    phi, _, _, _ = bvh.signed_distance(P)
    _, db, _ = brute_closest(P, V, T)
    assert np.abs(np.abs(phi) - db).max() <= 1e-12
    w = brute_winding(P, V, T)
    assert np.array_equal((phi < 0)[db > 1e-9], (w > 0.5)[db > 1e-9])
