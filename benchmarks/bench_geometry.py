"""Geometry queries benchmark (issue #5): the numba BVH and the grid SDF.

BVH scene: a bumpy torus (major radius 0.10 m, minor 0.03 m with a +-15% radial ripple) of
250 x 100 quads = 50,000 triangles; 100,000 query points uniform in its bounding box grown by 10%
on each side; 100,000 rays from such points in random directions, |D| = the bbox diagonal,
tmax = 1 (segments); and, as contact queries come, 100,000 points within ~3 mm of the vertices
in vertex order ("coherent": each search starts from the previous answer). Each query is timed
serial and parallel (numba prange, all cores), median of 5 repeats after a warm-up call (numba
compile excluded); throughput = queries / median time.
The small-batch tables time batches of k points (median of 200 calls) to set
`bvh.PARALLEL_MIN_QUERIES` and `sdf.VALUE_GRAD_PARALLEL_MIN`.

SDF: the sample humerus (`sample_data/humerus.obj`, 15,788 triangles, 0.32 m long), padding
5 mm, at the default voxel (`sdf.default_voxel`, 1 mm) and at 0.5 mm; one timed build each after a
warm-up build of a small grid; value_grad on 1,000,000 points in the grid box, serial/parallel.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

REPEATS = 5


def bumpy_torus(nu=250, nv=100, R=0.10, r=0.03):
    """Closed, outward torus with a ripple: V (nu*nv, 3) m, T (2*nu*nv, 3) int64."""
    u = np.linspace(0, 2 * np.pi, nu, endpoint=False)
    v = np.linspace(0, 2 * np.pi, nv, endpoint=False)
    U, W = np.meshgrid(u, v, indexing="ij")
    rr = r * (1 + 0.15 * np.sin(5 * U) * np.cos(3 * W))
    rho = R + rr * np.cos(W)
    V = np.stack([rho * np.cos(U), rho * np.sin(U), rr * np.sin(W)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    T = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return np.ascontiguousarray(V), np.ascontiguousarray(T, dtype=np.int64)


def median_time(fn, repeats=REPEATS):
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def fmt_rate(x):
    return f"{x / 1e6:.2f} M/s" if x >= 1e6 else f"{x / 1e3:.0f} k/s"


def run() -> str:
    import numba

    from muscle_cli.geometry import bvh as bvh_mod
    from muscle_cli.geometry import sdf as sdf_mod
    from muscle_cli.geometry.bvh import BVH
    from muscle_cli.geometry.sdf import GridSDF, default_voxel
    from muscle_cli.io.meshes import read_surface

    out = ["## Geometry queries (issue #5)", ""]
    out.append(f"numba threads: {numba.get_num_threads()} ({numba.threading_layer() if _warm_parallel() else '?'}).")
    out.append("")

    # --- BVH -------------------------------------------------------------------------------------
    V, T = bumpy_torus()
    t_build = median_time(lambda: BVH.build(V, T))
    bvh = BVH.build(V, T)
    t_refit = median_time(lambda: bvh.refit(V * 1.001))
    bvh.refit(V)
    rng = np.random.default_rng(0)
    lo, hi = V.min(0), V.max(0)
    ext = hi - lo
    k = 100_000
    P = rng.uniform(lo - 0.1 * ext, hi + 0.1 * ext, (k, 3))
    O = rng.uniform(lo - 0.1 * ext, hi + 0.1 * ext, (k, 3))
    D = rng.standard_normal((k, 3))
    D *= np.linalg.norm(ext) / np.linalg.norm(D, axis=1, keepdims=True)
    # coherent queries, as contact asks them: 4 points near each vertex, in vertex order
    Pc = (V[:, None, :] + 0.003 * rng.standard_normal((len(V), 4, 3))).reshape(-1, 3)[:k]
    queries = {
        "closest point": lambda par: bvh.closest(P, parallel=par),
        "closest point, coherent order": lambda par: bvh.closest(Pc, parallel=par),
        "signed distance": lambda par: bvh.signed_distance(P, parallel=par),
        "ray first hit (tmax = 1)": lambda par: bvh.ray_first_hit(O, D, 1.0, parallel=par),
        "segments_hit (any hit)": lambda par: bvh.segments_hit(O, O + D, parallel=par),
        "winding number (10k points)": lambda par: bvh.winding_number(P[:10_000], parallel=par),
    }
    out += [f"BVH on a bumpy torus, {len(T):,} triangles, {len(bvh.left):,} nodes, depth {bvh.depth}: "
            f"build {t_build * 1e3:.0f} ms, refit {t_refit * 1e3:.1f} ms (median of {REPEATS}).", "",
            f"| query ({k:,} unless stated) | serial | parallel | speed-up |", "|---|---:|---:|---:|"]
    hits = None
    for name, q in queries.items():
        q(False)
        q(True)
        n = 10_000 if "10k" in name else k
        ts = median_time(lambda: q(False))
        tp = median_time(lambda: q(True))
        out.append(f"| {name} | {fmt_rate(n / ts)} | {fmt_rate(n / tp)} | {ts / tp:.2f}x |")
        if name.startswith("ray"):
            hits = int((q(True)[1] >= 0).sum())
    out += ["", f"Rays hitting within tmax: {hits:,} of {k:,}.", ""]

    # small batches: where parallel starts to pay
    ks = (16, 64, 256, 1024)
    out += ["Small batches: us per call, serial / parallel (median of 200 calls):", "",
            "| query | " + " | ".join(f"k = {kk}" for kk in ks) + " |", "|---|" + "---:|" * len(ks)]
    small = {"closest point": lambda kk, par: bvh.closest(P[:kk], parallel=par),
             "ray first hit": lambda kk, par: bvh.ray_first_hit(O[:kk], D[:kk], 1.0, parallel=par)}
    for name, q in small.items():
        cells = []
        for kk in ks:
            ts = median_time(lambda: q(kk, False), 200)
            tp = median_time(lambda: q(kk, True), 200)
            cells.append(f"{ts * 1e6:.0f} / {tp * 1e6:.0f}")
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    out += ["", f"`PARALLEL_MIN_QUERIES` = {bvh_mod.PARALLEL_MIN_QUERIES} (automatic choice when `parallel=None`).", ""]

    # --- SDF -------------------------------------------------------------------------------------
    hum = read_surface(HERE.parent / "sample_data" / "humerus.obj")
    Vh, Th = hum.vertices, hum.triangles
    GridSDF.build(Vh, Th, 0.01, 0.005)  # warm-up compile
    vox0 = default_voxel(Vh)
    out += [f"Grid SDF of the sample humerus ({len(Th):,} triangles), padding 5 mm (one build each):", "",
            "| voxel | nodes | build | nodes/s | winding checks | signs fixed |", "|---:|---:|---:|---:|---:|---:|"]
    grid = None
    for vox in (vox0, 0.5e-3):
        t0 = time.perf_counter()
        g = GridSDF.build(Vh, Th, vox, 0.005)
        tb = time.perf_counter() - t0
        n = int(np.prod(g.shape))
        out.append(f"| {vox * 1e3:.2f} mm | {n:,} ({g.shape[0]}x{g.shape[1]}x{g.shape[2]}) | {tb:.1f} s | "
                   f"{fmt_rate(n / tb)} | {g.info['n_winding']:,} | {g.info['n_sign_fixed']} |")
        if grid is None:
            grid = g
    glo, ghi = grid.bounds
    Pg = rng.uniform(glo, ghi, (1_000_000, 3))
    grid.value_grad(Pg[:10], parallel=False)
    grid.value_grad(Pg[:10_000], parallel=True)
    ts = median_time(lambda: grid.value_grad(Pg, parallel=False))
    tp = median_time(lambda: grid.value_grad(Pg, parallel=True))
    out += ["", f"value_grad on the {vox0 * 1e3:.0f} mm grid, 1,000,000 points: serial {fmt_rate(1e6 / ts)}, "
                f"parallel {fmt_rate(1e6 / tp)}.", ""]
    cells = []
    for kk in (256, 1024, 4096, 16384):
        ts = median_time(lambda: grid.value_grad(Pg[:kk], parallel=False), 200)
        tp = median_time(lambda: grid.value_grad(Pg[:kk], parallel=True), 200)
        cells.append(f"k = {kk}: {ts * 1e6:.0f} / {tp * 1e6:.0f} us")
    out += ["value_grad small batches, serial / parallel: " + ", ".join(cells) +
            f" (`VALUE_GRAD_PARALLEL_MIN` = {sdf_mod.VALUE_GRAD_PARALLEL_MIN}).", ""]
    return "\n".join(out)


def _warm_parallel() -> bool:
    from muscle_cli.geometry.bvh import BVH

    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    T = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    BVH.build(V, T).closest(np.zeros((200, 3)), parallel=True)
    return True


if __name__ == "__main__":
    print(run())
