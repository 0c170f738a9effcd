"""Penalty contact on embedded points: derivatives, and a block pressed onto a plane stays out."""

from __future__ import annotations

import numpy as np
import pytest
from meshgen import box_tets

from muscle_cli.fem.contact import ContactTerm
from muscle_cli.fem.integrate import ElementGroup, Solver, SolverOptions
from muscle_cli.fem.materials import element_params, material_id


class Plane:
    """phi = z - z0 (negative below): exact gradient, so Gauss-Newton is the exact Hessian."""

    def __init__(self, z0):
        self.z0 = z0

    def phi_grad(self, P):
        g = np.zeros_like(P)
        g[:, 2] = 1.0
        return P[:, 2] - self.z0, g


class Sphere:
    def __init__(self, c, r):
        self.c, self.r = np.asarray(c, float), r

    def phi_grad(self, P):
        d = P - self.c
        n = np.linalg.norm(d, axis=1)
        return n - self.r, d / n[:, None]


def _embedded(X, T, rng, k=40):
    """k random points inside random tets: their tets and barycentric weights."""
    tet = rng.integers(0, len(T), size=k)
    w = rng.dirichlet(np.ones(4), size=k)
    return tet, w


@pytest.mark.parametrize("collider", [Plane(0.02), Sphere([0.05, 0.05, -0.03], 0.06)])
def test_contact_gradient_matches_finite_differences(collider):
    X, T = box_tets(2, 2, 2, size=(0.1, 0.1, 0.1))
    rng = np.random.default_rng(0)
    tet, w = _embedded(X, T, rng)
    term = ContactTerm(T, tet, w, [collider], offset=0.003, stiffness=700.0, damping=0.01, h=0.01)
    x = X + rng.normal(scale=0.002, size=X.shape)
    term.begin_step(X, 0.01)
    term.begin_iteration(x, 0.0)
    g = np.zeros_like(x)
    e, blocks = term.add(x, g, np.zeros((len(x), 3, 3)))
    assert term.active_count > 5 and e == pytest.approx(term.energy(x), rel=1e-14)
    # central differences with step 1e-7 m: truncation ~ (1e-7)^2 * |third derivative|, round-off
    # ~ 1e-16 * E / 1e-7; both far below 1e-6 of the gradient's scale
    fd = np.zeros_like(x)
    eps = 1e-7
    for i in range(len(x)):
        for d in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, d] += eps
            xm[i, d] -= eps
            fd[i, d] = (term.energy(xp) - term.energy(xm)) / (2 * eps)
    assert np.max(np.abs(fd - g)) < 1e-6 * np.max(np.abs(g))
    if isinstance(collider, Plane):
        # the plane's normal is constant: the Gauss-Newton Hessian is exact
        n = len(x)
        H = np.zeros((3 * n, 3 * n))
        for tidx, B in blocks:
            for t_, b in zip(tidx, B):
                dofs = (3 * T[t_][:, None] + np.arange(3)).ravel()
                H[np.ix_(dofs, dofs)] += b
        v = rng.normal(size=3 * n)
        gp, gm = np.zeros_like(x), np.zeros_like(x)
        term.add((x.ravel() + 1e-7 * v).reshape(-1, 3), gp, np.zeros((n, 3, 3)))
        term.add((x.ravel() - 1e-7 * v).reshape(-1, 3), gm, np.zeros((n, 3, 3)))
        Hv = (gp - gm).ravel() / 2e-7
        # valid while no vertex crosses the hull within +-1e-7 m (none does for this seed)
        assert np.max(np.abs(Hv - H @ v)) < 1e-5 * np.max(np.abs(H @ v))


def test_block_pressed_onto_plane_stays_within_offset():
    """A soft block whose top is driven 2 cm down towards a rigid floor: the embedded bottom
    points stop at the offset hull (minus what the penalty lets through)."""
    X, T = box_tets(3, 3, 2, size=(0.06, 0.06, 0.04), origin=(0, 0, 0.01))
    top = np.flatnonzero(X[:, 2] > 0.05 - 1e-9)
    bottom_nodes = np.flatnonzero(X[:, 2] < 0.01 + 1e-9)
    # embed the bottom nodes themselves (weight 1 on the node in one of its tets)
    tet = np.array([np.flatnonzero((T == i).any(axis=1))[0] for i in bottom_nodes])
    w = (T[tet] == bottom_nodes[:, None]).astype(float)
    term = ContactTerm(T, tet, w, [Plane(0.0)], offset=0.002, stiffness=2e4, damping=0.0)

    def targets(t):
        out = X[top].copy()
        out[:, 2] -= 0.02 * min(t / 0.2, 1.0)
        return out

    s = Solver(X, T, [ElementGroup(0, len(T), material_id("fixed_corotated"),
                                   element_params(len(T), "fixed_corotated", 2e4, 0.3))], 1000.0,
               SolverOptions(dt=0.01, newton=8, damping_stiffness=0.02), hard_nodes=top, hard_targets=targets,
               terms=[term])
    for _ in range(40):
        st = s.step()
    z = s.x[bottom_nodes, 2]
    # without contact the bottom would sink to -0.01 m; with it the points sit near the hull:
    # above 0 (no penetration) and within 1 mm under the 2 mm offset (penalty compliance)
    assert z.min() > 0.0 and z.min() < 0.002 and z.max() < 0.0025, (z.min(), z.max())
    assert st.converged and st.inverted == 0


def _brute(term, x):
    """Energy and gradient of the contact term by querying every eligible vertex exactly
    (the definition the lazy evaluation must reproduce)."""
    p = np.einsum("kj,kjd->kd", term.w, x[term.nodes])
    e = 0.0
    grad = np.zeros_like(x)
    for ci, col in enumerate(term.colliders):
        idx = term.facts[ci].elig
        phi, g = col.phi_grad(p[idx])
        pen = np.maximum(term.delta - phi, 0.0)
        e += 0.5 * term.k * float(pen @ pen)
        f = -term.k * pen[:, None] * g
        np.add.at(grad, term.nodes[idx].ravel(), (term.w[idx][:, :, None] * f[:, None, :]).reshape(-1, 3))
    return e, grad


def test_lazy_contact_equals_querying_every_vertex():
    """Over a random walk of a cage against a static BVH surface, a keyed (moving) bone SDF and
    another body's deforming surface, the contact energy and gradient at every evaluation (step
    starts and trial points) equal those of querying every render vertex, while only a fraction
    of the vertices is queried."""
    import trimesh

    from muscle_cli.fem.colliders import DeformingSurfaceCollider, SDFCollider, SurfaceCollider
    from muscle_cli.geometry.bvh import BVH
    from muscle_cli.geometry.sdf import GridSDF
    from muscle_cli.io.constraints import Key

    X, T = box_tets(4, 4, 4, size=(0.08, 0.08, 0.08))
    rng = np.random.default_rng(3)
    tet, w = _embedded(X, T, rng, k=3000)
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    Vb, Tb = np.asarray(ball.vertices), np.asarray(ball.faces, dtype=np.int64)
    static = SurfaceCollider(BVH.build(Vb + [0.09, 0.04, 0.04], Tb), Vb + [0.09, 0.04, 0.04])
    sdf = GridSDF.build(Vb, Tb, 0.002, 0.01)
    keys = [Key(0.0, np.array([0.04, 0.04, -0.035]), np.array([1.0, 0, 0, 0])),
            Key(0.3, np.array([0.04, 0.04, 0.0]), np.array([np.cos(0.2), np.sin(0.2), 0, 0]))]
    bone = SDFCollider(sdf, keys, pivot=np.zeros(3))
    # another body: the ball's vertices are nodes of the same solve (appended to the cage's)
    n0 = len(X)
    other_nodes = np.repeat((n0 + np.arange(len(Vb)))[:, None], 4, axis=1)
    other_w = np.tile([1.0, 0.0, 0.0, 0.0], (len(Vb), 1))
    x = np.concatenate([X, Vb + [0.04, -0.03, 0.04]])
    moving = DeformingSurfaceCollider(other_nodes, other_w, Tb, x)
    exclude = [None, rng.random(len(tet)) < 0.2, None]    # some vertices never touch the bone
    term = ContactTerm(T, tet, w, [static, bone, moving], offset=0.002, stiffness=1000.0, exclude=exclude)
    assert len(term.facts[1].elig) < len(tet)
    evaluations = 0
    for step in range(30):
        t1 = 0.01 * (step + 1)
        term.begin_step(x, 0.01, t1)
        for _trial in range(3):
            xt = x.copy()
            xt[:n0] += rng.normal(scale=4e-4, size=(n0, 3))     # trial points of the step
            g = np.zeros_like(x)
            e, _ = term.add(xt, g, None)
            eb, gb = _brute(term, xt)
            # the same nonzero terms summed in another order: equal to rounding (1e-12 relative)
            assert e == pytest.approx(eb, rel=1e-12, abs=1e-300)
            assert np.max(np.abs(g - gb)) <= 1e-12 * max(np.max(np.abs(gb)), 1e-300)
            assert term.energy(xt) == pytest.approx(eb, rel=1e-12, abs=1e-300)
            evaluations += 2
        # the step taken: the cage jitters and drifts, the other body drifts and breathes (a
        # surface that stays a surface: random motion of its vertices would tangle it)
        x = x.copy()
        x[:n0] += [0.0, 0.0, 0.0008] + rng.normal(scale=3e-4, size=(n0, 3))
        c = x[n0:].mean(axis=0)
        x[n0:] = c + [0.0, 0.0006, 0.0] + (x[n0:] - c) * (1.0 + 0.01 * np.sin(step))
    assert term.active_count > 20                          # the walk does reach all three
    brute_queries = evaluations * sum(len(f.elig) for f in term.facts)
    # laziness: about 5 % of the brute-force queries here (74,695 of 1,508,760); 25 % leaves room
    # for any change of the walk while failing if vertices were queried wholesale
    assert term.queries < 0.25 * brute_queries, (term.queries, brute_queries)


def _ramped_term(ramp=0.2):
    """A box cage with random embedded points against the plane z = 0.05: about half of the
    points start inside the 3 mm hull (some inside the plane's solid too)."""
    X, T = box_tets(2, 2, 2, size=(0.1, 0.1, 0.1))
    rng = np.random.default_rng(1)
    tet, w = _embedded(X, T, rng, k=60)
    term = ContactTerm(T, tet, w, [Plane(0.05)], offset=0.003, stiffness=700.0, h=0.01, ramp=ramp, x0=X)
    return X, T, rng, term


def test_ramp_starts_each_inside_vertex_on_its_own_hull():
    """At the start, a vertex that starts inside the hull has its own offset equal to its phi
    (no force); the offsets grow by smoothstep to the hull's and stay there; the start-inside
    figures are those of the points."""
    X, T, rng, term = _ramped_term()
    p0 = term.points(X)
    phi0 = p0[:, 2] - 0.05
    inside = phi0 < 0.003
    assert 10 < inside.sum() < 50
    si = term.start_inside[0]
    assert si["vertices"] == inside.sum()
    assert si["max_depth_in_hull_m"] == pytest.approx(0.003 - phi0.min(), rel=1e-14)
    assert si["max_depth_m"] == pytest.approx(max(0.0, -phi0.min()), rel=1e-14)
    term.begin_step(X, 0.01, 0.0)             # a step ending at t0: the offsets are the start phis
    g = np.zeros_like(X)
    e, _ = term.add(X, g, None)
    # every start-inside vertex sits exactly on its hull: no energy, no force (the offsets are
    # the phis themselves, so pen = phi - phi = 0 exactly)
    assert e == 0.0 and not np.any(g)
    f = term.facts[0]
    for t1, s in ((0.05, 0.15625), (0.1, 0.5), (0.2, 1.0), (0.7, 1.0)):
        # smoothstep 3u^2 - 2u^3 at u = t / 0.2: 0.15625 at u = 1/4, 1/2 at the middle, 1 at the end
        assert term.ramp_fraction(t1) == pytest.approx(s, rel=1e-15)
        term.begin_step(X, 0.01, t1)
        want = np.where(inside, phi0 + (0.003 - phi0) * s, 0.003)
        assert np.allclose(f.dv, want, rtol=0, atol=1e-17)   # the same formula: rounding only
    assert np.all(f.dv == 0.003)                 # after the ramp: exactly the hull's offset


def test_ramp_zero_is_the_plain_penalty_bit_for_bit():
    """ramp = 0 and a finished ramp give the same energy and gradient, to the bit, as the plain
    term (every offset is the hull's: the same arithmetic)."""
    X, T, rng, plain = _ramped_term(ramp=0.0)
    _, _, _, ramped = _ramped_term(ramp=0.2)
    x = X + rng.normal(scale=0.002, size=X.shape)
    plain.begin_step(X, 0.01, 0.5)
    ramped.begin_step(X, 0.01, 0.5)
    for t in (plain, ramped):
        t.begin_iteration(x, 0.5)
    g1, g2 = np.zeros_like(x), np.zeros_like(x)
    e1, b1 = plain.add(x, g1, None)
    e2, b2 = ramped.add(x, g2, None)
    assert e1 == e2 and np.array_equal(g1, g2)
    assert all(np.array_equal(a[1], b[1]) for a, b in zip(b1, b2))
    assert plain.start_inside[0]["vertices"] == 0      # ramp 0: nothing eased out


def test_ramped_contact_derivatives_match_finite_differences():
    """Mid-ramp (per-vertex offsets between the start phis and the hull's), the gradient is the
    energy's and, against a plane, the Gauss-Newton Hessian is exact."""
    X, T, rng, term = _ramped_term()
    term.begin_step(X, 0.01, 0.07)
    f = term.facts[0]
    assert np.any((f.dv > f.phi0.min()) & (f.dv < 0.003))    # offsets really between
    x = X + rng.normal(scale=0.002, size=X.shape)
    term.begin_iteration(x, 0.07)
    g = np.zeros_like(x)
    e, blocks = term.add(x, g, None)
    assert term.active_count > 5 and e == pytest.approx(term.energy(x), rel=1e-14)
    # central differences with step 1e-7 m, as in the unramped test: the energy is quadratic in
    # x between activations, so the truncation error is round-off (~1e-16 E / 1e-7), far below
    # 1e-6 of the gradient's scale
    fd = np.zeros_like(x)
    eps = 1e-7
    for i in range(len(x)):
        for d in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, d] += eps
            xm[i, d] -= eps
            fd[i, d] = (term.energy(xp) - term.energy(xm)) / (2 * eps)
    assert np.max(np.abs(fd - g)) < 1e-6 * np.max(np.abs(g))
    n = len(x)
    H = np.zeros((3 * n, 3 * n))
    for tidx, B in blocks:
        for t_, b in zip(tidx, B):
            dofs = (3 * T[t_][:, None] + np.arange(3)).ravel()
            H[np.ix_(dofs, dofs)] += b
    v = rng.normal(size=3 * n)
    gp, gm = np.zeros_like(x), np.zeros_like(x)
    term.add((x.ravel() + 1e-7 * v).reshape(-1, 3), gp, None)
    term.add((x.ravel() - 1e-7 * v).reshape(-1, 3), gm, None)
    Hv = (gp - gm).ravel() / 2e-7
    # the gradient is linear in x while no vertex crosses its offset within +-1e-7 m (none does
    # for this seed): the difference is round-off of the gradient (~1e-16 |g| / 1e-7)
    assert np.max(np.abs(Hv - H @ v)) < 1e-5 * np.max(np.abs(H @ v))


def test_ramp_needs_the_start_and_a_time():
    X, T = box_tets(1, 1, 1, size=(0.1, 0.1, 0.1))
    tet, w = np.array([0]), np.array([[0.25, 0.25, 0.25, 0.25]])
    with pytest.raises(ValueError, match="ramp > 0 needs the initial positions x0"):
        ContactTerm(T, tet, w, [Plane(0.0)], offset=0.001, stiffness=10.0, ramp=0.1)
    with pytest.raises(ValueError, match="ramp: expected a time >= 0 s, got -1"):
        ContactTerm(T, tet, w, [Plane(0.0)], offset=0.001, stiffness=10.0, ramp=-1.0, x0=X)


def _two_balls():
    """Two closed icospheres (r 30 mm) whose centres are 36 mm apart: one surface that
    intersects itself, like a scan mesh's overlapping sheets; inside is the union."""
    import trimesh

    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    V0, T0 = np.asarray(ball.vertices), np.asarray(ball.faces, dtype=np.int64)
    c = np.array([[0.0, 0.0, 0.0], [0.036, 0.0, 0.0]])
    return np.concatenate([V0 + c[0], V0 + c[1]]), np.concatenate([T0, T0 + len(V0)]), c


def test_surface_collider_signs_a_self_intersecting_surface_by_winding_number():
    """Inside the union of two overlapping balls, near the sheet of one that lies inside the
    other, the closest feature's pseudonormal says "outside"; the collider's sign must say
    inside there, as the analytic union does."""
    from muscle_cli.fem.colliders import SurfaceCollider
    from muscle_cli.geometry.bvh import BVH

    V, T, c = _two_balls()
    bvh = BVH.build(V, T)
    col = SurfaceCollider(bvh, V)
    rng = np.random.default_rng(5)
    P = np.column_stack([rng.uniform(-0.035, 0.071, 20000), rng.uniform(-0.035, 0.035, (20000, 2))])
    r = np.min(np.linalg.norm(P[:, None, :] - c[None], axis=2), axis=1)
    # the facets lie within the sagitta of the sphere (r (1 - cos(edge/r)), ~0.03 mm at
    # subdivision 4) of the true sphere: points 0.2 mm off every true surface are classified
    # unambiguously by the analytic union
    d_surf = np.min(np.abs(np.linalg.norm(P[:, None, :] - c[None], axis=2) - 0.03), axis=1)
    P, r = P[d_surf > 2e-4], r[d_surf > 2e-4]
    inside = r < 0.03
    pseudo, _, _, _ = bvh.signed_distance(P)
    assert np.sum((pseudo < 0) != inside) > 500      # the pseudonormal sign fails here...
    phi, g = col.phi_grad(P)
    assert np.array_equal(phi < 0, inside)           # ...the winding number does not
    assert np.array_equal(np.abs(phi), np.abs(pseudo))   # the same distance
    # the gradient is the unit direction of steepest increase: +(P - Q)/|P - Q| outside
    assert np.allclose(np.linalg.norm(g, axis=1), 1.0, atol=1e-12)


def test_contact_on_a_self_intersecting_surface_equals_querying_every_vertex():
    """The lazy term's cached winding signs give, at every evaluation of a random walk through
    the two balls' overlap, the energy and gradient of querying every vertex exactly; and
    winding numbers are computed for a small share of the queries (the cache works)."""
    from muscle_cli.fem.colliders import SurfaceCollider
    from muscle_cli.geometry.bvh import BVH

    V, T, _ = _two_balls()
    col = SurfaceCollider(BVH.build(V, T), V)
    calls, counting = [], [True]    # winding numbers the term asks for (not the brute force's)
    wsign = col.winding_sign
    col.winding_sign = lambda P: (counting[0] and calls.append(len(P)), wsign(P))[1]
    X, T4 = box_tets(3, 3, 3, size=(0.012, 0.012, 0.012))
    X = X + [0.012, -0.006, 0.018]     # straddles the inner sheets near the balls' rim circle
    rng = np.random.default_rng(8)
    tet, w = _embedded(X, T4, rng, k=2000)
    term = ContactTerm(T4, tet, w, [col], offset=0.002, stiffness=1000.0)
    x = X.copy()
    for _step in range(20):
        term.begin_step(x, 0.01)
        for _ in range(3):
            xt = x + rng.normal(scale=2e-4, size=x.shape)
            g = np.zeros_like(x)
            e, _ = term.add(xt, g, None)
            counting[0] = False
            eb, gb = _brute(term, xt)
            counting[0] = True
            # the same nonzero terms summed in another order: equal to rounding
            assert e == pytest.approx(eb, rel=1e-12, abs=1e-300)
            assert np.max(np.abs(g - gb)) <= 1e-12 * max(np.max(np.abs(gb)), 1e-300)
        x = x + [0.0, 0.0, -0.0005] + rng.normal(scale=1e-4, size=x.shape)
    assert term.active_count > 50
    # winding numbers for 18 % of the queried points (21,011 of 117,992: a vertex's sign stays
    # valid while it moves less than its distance to the surface); 0.6 fails if it were every
    # query (brute-force signing) while leaving room for another walk
    assert 0 < sum(calls) < 0.6 * term.queries, (sum(calls), term.queries)


def test_penetration_splits_colliding_and_excluded_vertices():
    """place reports the depth of the vertices that collide with a muscle apart from its
    attachments' (excluded from it): against the plane z = 0.05, the deepest vertex of each set
    is its own min of z - 0.05, computed here from the embedded points directly."""
    X, T = box_tets(2, 2, 2, size=(0.1, 0.1, 0.1))
    rng = np.random.default_rng(4)
    tet, w = _embedded(X, T, rng, k=80)
    ex = rng.random(80) < 0.3
    term = ContactTerm(T, tet, w, [Plane(0.05), Plane(-1.0)], offset=0.003, stiffness=700.0, exclude=[ex, None])
    z = np.einsum("kj,kj->k", w, X[T[tet]][:, :, 2])
    depth = lambda m: max(0.0, float(-(z[m] - 0.05).min()))
    assert depth(ex) > 0 and depth(~ex) > 0 and depth(ex) != depth(~ex)   # both sets reach inside
    # 1e-15 m: the same embedded points summed in another order (numba vs einsum), ~1e-17 m apart
    assert term.penetration(X, "colliding")[0] == pytest.approx(depth(~ex), abs=1e-15)
    assert term.penetration(X, "excluded")[0] == pytest.approx(depth(ex), abs=1e-15)
    assert term.penetration(X)[0] == pytest.approx(max(depth(ex), depth(~ex)), abs=1e-15)
    assert term.penetration(X, "excluded")[1] == 0.0 and term.penetration(X, "colliding")[1] == 0.0  # none; outside
    with pytest.raises(ValueError, match="which"):
        term.penetration(X, "some")
