"""The wrap step on plain arrays (`wrap_cage`), with its repair: a quasistatic elastic
relaxation of the inner cage nodes around the tets the wrap made bad.

`wrap_cage` moves the nodes (`muscle_cli.geometry.wrap.wrap_nodes`), repairs bad tets (`repair`),
carries the fibres, measures quality and containment before and after and embeds the sculpted
surface in the new cage; `muscle_cli.geometry.wrap` says how each part works. A tet is bad when
the wrap inverted or degraded it (`muscle_cli.geometry.wrap.bad_tets`). `repair` relaxes the inner
nodes within two tet rings of the bad tets (`relax`: the project's FEM solver, invertible
neo-Hookean, the old rest shape as the reference), every boundary node and every node farther
away prescribed where the wrap put it: the interior settles into the equilibrium that the
sculpted boundary imposes, which restores inverted tets (the invertible material pushes them
back) without touching the cage surface or the far field; while tets stay bad, again with two
more rings (three rounds at most). Tets still inverted are an error (`InvertedTets`).

This is in the workflow layer because the repair runs `muscle_cli.fem` (geometry does not
import fem, issue 16). Plain arrays throughout: positions (n,3) float64 m, tets (m,4) int64
positively oriented, surfaces (k,3) float64 m with (t,3) int64 triangles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muscle_cli.geometry.wrap import (
    NodeWrap,
    bad_tets,
    boundary_triangles,
    carry_fibres,
    containment,
    node_rings,
    quality_summary,
    tet_measures,
    wrap_nodes,
)


@dataclass
class Relaxation:
    """Result of `relax`: ``x`` (n,3) m; ``free`` (n,) bool, the nodes it moved; ``steps``
    quasistatic solves; ``newton_iterations`` per step; ``converged`` per step."""

    x: np.ndarray
    free: np.ndarray
    steps: int
    newton_iterations: list
    converged: list


def relax(X_ref: np.ndarray, x: np.ndarray, T: np.ndarray, free: np.ndarray, *, steps: int = 3,
          newton: int = 30, tol: float = 1e-7, poisson: float = 0.3) -> Relaxation:
    """Quasistatic elastic relaxation of the ``free`` (n,) bool nodes of the tet mesh ``T``
    (m,4) from positions ``x`` (n,3) m, every other node prescribed where it is; reference
    shape ``X_ref`` (n,3) m (positive tets). Only the tets that touch a free node enter the
    solve (the others cannot change). Invertible neo-Hookean, Poisson ratio ``poisson`` (the
    scale of E does not matter without external forces), Newton with PSD projection and line
    search; up to ``steps`` quasistatic solves of up to ``newton`` iterations (each continues
    from the last; stop when one converges with no inverted tet), ``tol`` the solver's step
    tolerance relative to the bounding-box diagonal. Returns the new (n,3) positions (the
    prescribed nodes bitwise unchanged). `ComputeError` on a non-finite state."""
    from muscle_cli.errors import ComputeError
    from muscle_cli.fem.integrate import ElementGroup, Solver, SolverError, SolverOptions
    from muscle_cli.fem.materials import element_params, material_id

    free = np.asarray(free, dtype=bool)
    out = np.array(x, dtype=np.float64, copy=True)
    sub = np.flatnonzero(free[T].any(axis=1))
    if len(sub) == 0:
        return Relaxation(out, free, 0, [], [])
    Ts = T[sub]
    nodes, inv = np.unique(Ts, return_inverse=True)
    Ts = inv.reshape(-1, 4).astype(np.int64)
    hard = np.flatnonzero(~free[nodes])
    target = np.ascontiguousarray(out[nodes[hard]])
    m = len(Ts)
    params = element_params(m, "neohookean", 1.0e4, poisson)
    opts = SolverOptions(dt=1.0, newton=newton, tol=tol, quasistatic=True, max_halvings=0, parallel=False)
    solver = Solver(X_ref[nodes], Ts, [ElementGroup(0, m, material_id("neohookean"), params)], 1.0, opts,
                    hard_nodes=hard, hard_targets=lambda t: target, x0=out[nodes])
    its, conv = [], []
    try:
        for _ in range(steps):
            st = solver.step()
            its.append(int(st.iterations))
            conv.append(bool(st.converged))
            if st.inverted == 0 and st.converged:
                break
    except SolverError as e:
        raise ComputeError(f"wrap repair: the relaxation failed ({e})") from None
    f = np.flatnonzero(free[nodes])
    out[nodes[f]] = solver.x[f]
    return Relaxation(out, free, len(its), its, conv)


@dataclass
class Repair:
    """Result of `repair`: ``x`` (n,3) m; ``rounds`` of relaxation run; ``free_nodes`` per
    round; ``newton_iterations`` (all rounds); ``bad_before`` / ``bad_after`` counts of bad tets
    (inverted or degraded, `bad_tets`); ``inverted_after``; ``stuck`` (m,) bool the tets still
    inverted whose four nodes are all on the cage surface (no inner node to move)."""

    x: np.ndarray
    rounds: int
    free_nodes: list
    newton_iterations: list
    bad_before: int
    bad_after: int
    inverted_after: int
    stuck: np.ndarray


def repair(X_ref: np.ndarray, x_before: np.ndarray, x: np.ndarray, T: np.ndarray, boundary: np.ndarray,
           min_dihedral: float, *, rings: int = 2, max_rounds: int = 3) -> Repair:
    """Repair the bad tets (`bad_tets` of ``x`` (n,3) m against ``x_before`` (n,3) m) of ``T``
    (m,4) by `relax`-ing the inner nodes (``~boundary``, (n,) bool) within ``rings`` tet rings
    of them, reference ``X_ref`` (n,3) m; while tets stay bad, again with two more rings, up to
    ``max_rounds``. Boundary nodes never move."""
    n = len(x)
    boundary = np.asarray(boundary, dtype=bool)
    before = tet_measures(x_before, T)
    bad = bad_tets(x_before, x, T, min_dihedral, before)
    nb0 = int(bad.sum())
    frees, its = [], []
    rounds = 0
    k = rings
    while bad.any() and rounds < max_rounds:
        seeds = np.zeros(n, dtype=bool)
        seeds[T[bad].reshape(-1)] = True
        free = node_rings(T, n, seeds, k) & ~boundary
        if not free.any():
            break
        rl = relax(X_ref, x, T, free)
        rounds += 1
        frees.append(int(free.sum()))
        its.extend(rl.newton_iterations)
        x = rl.x
        bad = bad_tets(x_before, x, T, min_dihedral, before)
        k += 2
    inv = tet_measures(x, T)[0] <= 0
    stuck = inv & boundary[T].all(axis=1)
    return Repair(x, rounds, frees, its, nb0, int(bad.sum()), int(inv.sum()), stuck)


# --- the whole step ------------------------------------------------------------------------------
class InvertedTets(Exception):
    """The wrap left inverted tets: ``count``, ``first`` tet index, ``at`` (3,) m its centroid,
    ``rounds`` of repair run (None: repair off), ``stuck`` whether all of them have only
    boundary nodes."""

    def __init__(self, count: int, first: int, at: np.ndarray, rounds: int | None, stuck: bool):
        super().__init__(f"{count} tets inverted")
        self.count, self.first, self.at, self.rounds, self.stuck = count, first, at, rounds, stuck


@dataclass
class CageWrap:
    """Result of `wrap_cage`. ``x`` (n,3) m the new rest positions; ``fibre`` (m,3) unit or None;
    ``fibre_stats``; ``nodes`` the `NodeWrap` (``nodes.x`` before repair); ``boundary`` (n,) bool;
    ``quality_before`` / ``quality_wrapped`` / ``quality_after`` (`quality_summary` dicts, the
    keys of `muscle_cli.geometry.tetra.tet_quality`);
    ``bad_wrapped`` / ``bad_after`` (m,) bool (`bad_tets`); ``repair`` a `Repair` or None;
    ``contain_before`` / ``contain_after`` (`containment` dicts, S1 in the old cage and S2 in the
    new one); ``embedding`` of S2 in the new cage (`muscle_cli.geometry.embed.Embedding`) and its
    ``reconstruction_error`` (k,) m; ``timings`` s per phase."""

    x: np.ndarray
    fibre: np.ndarray | None
    fibre_stats: dict | None
    nodes: NodeWrap
    boundary: np.ndarray
    quality_before: dict
    quality_wrapped: dict
    quality_after: dict
    bad_wrapped: np.ndarray
    bad_after: np.ndarray
    repair: Repair | None
    contain_before: dict
    contain_after: dict
    embedding: object
    reconstruction_error: np.ndarray
    timings: dict


def wrap_cage(x0: np.ndarray, X_ref: np.ndarray, T: np.ndarray, fibre: np.ndarray | None, V1: np.ndarray,
              V2: np.ndarray, F: np.ndarray, *, falloff: float | None = None, min_dihedral: float = 5.0,
              repair_tets: bool = True) -> CageWrap:
    """The wrap step on plain arrays: cage nodes ``x0`` (n,3) float64 m (the state S1 describes),
    rest shape ``X_ref`` (n,3) m, tets ``T`` (m,4) int64, rest-frame fibres ``fibre`` (m,3) or
    None; the sculpt ``V1`` -> ``V2`` (k,3) m with triangles ``F`` (t,3) int64. Moves the nodes
    (`wrap_nodes`), repairs bad tets (`repair`, unless ``repair_tets`` is False), carries the
    fibres from ``X_ref`` (`carry_fibres`), measures quality and containment before and after
    and embeds ``V2`` in the new cage. Raises `InvertedTets` when inverted tets remain."""
    import time

    from muscle_cli.geometry.bvh import BVH
    from muscle_cli.geometry.embed import embed_points, reconstruct

    tm: dict[str, float] = {}
    t0 = time.perf_counter()

    def lap(name):
        nonlocal t0
        t = time.perf_counter()
        tm[name] = tm.get(name, 0.0) + t - t0
        t0 = t

    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    T = np.ascontiguousarray(T, dtype=np.int64)
    BF = boundary_triangles(T)
    boundary = np.zeros(len(x0), dtype=bool)
    boundary[BF.reshape(-1)] = True
    lap("boundary")
    bvh1 = BVH.build(np.ascontiguousarray(V1, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64))
    lap("bvh_s1")
    nw = wrap_nodes(x0, boundary, V1, V2, F, falloff, bvh=bvh1)
    lap("wrap_nodes")
    m0 = tet_measures(x0, T)
    m1 = tet_measures(nw.x, T)
    q0, q1 = quality_summary(x0, T, m0), quality_summary(nw.x, T, m1)
    bad1 = bad_tets(x0, nw.x, T, min_dihedral, m0, m1)
    lap("quality")
    rp = None
    x = nw.x
    m2 = m1
    if bad1.any() and repair_tets:
        rp = repair(X_ref, x0, nw.x, T, boundary, min_dihedral)
        x = rp.x
        lap("repair")
        m2 = tet_measures(x, T)
    q2 = quality_summary(x, T, m2)
    if q2["inverted_tets"]:
        inv = np.flatnonzero(m2[0] <= 0)
        raise InvertedTets(len(inv), int(inv[0]), x[T[inv[0]]].mean(axis=0), rp.rounds if rp else None,
                           bool(rp is not None and rp.stuck[inv].all()))
    bad2 = bad_tets(x0, x, T, min_dihedral, m0, m2)
    lap("quality")
    fib, fst = (None, None) if fibre is None else carry_fibres(X_ref, x, T, fibre)
    lap("fibres")
    cb = BVH.build(x0, BF)
    c0 = containment(x0, T, V1, bvh=cb)
    cb.refit(x)
    c1 = containment(x, T, V2, bvh=cb)
    lap("containment")
    emb = embed_points(x, T, V2)
    err = np.linalg.norm(reconstruct(x, T, emb.tet, emb.weights) - V2, axis=1)
    lap("embedding")
    return CageWrap(x, fib, fst, nw, boundary, q0, q1, q2, bad1, bad2, rp, c0, c1, emb, err, tm)
