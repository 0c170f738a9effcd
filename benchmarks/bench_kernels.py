"""Element-kernel micro-benchmark: µs per element of the FEM material kernels, before and after the
closed-form fast paths (STVK, COROTATIONAL) and the faster 3x3 eigensolver.

Meshes: jittered boxes, a structured hex grid split into 6 tets per hex (Kuhn split), nodes moved
by up to 10% of the cell size; 420 tets (7x5x2 hexes) and 50,400 tets (28x20x15 hexes). Deformed
state: a random affine map near the identity plus random node displacements, so that the element
deformation gradients are ``F ~ I + 0.1 noise`` (the std of ``F - I`` is printed); no element is
inverted. Parameters: E = 50 kPa, nu = 0.45 (the spindle benchmark's), clamp 0.2; the muscle has a
random fibre per element and activation 0.5.

Calls: ``element_energy`` (energy only, as the line search), ``element_terms(want_hessian=False)``
(+ gradient), ``element_terms(want_hessian=True, project=False)`` (Hessian, Newton=1 / VEGA-like)
and ``project=True`` (PSD-projected Hessian, Newton > 1), all serial (``parallel=False``), into
preallocated ``out`` arrays as the integrator does. Each figure is the median over >= 7 repeats
(before and after interleaved, so machine load affects both alike) of the mean over a loop of calls
lasting >= 20 ms.

"Before" is ``kernels.py`` as it was before this change: ``$BENCH_KERNELS_BEFORE`` or
``/tmp/kernels_orig.py`` if present, else ``git show b1e44b9:muscle_cli/fem/kernels.py``. It is
imported under another module name, so both versions run in one process.
"""

from __future__ import annotations

import importlib.util
import itertools
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

BASE_REV = "b1e44b9"
MATERIALS = ["stvk", "corotational", "fixed_corotated", "neohookean", "muscle"]
MESHES = {"420": (7, 5, 2), "50k": (28, 20, 15)}
MODES = ["energy", "gradient", "hessian", "hessian_proj"]
REPEATS = 9
MIN_LOOP_S = 0.02


def box_mesh(nc, size=0.1, jitter=0.10, seed=0):
    """Jittered structured box: (nx+1)(ny+1)(nz+1) nodes, 6 tets per hex, positively oriented."""
    _, ny, nz = nc
    rng = np.random.default_rng(seed)
    h = size / max(nc)
    axes = [np.arange(n + 1) for n in nc]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3) * h
    X = X + jitter * h * rng.uniform(-1.0, 1.0, X.shape)

    def nid(ijk):
        return (ijk[:, 0] * (ny + 1) + ijk[:, 1]) * (nz + 1) + ijk[:, 2]

    cubes = np.stack(np.meshgrid(*(np.arange(n) for n in nc), indexing="ij"), -1).reshape(-1, 3)
    tets = []
    for perm in itertools.permutations(range(3)):
        o = np.zeros(3, dtype=np.int64)
        verts = [nid(cubes)]
        for ax in perm:
            o[ax] += 1
            verts.append(nid(cubes + o))
        tets.append(np.stack(verts, 1))
    T = np.concatenate(tets).astype(np.int64)
    d = np.linalg.det(np.stack([X[T[:, a]] - X[T[:, 0]] for a in (1, 2, 3)], -1))
    T[d < 0] = T[d < 0][:, [0, 2, 1, 3]]
    return X, T, h


def deform(X, h, seed=1, noise=0.065):
    """x = A X + node noise: element F ~ I + 0.1 noise (A = I + 0.05 N(0,1))."""
    rng = np.random.default_rng(seed)
    A = np.eye(3) + 0.05 * rng.standard_normal((3, 3))
    return X @ A.T + noise * h * rng.standard_normal(X.shape)


def load_before():
    """The pre-change kernels module, imported as ``kernels_before`` from a private copy (numba's
    on-disk cache records the module name, so the copy is never shared with other importers)."""
    path = os.environ.get("BENCH_KERNELS_BEFORE", "/tmp/kernels_orig.py")
    git = subprocess.run(["git", "show", f"{BASE_REV}:muscle_cli/fem/kernels.py"], cwd=ROOT,
                         capture_output=True, text=True)
    at_rev = git.stdout if git.returncode == 0 else None
    if Path(path).is_file():
        src = Path(path).read_text()
        if src == at_rev:
            origin = f"`{path}`, identical to `kernels.py` at {BASE_REV}"
        else:
            origin = f"`{path}` (not the `kernels.py` of {BASE_REV})"
    elif at_rev is not None:
        src = at_rev
        origin = f"`kernels.py` at {BASE_REV} (git)"
    else:
        raise RuntimeError(f"no pre-change kernels.py: set BENCH_KERNELS_BEFORE or keep git "
                           f"revision {BASE_REV}")
    d = Path(tempfile.gettempdir()) / "muscle_cli_bench_kernels"
    d.mkdir(exist_ok=True)
    copy = d / "kernels_before.py"
    if not copy.is_file() or copy.read_text() != src:
        copy.write_text(src)
    spec = importlib.util.spec_from_file_location("kernels_before", copy)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["kernels_before"] = mod
    spec.loader.exec_module(mod)
    return mod, origin


class Case:
    def __init__(self, K, x, T, Dmi, vol, mat, prm, fib, act):
        m = len(T)
        self.K = K
        self.args = (x, T, Dmi, vol, mat, prm, fib, act)
        self.psi = np.empty(m)
        self.grad = np.empty((m, 12))
        self.hess = np.empty((m, 12, 12))

    def call(self, mode):
        K = self.K
        if mode == "energy":
            return K.element_energy(*self.args, parallel=False, out=self.psi)
        want_h = mode != "gradient"
        out = (self.psi, self.grad, self.hess if want_h else None)
        return K.element_terms(*self.args, want_hessian=want_h, project=mode == "hessian_proj",
                               parallel=False, out=out)


def _loop_time(fn, n):
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def _rel_diff(a, b):
    a = [a] if isinstance(a, np.ndarray) else a
    b = [b] if isinstance(b, np.ndarray) else b
    out = 0.0
    for u, v in zip(a, b):
        if u is None:
            continue
        if v.ndim == 1:
            # energies: relative to the largest (an element energy near zero, e.g. the muscle's
            # fibre term cancelling the matrix, has no relative accuracy in either version)
            u = u[:, None]
            v = v[:, None]
            scale = max(float(np.abs(v).max()), 1e-300)
        else:
            u = u.reshape(len(u), -1)
            v = v.reshape(len(v), -1)
            scale = np.maximum(np.abs(v).max(1), 1e-300)
        out = max(out, float((np.abs(u - v).max(1) / scale).max()))
    return out


def run() -> str:
    from muscle_cli.fem import kernels as K_after
    from muscle_cli.fem import materials as M

    K_before, before_path = load_before()
    load0 = os.getloadavg()
    rows = []
    notes = []
    for mesh_name, nc in MESHES.items():
        X, T, h = box_mesh(nc)
        Dmi, vol = M.rest_state(X, T)
        x = deform(X, h)
        m = len(T)
        F = np.einsum("eia,eaj->eij", np.stack([x[T[:, a]] - x[T[:, 0]] for a in (1, 2, 3)], -1),
                      Dmi)
        rng = np.random.default_rng(2)
        fib = rng.standard_normal((m, 3))
        fib /= np.linalg.norm(fib, axis=1)[:, None]
        notes.append(f"{mesh_name}: {m} tets, std(F - I) = {np.std(F - np.eye(3)):.3f}, "
                     f"min det F = {np.linalg.det(F).min():.2f}")
        for name in MATERIALS:
            mat = M.material_id(name)
            prm = M.element_params(m, name, 50e3, 0.45)
            act = 0.5 if name == "muscle" else None
            fb = fib if name == "muscle" else None
            cases = {k: Case(mod, x, T, Dmi, vol, mat, prm, fb, act)
                     for k, mod in (("before", K_before), ("after", K_after))}
            res = {}
            diff = 0.0
            for mode in MODES:
                ref = cases["before"].call(mode)
                ref = [np.copy(r) for r in ref] if isinstance(ref, tuple) else np.copy(ref)
                new = cases["after"].call(mode)
                diff = max(diff, _rel_diff(new, ref))
                n = {}
                for k, c in cases.items():
                    t1 = _loop_time(lambda: c.call(mode), 1)
                    n[k] = max(1, int(MIN_LOOP_S / max(t1, 1e-9)))
                times = {"before": [], "after": []}
                for _ in range(REPEATS):
                    for k, c in cases.items():
                        times[k].append(_loop_time(lambda: c.call(mode), n[k]) / m * 1e6)
                res[mode] = (float(np.median(times["before"])), float(np.median(times["after"])))
            if name in ("stvk", "corotational"):
                # share of elements whose Hessian needs an actual PSD projection (fast path + an
                # eigensolve); the rest are PSD already
                _, _, H0 = K_after.element_terms(x, T, Dmi, vol, mat, prm, want_hessian=True,
                                                 project=False, parallel=False)
                w = np.linalg.eigvalsh(H0)
                frac = float(np.mean(w[:, 0] < -1e-12 * np.abs(w).max(1)))
                notes.append(f"{mesh_name} {name}: {100 * frac:.0f}% of the element Hessians are "
                             "indefinite (projected)")
            rows.append((mesh_name, name, res, diff))
            del cases
    load1 = os.getloadavg()

    lines = ["## Element kernels (`bench_kernels`)", "",
             "µs per element, serial, median of "
             f"{REPEATS} repeats: before → after (speed-up). Before = {before_path}. "
             "\"max rel. diff\" = largest difference between before and after over the four "
             "calls, relative to the largest element energy for energies and per element (vs the "
             "row's max) for gradients and Hessians.", "",
             "| mesh | material | energy only | + gradient | + Hessian | + Hessian (projected) | "
             "max rel. diff |",
             "|---|---|---|---|---|---|---|"]
    for mesh_name, name, res, diff in rows:
        cells = []
        for mode in MODES:
            b, a = res[mode]
            cells.append(f"{b:.3f} → {a:.3f} ({b / a:.1f}×)")
        lines.append(f"| {mesh_name} | {name} | " + " | ".join(cells) + f" | {diff:.0e} |")
    lines += ["", "Settings: " + "; ".join(notes) + ".",
              f"Load average (1 min) {load0[0]:.2f} at the start, {load1[0]:.2f} at the end "
              f"(machine with {os.cpu_count()} cores; figures are noisier when it is loaded).",
              ""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run())
