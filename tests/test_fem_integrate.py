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
    densely from docs/REFERENCES.md "Time integration"; constrained DOFs prescribed (VEGA: dv = 0 on fixed DOFs)."""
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


# -- rest: the lowest natural frequency and the settle criterion ------------------------------
def _bar(E=1e5, rho=1000.0, scale=1.0, **kw):
    X, T = box_tets(6, 1, 1, size=(0.3 * scale, 0.05 * scale, 0.05 * scale))
    fixed = np.flatnonzero(X[:, 0] < 1e-12)
    return X, T, fixed, _solver(X, T, "stvk", E=E, rho=rho, hard=fixed, targets=lambda _t: X[fixed], **kw)


def _discrete_lowest(s):
    """The lowest sqrt(eigenvalue) of (K, M) at rest on the free DOFs, by a dense solver."""
    import scipy.linalg as sla

    g = s.groups[0]
    _, _, H = K.element_terms(s.X, s.tets, s.Dm_inv, s.vol, g.mat_id, g.params, want_hessian=True, project=False,
                              parallel=False)
    Kd = np.zeros((3 * s.n, 3 * s.n))
    for e, tet in enumerate(s.tets):
        dofs = (3 * tet[:, None] + np.arange(3)).ravel()
        Kd[np.ix_(dofs, dofs)] += H[e]
    f = s.free
    return math.sqrt(sla.eigh(Kd[np.ix_(f, f)], np.diag(s.mass_dof[f]), eigvals_only=True)[0])


def test_lowest_frequency_is_the_discrete_eigenvalue_and_scales_like_sqrt_e_over_rho_over_length():
    """Inverse iteration gives the lowest eigenvalue of the discrete (K, M) (a dense eigensolver's)
    and the frequency scales as sqrt(E / rho) / size, as a natural frequency must."""
    X, T, fixed, s = _bar()
    w = s.lowest_frequency()
    # 40 inverse iterations with the two lowest (bending) modes 1 : 1 here; the Rayleigh
    # quotient of a nearly converged iterate is exact to its squared error: 1e-9 is round-off
    # of the solves with room
    assert w == pytest.approx(_discrete_lowest(s), rel=1e-9)
    # exact scalings of the discrete problem (K linear in E, M in rho; K ~ size, M ~ size^3):
    # equal up to the round-off of the iterations (1e-9 as above)
    assert _bar(E=4e5)[3].lowest_frequency() == pytest.approx(2 * w, rel=1e-9)
    assert _bar(rho=250.0)[3].lowest_frequency() == pytest.approx(2 * w, rel=1e-9)
    assert _bar(scale=2.0)[3].lowest_frequency() == pytest.approx(w / 2, rel=1e-9)


def test_lowest_frequency_of_a_free_body_is_undefined_and_leaves_the_run_alone():
    """Nothing holding the body: free rigid motions, no lowest frequency (nan). Computing it
    mid-run changes nothing in the trajectory, to the bit."""
    X, T = box_tets(2, 1, 1, size=(0.2, 0.1, 0.1))
    assert math.isnan(_solver(X, T, "stvk").lowest_frequency())

    def run(probe):
        X, T, fixed, s = _bar(dt=0.01, newton=4, damping_stiffness=0.01)
        s.x[:, 1] += 0.01 * (X[:, 0] / 0.3) ** 2
        out = []
        for i in range(8):
            if probe and i in (0, 3):
                s.lowest_frequency()
            s.step()
            out.append(s.x.copy())
        return out

    assert all(np.array_equal(a, b) for a, b in zip(run(False), run(True)))


def _stats(times, speeds, converged=True):
    from muscle_cli.fem.integrate import StepStats

    return [StepStats(time=t, iterations=1, converged=converged, step_norm=0.0, residual=0.0, energy=0.0,
                      elastic_energy=0.0, kinetic_energy=0.5 * v * v, inverted=0, substeps=1, line_search_cuts=0,
                      max_speed=v) for t, v in zip(times, speeds)]


def test_settle_watch_needs_a_quiet_half_period_after_the_drive_stops():
    from muscle_cli.fem.integrate import SettleWatch

    dt, omega, tol = 0.01, math.pi / 0.1, 1e-3          # window pi / omega = 0.1 s = 10 steps
    limit = omega * tol
    times = dt * np.arange(1, 61)
    speeds = np.where(times < 0.3 + 1e-12, 10 * limit, 0.5 * limit)   # loud until 0.3 s, then quiet
    speeds[35] = 2 * limit                                           # one loud step at t = 0.36 s
    w = SettleWatch(quiet_from=0.2, omega=omega, tol_m=tol, quasistatic=False, dt=dt)
    first = next(i for i, st in enumerate(_stats(times, speeds)) if w.add(st))
    # quiet from the step ending at 0.37 s on: 10 quiet steps end at t = 0.46 s
    assert times[first] == pytest.approx(0.46) and w.window == pytest.approx(0.1) and w.n_win == 10
    v = w.verdict()
    assert v["settled"] and "reason" not in v and v["speed_limit_m_per_s"] == pytest.approx(limit)
    assert v["max_speed_in_window_m_per_s"] == pytest.approx(0.5 * limit)
    # speeds before quiet_from never count, even quiet ones: the drive has not stopped
    w = SettleWatch(quiet_from=0.45, omega=omega, tol_m=tol, quasistatic=False, dt=dt)
    calm = _stats(times, np.full(len(times), 0.1 * limit))
    first = next(i for i, st in enumerate(calm) if w.add(st))
    assert times[first] == pytest.approx(0.55)                       # steps ending 0.46 ... 0.55 s
    # too short, too loud, ended early, undefined frequency: not settled, and it says why
    w = SettleWatch(quiet_from=0.2, omega=omega, tol_m=tol, quasistatic=False, dt=dt)
    for st in calm[:25]:
        w.add(st)
    assert w.verdict()["reason"] == "only 0.05 s after the last key and the contact ramp, less than the 0.1 s window"
    w = SettleWatch(quiet_from=0.2, omega=omega, tol_m=tol, quasistatic=False, dt=dt)
    for st in _stats(times, np.full(len(times), 3 * limit)):
        w.add(st)
    assert w.verdict()["reason"] == "max speed 0.0942 m/s in the last 0.1 s, above 0.0314 m/s"
    w = SettleWatch(quiet_from=0.7, omega=omega, tol_m=tol, quasistatic=False, dt=dt)
    for st in calm:
        w.add(st)
    assert w.verdict()["reason"].startswith("the run ended at t=0.6 s, before the manipulators")
    w = SettleWatch(quiet_from=0.0, omega=float("nan"), tol_m=tol, quasistatic=False, dt=dt)
    assert not any(w.add(st) for st in calm) and "no lowest natural frequency" in w.verdict()["reason"]
    assert "lowest_frequency_rad_per_s" not in w.verdict() and "window_s" not in w.verdict()
    # quasistatic: a converged step after the drive stopped
    w = SettleWatch(quiet_from=0.2, omega=float("nan"), tol_m=tol, quasistatic=True, dt=dt)
    flags = [w.add(st) for st in _stats(times, np.zeros(len(times)))]
    assert flags.index(True) == 19 and w.verdict()["settled"]        # the step ending at 0.2 s


def test_settled_means_the_motion_left_is_within_the_tolerance():
    """The criterion's promise, checked on a real run: a bent bar (fixed at one end) swings back
    with light Rayleigh damping; once the watch says settled, no node moves more than the
    tolerance from there to a time long after (the state it settles to). And not long before:
    the remaining motion at the step the watch says settled is above a tenth of the tolerance
    half a window earlier (it does not wait for nothing)."""
    from muscle_cli.fem.integrate import SettleWatch

    X, T, fixed, s = _bar(dt=0.005, newton=4, damping_stiffness=0.002, damping_mass=2.0)
    s.x[:, 1] += 0.01 * (X[:, 0] / 0.3) ** 2                   # 1 cm tip deflection, released
    omega = s.lowest_frequency()
    tol = 1e-5                                                   # m: 1e-3 of a 1 cm swing
    w = SettleWatch(quiet_from=0.0, omega=omega, tol_m=tol, quasistatic=False, dt=0.005)
    xs, at = [], None
    for i in range(4000):
        st = s.step()
        xs.append(s.x.copy())
        if at is None and w.add(st):
            at = i
        if at is not None and i > at + 2 * w.n_win and i * 0.005 > 8.0:
            break
    assert at is not None, "never settled"
    rest = xs[-1]
    left = np.max(np.linalg.norm(xs[at] - rest, axis=1))
    # the promise itself, no slack (measured: 4.8e-6 m left, at 9.9 s)
    assert left <= tol, (left, tol)
    before = np.max(np.linalg.norm(xs[at - w.n_win // 2] - rest, axis=1))
    # not absurdly cautious: half a window earlier the motion left was not yet 10x below the
    # tolerance (measured 8.2e-6 m: the criterion waits about one more half swing)
    assert before > 0.1 * tol, (before, tol)
