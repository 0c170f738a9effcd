"""Sculpt intersection resolution (paper, "Sculpting"; docs/REFERENCES.md "Sculpt resolution").

Between two consecutive sculpt states s1 and s2 of the same mesh, the vertices that changed are
moved along their sculpt motion ``d = V2 - V1`` only up to the first collider hit (a ray from V1
on a static BVH), optionally short of it by the collision offset. Valid because every earlier
operation was resolved, so V1 is outside every collider.

With an offset, the stop point is also kept at least ``offset`` from the collider surface
(the ray's hit distance alone does not ensure that at grazing angles): along the segment the
largest fraction whose end is at least the offset away is found by bisection, and a vertex whose
start is already closer than the offset stays where it was.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# A stop point exactly on the hit is on the collider's surface, inside or outside by round-off;
# every stop is kept at least this far (1 nm, far below any visible scale) from the surface.
MIN_CLEARANCE = 1e-9


@dataclass
class ResolveResult:
    """V (n,3) m resolved positions; moved (n,) bool changed by the sculpt; stopped (n,) bool
    shortened by a collider; shortfall (n,) m how far short of its sculpted position each vertex
    ended; considered / skipped: collider indices the broad phase kept / skipped."""

    V: np.ndarray
    moved: np.ndarray
    stopped: np.ndarray
    shortfall: np.ndarray
    considered: list[int]
    skipped: list[int]
    started_inside: np.ndarray | None = None


def resolve(V1: np.ndarray, V2: np.ndarray, colliders: list, offset: float = 0.0, eps: float = 0.0,
            bisect_steps: int = 60) -> ResolveResult:
    """Resolve a sculpt op. ``V1``, ``V2`` (n,3) float64 m (same topology); ``colliders`` a list of
    `muscle_cli.geometry.bvh.BVH`; ``offset`` m; ``eps`` m: displacements at or below it count as
    unchanged (0: any bitwise change moves). Unchanged vertices are returned bitwise as in V2
    (equal to V1 within eps)."""
    V1 = np.asarray(V1, dtype=np.float64)
    V2 = np.asarray(V2, dtype=np.float64)
    offset = max(float(offset), MIN_CLEARANCE)
    out = V2.copy()
    d = V2 - V1
    dl = np.linalg.norm(d, axis=1)
    moved = np.any(V1 != V2, axis=1) & (dl > eps)
    idx = np.flatnonzero(moved)
    stopped = np.zeros(len(V1), dtype=bool)
    shortfall = np.zeros(len(V1))
    considered, skipped = [], []
    if len(idx) == 0:
        return ResolveResult(out, moved, stopped, shortfall, considered, list(range(len(colliders))),
                             np.zeros(len(V1), dtype=bool))
    # broad phase: the box of all moved segments, grown by the offset, against each collider
    lo = np.minimum(V1[idx], V2[idx]).min(axis=0) - offset
    hi = np.maximum(V1[idx], V2[idx]).max(axis=0) + offset
    s = np.ones(len(idx))                      # fraction of the sculpt motion each vertex keeps
    started_inside = np.zeros(len(idx), dtype=bool)
    for ci, bvh in enumerate(colliders):
        if not bvh.overlaps_box(lo, hi):
            skipped.append(ci)
            continue
        considered.append(ci)
        t, tri = bvh.ray_first_hit(V1[idx], d[idx], 1.0)
        hit = tri >= 0
        # the method assumes s1 is resolved; a vertex that starts inside a collider would be
        # stopped on its way out: leave it as the sculpt put it and report it
        inside = bvh.winding_number(V1[idx]) > 0.5
        started_inside[inside] = True
        hit &= ~inside
        back = np.where(dl[idx] > 0, offset / np.maximum(dl[idx], 1e-300), 0.0)
        t_stop = np.where(hit, np.maximum(0.0, t - back), 1.0)
        s = np.minimum(s, t_stop)
    if considered:
        # keep the end at least `offset` from every considered collider
        P = V1[idx] + s[:, None] * d[idx]
        bad = (_clearance(colliders, considered, P) < offset) & ~started_inside
        if bad.any():
            b = np.flatnonzero(bad)
            stay = _clearance(colliders, considered, V1[idx[b]]) < offset   # too close at the start
            lo_f = np.zeros(len(b))
            hi_f = s[b].copy()
            for _ in range(bisect_steps):
                mid = 0.5 * (lo_f + hi_f)
                ok = _clearance(colliders, considered, V1[idx[b]] + mid[:, None] * d[idx[b]]) >= offset
                lo_f = np.where(ok, mid, lo_f)
                hi_f = np.where(ok, hi_f, mid)
            s[b] = np.where(stay, 0.0, lo_f)
    stop = s < 1.0
    new = V1[idx] + s[:, None] * d[idx]
    out[idx[stop]] = new[stop]
    stopped[idx[stop]] = True
    shortfall[idx] = (1.0 - s) * dl[idx]
    inside_all = np.zeros(len(V1), dtype=bool)
    inside_all[idx] = started_inside
    return ResolveResult(out, moved, stopped, shortfall, considered, skipped, inside_all)


def _clearance(colliders, considered, P):
    """(k,) m: distance from each point of ``P`` (k,3) to the nearest considered collider."""
    dmin = np.full(len(P), np.inf)
    for ci in considered:
        _, dist, _ = colliders[ci].closest(P)
        dmin = np.minimum(dmin, dist)
    return dmin
