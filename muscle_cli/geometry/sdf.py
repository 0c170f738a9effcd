"""Grid signed distance field of a closed mesh, for the static colliders (bones).

The field is sampled at the nodes ``origin + (i, j, k) * voxel`` of a regular grid covering the
mesh's bounding box plus ``padding``; node values are the exact signed distance (m, negative
inside) from the BVH (`muscle_cli.geometry.bvh`). Between nodes it is trilinear, and `value_grad`
returns the exact gradient of that interpolant (so contact energy and force are consistent).

Robust sign. The BVH signs each node by the angle-weighted pseudonormal of its closest feature
(Baerentzen & Aanaes 2005). That is exact in exact arithmetic but can flip where rounding picks a
near-tied feature, and it disagrees with the winding number for self-intersecting meshes. So the
sign is cross-checked by the generalised winding number w (Jacobson et al. 2013; exact,
hierarchical) and w wins where the two disagree and w is decisive (|w - 1/2| > 1/4):

- every node within 0.6 voxel of the surface (|phi| <= 0.6 h) gets its own winding number;
- the other nodes ("far") form connected components (6-neighbour grid edges). Two far nodes joined
  by a grid edge of length h cannot lie on opposite sides of the surface: a surface point on that
  edge would be within h/2 of one of them, while both are farther than 0.6 h. So a far component
  has one true sign: it is taken from the winding number at the component's node
  farthest from the surface (the best-conditioned one), and any node of the component whose
  pseudonormal sign differs is corrected.

`GridSDF.info` records how many nodes were checked and how many signs the winding number changed.

Outside the grid, `value_grad` continues the field as the distance to the grid box plus the value
at the nearest box point (clamped), with that continuation's exact gradient (outward along the
clamped axes). Grids are written and read by `muscle_cli.io.sdf` and cached on disk, keyed by the
mesh's content and the settings, by `muscle_cli.workflows.sdf_cache.load_or_build`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from muscle_cli.errors import InputError
from muscle_cli.geometry.bvh import BVH

# Largest grid `build` accepts (float64 values: 1 GiB), and the budget `default_voxel` aims under.
MAX_NODES = 2**27
DEFAULT_NODE_BUDGET = 2**25
# `default_voxel`: at most 1 mm, at most a 256th of the bounding-box diagonal.
DEFAULT_VOXEL_MAX = 1e-3
DEFAULT_DIAG_DIVISIONS = 256
# Winding number "decisive": |w - 1/2| > 1/4. For a closed mesh w is 0 or 1 to rounding except
# within ~1e-12 of the surface (where phi ~ 0 and the sign does not matter); fractional values away
# from the surface mean a mesh with holes, where the pseudonormal sign is kept.
_W_DECISIVE = 0.25
# Nodes within this many voxels of the surface get their own winding number. Any value > 1/2 makes
# the far-component argument hold (two far nodes joined by a grid edge of length h have
# |phi_a| + |phi_b| > h, so no surface crosses the edge); 0.6 leaves 20% for rounding, ~1e-16 h.
_NEAR_BAND = 0.6


def default_voxel(V) -> float:
    """Default voxel edge (m) for the grid SDF of the mesh with vertices ``V`` (n,3) float m:
    ``min(1 mm, bbox diagonal / 256)``, enlarged when the grid would exceed 2^25 nodes.

    Why: trilinear interpolation is off by at most h^2/8 * sum_i |d2 phi / dx_i2|, and near a
    surface whose principal curvature radii are >= R the distance field's Hessian has two
    eigenvalues <= 1/R (and one 0), so the error is <= h^2 / (4 R): at h = 1 mm and R = 5 mm (a
    tight bone curvature) 0.05 mm, small against a millimetre-scale collision offset; and 1 mm is
    under half the sample humerus's mean edge (2.3 mm), so its facets are resolved (a 0.32 m
    humerus gets 1 mm, 1.6 M nodes with 5 mm padding, a 2.4 s build). The diagonal / 256 term
    keeps small bones (a phalanx) at the same relative resolution; the node budget (2^25 nodes,
    256 MiB of float64) keeps metre-long creature bones in memory, at a coarser voxel.
    """
    V = np.asarray(V, dtype=np.float64)
    ext = V.max(axis=0) - V.min(axis=0)
    diag = float(np.linalg.norm(ext))
    if not diag > 0.0:
        raise InputError("default_voxel: the mesh has a zero-size bounding box")
    h = min(DEFAULT_VOXEL_MAX, diag / DEFAULT_DIAG_DIVISIONS)
    # nodes ~ prod(ext / h + 1 + padding); padding unknown here: count 8 voxels per side
    while np.prod(np.ceil(ext / h) + 17) > DEFAULT_NODE_BUDGET:
        h *= 1.25
    return float(h)


@njit(cache=True)
def _component_argmax(d, labels, n_comp):
    """Per component 1..n_comp of the flat ``labels``, the flat index of its largest ``d`` (ties:
    the smallest index)."""
    best = np.full(n_comp, -1.0)
    arg = np.full(n_comp, -1, np.int64)
    for i in range(d.shape[0]):
        c = labels[i]
        if c > 0 and d[i] > best[c - 1]:
            best[c - 1] = d[i]
            arg[c - 1] = i
    return arg


@njit(cache=True)
def _apply_component_signs(phi, labels, comp_neg):
    """Give every node of component ``labels[i] > 0`` the sign ``comp_neg[labels[i] - 1]``
    (True: negative); returns how many changed. ``phi``, ``labels`` flat, ``phi`` in place."""
    n = 0
    for i in range(phi.shape[0]):
        c = labels[i]
        if c > 0:
            neg = comp_neg[c - 1]
            if (phi[i] < 0.0) != neg:
                phi[i] = -phi[i]
                n += 1
    return n


# ----------------------------------------------------------------------------------------------
# Trilinear evaluation
# ----------------------------------------------------------------------------------------------
_VG_CHUNK = 1024  # points per parallel work item


@njit(cache=True, error_model="numpy")
def _value_grad_chunk(c0, c1, P, origin, h, values, PHI, G):
    nx, ny, nz = values.shape
    ext0 = (nx - 1) * h
    ext1 = (ny - 1) * h
    ext2 = (nz - 1) * h
    for p in range(c0, c1):
        # clamp to the grid box, remember the offset outside it
        x = P[p, 0] - origin[0]
        y = P[p, 1] - origin[1]
        z = P[p, 2] - origin[2]
        if not (x == x and y == y and z == z):  # nan in, nan out (and no wild cell index)
            PHI[p] = np.nan
            G[p, 0] = np.nan
            G[p, 1] = np.nan
            G[p, 2] = np.nan
            continue
        cx = min(max(x, 0.0), ext0)
        cy = min(max(y, 0.0), ext1)
        cz = min(max(z, 0.0), ext2)
        ox = x - cx
        oy = y - cy
        oz = z - cz
        u = cx / h
        v = cy / h
        w = cz / h
        i = min(int(math.floor(u)), nx - 2)
        j = min(int(math.floor(v)), ny - 2)
        k = min(int(math.floor(w)), nz - 2)
        fx = u - i
        fy = v - j
        fz = w - k
        c000 = values[i, j, k]
        c100 = values[i + 1, j, k]
        c010 = values[i, j + 1, k]
        c110 = values[i + 1, j + 1, k]
        c001 = values[i, j, k + 1]
        c101 = values[i + 1, j, k + 1]
        c011 = values[i, j + 1, k + 1]
        c111 = values[i + 1, j + 1, k + 1]
        # along x, then y, then z
        c00 = c000 + fx * (c100 - c000)
        c10 = c010 + fx * (c110 - c010)
        c01 = c001 + fx * (c101 - c001)
        c11 = c011 + fx * (c111 - c011)
        c0 = c00 + fy * (c10 - c00)
        c1 = c01 + fy * (c11 - c01)
        val = c0 + fz * (c1 - c0)
        # exact derivatives of the trilinear interpolant (per unit f, then / h)
        dfx0 = (c100 - c000) + fy * ((c110 - c010) - (c100 - c000))
        dfx1 = (c101 - c001) + fy * ((c111 - c011) - (c101 - c001))
        gx = (dfx0 + fz * (dfx1 - dfx0)) / h
        gy = ((c10 - c00) + fz * ((c11 - c01) - (c10 - c00))) / h
        gz = (c1 - c0) / h
        r = math.sqrt(ox * ox + oy * oy + oz * oz)
        if r > 0.0:
            # continuation outside: phi = phi(clamped) + r; along a clamped axis the clamped point
            # does not move, so the derivative there is the distance term's only
            val += r
            if ox != 0.0:
                gx = ox / r
            if oy != 0.0:
                gy = oy / r
            if oz != 0.0:
                gz = oz / r
        PHI[p] = val
        G[p, 0] = gx
        G[p, 1] = gy
        G[p, 2] = gz


@njit(cache=True)
def _value_grad_serial(P, origin, h, values, PHI, G):
    _value_grad_chunk(0, P.shape[0], P, origin, h, values, PHI, G)


@njit(cache=True, parallel=True)
def _value_grad_parallel(P, origin, h, values, PHI, G):
    k = P.shape[0]
    nch = (k + _VG_CHUNK - 1) // _VG_CHUNK
    for ch in prange(nch):
        _value_grad_chunk(ch * _VG_CHUNK, min(k, (ch + 1) * _VG_CHUNK), P, origin, h, values, PHI, G)


# A trilinear lookup costs ~50 ns and a parallel launch ~10-20 us on 2 cores: parallel pays from a
# few thousand points (benchmarks/bench_geometry.py).
VALUE_GRAD_PARALLEL_MIN = 4096


class GridSDF:
    """Signed distance (m, negative inside) on a regular grid.

    Attributes: ``origin`` (3,) float64 m (node (0,0,0)), ``voxel`` float m (node spacing),
    ``shape`` (nx, ny, nz), ``values`` (nx,ny,nz) float64 m, ``info`` dict (build statistics and
    settings: ``padding``, ``n_winding`` nodes whose sign was checked by winding number,
    ``n_sign_fixed`` nodes whose pseudonormal sign it changed, ``n_ambiguous`` checked nodes
    with an indecisive winding number, ``build_s``).
    """

    def __init__(self, origin, voxel, values, info=None):
        self.origin = np.ascontiguousarray(origin, dtype=np.float64).reshape(3)
        self.voxel = float(voxel)
        self.values = np.ascontiguousarray(values, dtype=np.float64)
        if self.values.ndim != 3 or min(self.values.shape) < 2:
            raise ValueError(f"GridSDF: values must be (nx,ny,nz) with every n >= 2, got {self.values.shape}")
        self.info = dict(info or {})

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(s) for s in self.values.shape)

    @property
    def bounds(self) -> np.ndarray:
        """(2,3) float m: the grid box (first and last node)."""
        return np.stack([self.origin, self.origin + (np.array(self.shape) - 1) * self.voxel])

    def node_points(self, index=None) -> np.ndarray:
        """Positions (k,3) m of the nodes with flat (C-order) indices ``index`` (all if None),
        computed as ``origin[a] + i_a * voxel`` (bitwise the positions the build sampled)."""
        nx, ny, nz = self.shape
        idx = np.arange(nx * ny * nz) if index is None else np.asarray(index, dtype=np.int64)
        i, j, k = np.unravel_index(idx, (nx, ny, nz))
        return np.stack([self.origin[0] + i * self.voxel, self.origin[1] + j * self.voxel,
                         self.origin[2] + k * self.voxel], axis=1)

    # -- build ------------------------------------------------------------------------------------
    @classmethod
    def build(cls, V, T, voxel, padding, bvh: BVH | None = None, band: float | None = None) -> GridSDF:
        """Grid SDF of the closed, outward mesh ``V`` (n,3) float m, ``T`` (t,3) int: nodes every
        ``voxel`` m over the bounding box grown by ``padding`` m on every side (the node lattice
        is centred on the box, so the covered box is at least that). ``bvh``: a tree already built
        on the same V, T (optional). ``band`` (m, >= one voxel): exact distances only within
        ``band`` of the surface, every other node gets ``+-band`` with its (winding-number)
        sign; much faster, and enough for the zero level set (both ends of a grid edge the
        surface crosses are within a cell diagonal, sqrt(3) voxels, of it)."""
        import time

        t0 = time.perf_counter()
        V = np.ascontiguousarray(V, dtype=np.float64)
        T = np.ascontiguousarray(T, dtype=np.int64)
        voxel = float(voxel)
        padding = float(padding)
        if not (math.isfinite(voxel) and voxel > 0.0):
            raise InputError(f"SDF voxel must be a positive length in m, got {voxel}")
        if not (math.isfinite(padding) and padding >= 0.0):
            raise InputError(f"SDF padding must be a length >= 0 in m, got {padding}")
        lo = V.min(axis=0) - padding
        hi = V.max(axis=0) + padding
        ext = hi - lo
        shape = np.maximum(np.ceil(ext / voxel).astype(np.int64) + 1, 2)
        n_nodes = int(np.prod(shape))
        if n_nodes > MAX_NODES:
            raise InputError(f"SDF grid of {tuple(int(s) for s in shape)} = {n_nodes:,} nodes at voxel {voxel:g} m is "
                             f"too large (limit {MAX_NODES:,}); use a larger voxel")
        origin = lo - ((shape - 1) * voxel - ext) / 2.0
        tree = bvh if bvh is not None else BVH.build(V, T)
        if band is not None and not (math.isfinite(band) and band >= voxel):
            raise InputError(f"SDF band must be a length of at least one voxel ({voxel:g} m), got {band}")
        phi = tree.signed_distance_grid(origin, voxel, shape, np.inf if band is None else float(band))
        grid = cls(origin, voxel, phi)
        info = grid._fix_signs(tree)
        if band is not None:
            # far nodes started at +inf: those given the inside sign were assigned, not fixed
            info["n_sign_fixed"] -= int(np.isneginf(grid.values).sum())
            np.clip(grid.values, -band, band, out=grid.values)
        info.update(padding=padding, build_s=time.perf_counter() - t0)
        grid.info = info
        return grid

    def _fix_signs(self, tree: BVH) -> dict:
        """Winding-number cross-check of the node signs (module docstring); in place."""
        from scipy import ndimage

        flat_phi = self.values.reshape(-1)
        d = np.abs(self.values)
        band = _NEAR_BAND * self.voxel
        near = np.flatnonzero(d.reshape(-1) <= band)
        fixed = 0
        ambiguous = 0
        if len(near):
            w = tree.winding_number(self.node_points(near))
            decisive = np.abs(w - 0.5) > _W_DECISIVE
            ambiguous += int((~decisive).sum())
            # a node exactly on the surface (phi = +-0) counts as agreeing
            wrong = decisive & ((flat_phi[near] < 0) != (w > 0.5)) & (flat_phi[near] != 0.0)
            flat_phi[near[wrong]] *= -1.0
            fixed += int(wrong.sum())
        labels, n_comp = ndimage.label(d > band)
        n_checked = len(near)
        if n_comp:
            reps = _component_argmax(d.reshape(-1), labels.reshape(-1), n_comp)
            w = tree.winding_number(self.node_points(reps))
            n_checked += n_comp
            decisive = np.abs(w - 0.5) > _W_DECISIVE
            ambiguous += int((~decisive).sum())
            # component sign: the winding number's where decisive, else the representative's own
            comp_neg = np.where(decisive, w > 0.5, flat_phi[reps] < 0)
            fixed += int(_apply_component_signs(flat_phi, labels.reshape(-1), comp_neg))
        return dict(n_winding=int(n_checked), n_sign_fixed=int(fixed), n_ambiguous=int(ambiguous),
                    n_components=int(n_comp))

    # -- evaluation -------------------------------------------------------------------------------
    def value_grad(self, P, parallel=None):
        """Trilinear value ``phi`` (k,) float64 m and its exact gradient ``grad`` (k,3) float64
        (dimensionless; the derivative of the interpolant, not normalised) at ``P`` (k,3) float m.
        Outside the grid box: value at the nearest box point plus the distance to it, gradient of
        that (the outward unit offset along the clamped axes). On a cell face the cell with the
        lower index is used, except on the grid's last node plane."""
        P = np.ascontiguousarray(P, dtype=np.float64)
        if P.ndim == 1 and P.shape[0] == 3:
            P = P.reshape(1, 3)
        if P.ndim != 2 or P.shape[1] != 3:
            raise ValueError(f"P: expected an (k,3) array of points, got shape {P.shape}")
        k = len(P)
        PHI = np.empty(k)
        G = np.empty((k, 3))
        par = (k >= VALUE_GRAD_PARALLEL_MIN) if parallel is None else bool(parallel)
        (_value_grad_parallel if par else _value_grad_serial)(P, self.origin, self.voxel, self.values, PHI, G)
        return PHI, G
