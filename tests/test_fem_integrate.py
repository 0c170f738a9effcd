"""Known answers for the shared integrator: VEGA's linearised equations, beam theory, bar modes,
momentum, damping, substep recovery and failure reporting."""

from __future__ import annotations

import math

import numpy as np
import pytest

from meshgen import box_tets
from muscle_cli.fem import kernels as K
from muscle_cli.fem.integrate import ElementGroup, Solver, SolverError, SolverOptions
from muscle_cli.fem.materials import element_params, lumped_mass, material_id, rest_state


def _solver(X, T, mat="stvk", E=1e5, nu=0.3, rho=1000.0, hard=None, targets=None, **kw):
    params = element_params(len(T), mat, E, nu)
    opts = SolverOptions(**kw)
    return Solver(X, T, [ElementGroup(0, len(T), material_id(mat), params)], rho, opts,
                  hard_nodes=hard, hard_targets=targets)


def _dense_K_and_f(X, T, x, mat, params):
    Dm_inv, vol = rest_state(X, T)
    _, g, H = K.element_terms(x, T, Dm_inv, vol, mat, params, want_hessian=True, project=False, parallel=False)
    n = len(X)
    Kd = np.zeros((3 * n, 3 * n))
    f = np.zeros(3 * n)
    for e, tet in enumerate(T):
        dofs = (3 * tet[:, None] + np.arange(3)).ravel()
        Kd[np.ix_(dofs, dofs)] += H[e]
        f[dofs] += g[e]
    return Kd, f, vol


@pytest.mark.parametrize("moving", [False, True])
def test_newton1_equals_vega_implicit_backward_euler(moving):
    """(M + h D + h^2 K) dv = h (f_ext - f_int - D v - h K v), D = alpha M + beta K, written
    densely from REFERENCES.md; constrained DOFs prescribed (VEGA: dv = 0 on fixed DOFs)."""
    X, T = box_tets(3, 1, 1, size=(0.3, 0.1, 0.1))
    rng = np.random.default_rng(4)
    x0 = X + rng.normal(scale=0.004, size=X.shape)
    v0 = rng.normal(scale=0.05, size=X.shape)
    fixed = np.flatnonzero(X[:, 0] < 1e-9)
    h, alpha, beta, rho = 0.01, 0.3, 0.02, 1000.0
    shift = np.array([0.002, -0.001, 0.003]) if moving else np.zeros(3)
    mat = K.STVK
    params = element_params(len(T), "stvk", 2e5, 0.35)
    s = Solver(X, T, [ElementGroup(0, len(T), mat, params)], rho,
               SolverOptions(dt=h, newton=1, damping_mass=alpha, damping_stiffness=beta),
               hard_nodes=fixed, hard_targets=lambda t: x0[fixed] + shift, x0=x0, v0=v0)
    s.x[fixed] = x0[fixed]
    s.step()

    Kd, fint, vol = _dense_K_and_f(X, T, x0, mat, params)
    Md = np.diag(np.repeat(lumped_mass(T, vol, rho, len(X)), 3))
    D = alpha * Md + beta * Kd
    Amat = Md + h * D + h * h * Kd
    v = v0.ravel()
    rhs = h * (-fint - D @ v - h * Kd @ v)
    c = (3 * fixed[:, None] + np.arange(3)).ravel()
    f = np.setdiff1d(np.arange(3 * len(X)), c)
    dv = np.zeros(3 * len(X))
    # prescribed constrained velocity change: the hard nodes move by `shift` during the step
    dv[c] = (np.tile(shift, len(fixed)) / h) - v[c]
    dv[f] = np.linalg.solve(Amat[np.ix_(f, f)], rhs[f] - Amat[np.ix_(f, c)] @ dv[c])
    x1 = x0.ravel() + h * (v + dv)
    # both are one linear solve of the same equations; differences are round-off of a
    # system with condition ~1e4: 1e-12 relative to the motion is far above it
    motion = np.max(np.abs(x1 - x0.ravel()))
    assert np.max(np.abs(s.x.ravel() - x1)) < 1e-10 * motion
    assert np.allclose(s.v.ravel(), v + dv, rtol=0, atol=1e-9 * np.max(np.abs(v + dv)))


def _timoshenko_tip(F, L, w, t, E, nu):
    I = w * t ** 3 / 12.0
    G = E / (2 * (1 + nu))
    return F * L ** 3 / (3 * E * I) + F * L / (5.0 / 6.0 * G * w * t)


def _cantilever_errors(levels):
    """Quasistatic corotational cantilever (1 m x 0.1 m x 0.1 m, E = 1 MPa, nu = 0) under a small
    tip load: relative tip-deflection error against Timoshenko beam theory (Euler-Bernoulli
    F L^3/(3EI) plus 0.6% shear) for each (nx, n_thickness) mesh level."""
    L, w, t, E, nu = 1.0, 0.1, 0.1, 1e6, 0.0
    F = 0.025  # ~1 mm deflection: the linear regime, where beam theory holds
    ref = _timoshenko_tip(F, L, w, t, E, nu)
    errs = []
    for nx, ny in levels:
        X, T = box_tets(nx, ny, ny, size=(L, w, t))
        fixed = np.flatnonzero(X[:, 0] < 1e-12)
        tip = np.flatnonzero(X[:, 0] > L - 1e-12)
        s = _solver(X, T, "corotational", E=E, nu=nu, hard=fixed, targets=lambda _t, f=fixed, X=X: X[f],
                    quasistatic=True, newton=8, dt=1.0, tol=1e-10)
        s.f_ext[tip, 2] = -F / len(tip)
        st = s.step()
        assert st.converged
        delta = -(s.x[tip, 2] - X[tip, 2]).mean()
        errs.append(abs(delta - ref) / ref)
    rates = [math.log(errs[i] / errs[i + 1]) / math.log(2.0) for i in range(len(errs) - 1)]
    return errs, rates


def test_cantilever_tip_deflection_converges_to_beam_theory():
    """Linear tets lock in bending: measured errors 73%, 41%, 15.0% (and 4.2% at 64x16x16 in the
    slow test), observed rates 0.83, 1.45 (then 1.82), rising to the asymptotic O(h^2). A bug in
    the kernels or the assembly breaks this sequence (wrong stiffness: wrong limit; wrong
    assembly: no convergence)."""
    errs, rates = _cantilever_errors(((8, 2), (16, 4), (32, 8)))
    assert errs[0] > errs[1] > errs[2]
    assert rates[1] > rates[0] > 0.6 and rates[1] > 1.3, (errs, rates)
    assert errs[2] < 0.16, errs


@pytest.mark.slow
def test_cantilever_asymptotic_rate():
    errs, rates = _cantilever_errors(((16, 4), (32, 8), (64, 16)))
    # second order in h asymptotically; 1.82 measured at this pair
    assert 1.6 < rates[-1] < 2.4, (errs, rates)
    assert errs[-1] < 0.05, errs


def test_fixed_free_bar_first_longitudinal_mode():
    """f = sqrt(E/rho)/(4L) for a fixed-free bar (nu = 0), measured from the free vibration."""
    L, E, rho = 1.0, 1e6, 1000.0
    X, T = box_tets(24, 1, 1, size=(L, 0.05, 0.05))
    fixed = np.flatnonzero(X[:, 0] < 1e-12)
    tip = np.flatnonzero(X[:, 0] > L - 1e-12)
    f_exact = math.sqrt(E / rho) / (4 * L)
    period = 1.0 / f_exact
    dt = period / 200.0
    s = _solver(X, T, "corotational", E=E, nu=0.0, rho=rho, hard=fixed, targets=lambda _t: X[fixed],
                dt=dt, newton=6, tol=1e-9)
    s.x[:, 0] += 1e-3 * np.sin(0.5 * np.pi * X[:, 0] / L)   # first mode shape, 1 mm at the tip
    u, times = [], []
    for _ in range(int(2.2 * period / dt)):
        s.step()
        u.append(s.x[tip, 0].mean() - L)
        times.append(s.t)
    u = np.array(u)
    times = np.array(times)
    # downward zero crossings, linearly interpolated
    i = np.flatnonzero((u[:-1] > 0) & (u[1:] <= 0))
    tc = times[i] + (times[i + 1] - times[i]) * u[i] / (u[i] - u[i + 1])
    f_meas = 1.0 / np.mean(np.diff(tc)) if len(tc) > 1 else 1.0 / (4 * (tc[0] - 0) / 1)
    # 24 linear elements with lumped mass and Backward Euler at 200 steps/period: within 3%
    assert abs(f_meas - f_exact) / f_exact < 0.03, (f_meas, f_exact)


def test_linear_momentum_conserved_without_constraints():
    X, T = box_tets(3, 2, 2, size=(0.2, 0.1, 0.1))
    rng = np.random.default_rng(1)
    v0 = rng.normal(scale=0.3, size=X.shape)
    s = _solver(X, T, "neohookean", dt=0.005, newton=8, tol=1e-10)
    s.v = v0.copy()
    m = s.mass_nodes
    p0 = (m[:, None] * v0).sum(axis=0)
    for _ in range(20):
        st = s.step()
        assert st.converged
    p = (m[:, None] * s.v).sum(axis=0)
    # internal forces sum to zero per element: momentum is conserved to round-off of
    # 20 steps of |p| ~ 0.01 kg m/s
    assert np.max(np.abs(p - p0)) < 1e-12 * max(np.max(np.abs(p0)), 1e-3) * 100


def test_damping_makes_energy_decay_monotonically():
    X, T = box_tets(8, 1, 1, size=(0.4, 0.05, 0.05))
    fixed = np.flatnonzero(X[:, 0] < 1e-12)
    s = _solver(X, T, "stvk", E=2e5, hard=fixed, targets=lambda _t: X[fixed], dt=0.005, newton=8,
                damping_stiffness=0.01, damping_mass=0.5, tol=1e-9)
    s.x[:, 2] += 0.02 * (X[:, 0] / 0.4) ** 2
    energies = []
    for _ in range(60):
        st = s.step()
        energies.append(st.elastic_energy + st.kinetic_energy)
    e = np.array(energies)
    assert np.all(np.diff(e) < 0), np.diff(e).max()
    assert e[-1] < 0.2 * e[0]


def test_hard_nodes_follow_manipulator_exactly():
    X, T = box_tets(4, 1, 1, size=(0.2, 0.05, 0.05))
    fixed = np.flatnonzero(X[:, 0] < 1e-12)
    tip = np.flatnonzero(X[:, 0] > 0.2 - 1e-12)
    hard = np.concatenate([fixed, tip])

    def targets(t):
        out = X[hard].copy()
        out[len(fixed):, 0] += 0.02 * min(t / 0.1, 1.0)
        return out

    s = _solver(X, T, "fixed_corotated", hard=hard, targets=targets, dt=0.01, newton=6)
    for _ in range(12):
        s.step()
    assert np.array_equal(s.x[hard], targets(s.t))


@pytest.mark.parametrize("newton", [1, 4])
def test_reusing_the_last_element_evaluation_changes_nothing(newton, monkeypatch):
    """A step ends by evaluating the element terms at its end state (its energy), which the
    next step starts from: the trajectory is bitwise that of evaluating them afresh."""
    X, T = box_tets(4, 1, 1, size=(0.2, 0.05, 0.05))
    hard = np.flatnonzero(X[:, 0] < 1e-12)
    tip = np.flatnonzero(X[:, 0] > 0.2 - 1e-12)

    def run():
        s = _solver(X, T, "stvk", hard=np.concatenate([hard, tip]), dt=0.01, newton=newton, damping_stiffness=0.01,
                    targets=lambda t: np.concatenate([X[hard], X[tip] + [0.03 * min(t / 0.1, 1.0), 0.01 * t, 0]]))
        out = [(s.step(), s.x.copy()) for _ in range(15)]
        return s, out

    s1, a = run()
    monkeypatch.setattr(Solver, "_keep_elements", lambda self, *args: None)
    s2, b = run()
    # with Newton iterations the end energy comes from the last line search instead
    assert (s1._el_kept is not None) == (newton == 1) and s2._el_kept is None
    for (st1, x1), (st2, x2) in zip(a, b):
        assert np.array_equal(x1, x2)
        assert st1.elastic_energy == st2.elastic_energy and st1.iterations == st2.iterations


def test_at_rest_stays_at_rest():
    X, T = box_tets(3, 2, 2, size=(0.2, 0.1, 0.1))
    fixed = np.flatnonzero(X[:, 0] < 1e-12)
    s = _solver(X, T, "stvk", hard=fixed, targets=lambda _t: X[fixed], dt=0.01, newton=4, damping_stiffness=0.01)
    for _ in range(5):
        st = s.step()
    assert np.max(np.abs(s.x - X)) < 1e-12 and st.iterations == 1 and st.converged


def test_failure_is_reported_with_time_and_never_nan():
    X, T = box_tets(2, 1, 1, size=(0.1, 0.05, 0.05))

    class Poison:
        name = "poison"

        def begin_iteration(self, x, t):
            pass

        def energy(self, x):
            return float("nan")

        def add(self, x, grad, nb):
            grad[0, 0] += float("nan")
            return float("nan"), []

    s = _solver(X, T, "stvk", dt=0.01, newton=4)
    s.terms.append(Poison())
    x_before = s.x.copy()
    with pytest.raises(SolverError, match=r"step to t=0\.00125 s failed after 3 halvings of dt: non-finite forces"):
        s.step()
    assert np.array_equal(s.x, x_before) and np.all(np.isfinite(s.x))


def test_large_prescribed_jump_recovers_with_substeps():
    """A hard end yanked 40% of the bar length in one step: Newton with a small iteration cap
    does not converge at full dt, halving does."""
    X, T = box_tets(6, 1, 1, size=(0.3, 0.05, 0.05))
    fixed = np.flatnonzero(X[:, 0] < 1e-12)
    tip = np.flatnonzero(X[:, 0] > 0.3 - 1e-12)
    hard = np.concatenate([fixed, tip])

    def targets(t):
        out = X[hard].copy()
        out[len(fixed):, 2] += 0.12 * min(t / 0.01, 1.0)
        return out

    s = _solver(X, T, "fixed_corotated", hard=hard, targets=targets, dt=0.01, newton=3, tol=1e-8)
    st = s.step()
    assert st.substeps > 1 and st.inverted == 0
    assert np.array_equal(s.x[hard], targets(0.01))
