"""The committed procedural sample arm in sample_data/ (made by sample_data/make_arm.py).

Checks that every mesh is a valid closed surface of the advertised size, that the muscles look
like Maya exports (quads, UVs, normals, groups), that the deliberate interpenetration is what
arm.json says (measured here with trimesh), that the constraint selectors pick sensible vertex
sets, and that the generator reproduces the committed files byte for byte.

Frame (see arm.json): metres, +x lateral, +y anterior, +z superior; the humerus runs down -z from
the head (z ~ 0) to the elbow (z ~ -0.30); the forearm hangs extended below it.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

DATA = Path(__file__).resolve().parents[1] / "sample_data"
MUSCLES = ("biceps", "brachialis")
# file stem -> the closed shells (OBJ objects) it holds
SHELLS = {"humerus": ("humerus",), "forearm": ("radius", "ulna"),
          "biceps": ("biceps",), "brachialis": ("brachialis",)}
GENERATED = ("humerus.obj", "forearm.obj", "biceps.obj", "brachialis.obj", "place_biceps.json", "place_brachialis.json",
             "simulate_arm.json", "activation.json", "arm.json")


# ----------------------------------------------------------------------------------------------
# A small OBJ reader (independent of the package and of trimesh) that keeps polygons and objects.
# ----------------------------------------------------------------------------------------------
class Obj:
    def __init__(self, path: Path):
        self.v, self.polys, self.poly_obj = [], [], []
        self.n_vt = self.n_vn = 0
        self.objects, self.groups, self.comments = [], [], 0
        self.face_refs = []          # the raw "v/vt/vn" tokens of each face corner
        current = None
        for line in path.read_text().splitlines():
            tag, _, rest = line.partition(" ")
            if tag == "v":
                self.v.append([float(x) for x in rest.split()[:3]])
            elif tag == "vt":
                self.n_vt += 1
            elif tag == "vn":
                self.n_vn += 1
            elif tag == "o":
                current = rest.strip()
                self.objects.append(current)
            elif tag == "g":
                self.groups.append(rest.strip())
            elif tag == "#":
                self.comments += 1
            elif tag == "f":
                toks = rest.split()
                self.face_refs.append(toks)
                self.polys.append([int(t.split("/")[0]) - 1 for t in toks])
                self.poly_obj.append(current)
        self.v = np.array(self.v)

    def triangles(self, obj=None):
        """Fan-triangulated faces (global vertex indices) of one object or all."""
        tris = []
        for p, o in zip(self.polys, self.poly_obj):
            if obj is None or o == obj:
                tris.extend([p[0], p[k], p[k + 1]] for k in range(1, len(p) - 1))
        return np.array(tris, dtype=np.int64)

    def shell(self, obj=None):
        """(V, T) of one object, re-indexed to its own vertices."""
        T = self.triangles(obj)
        used = np.unique(T)
        remap = -np.ones(len(self.v), dtype=np.int64)
        remap[used] = np.arange(len(used))
        return self.v[used], remap[T]


@pytest.fixture(scope="module")
def objs():
    return {stem: Obj(DATA / f"{stem}.obj") for stem in SHELLS}


@pytest.fixture(scope="module")
def arm():
    return json.loads((DATA / "arm.json").read_text())


@pytest.fixture(scope="module")
def tm(objs):
    """trimesh meshes of every file (all shells together), built from the file's own vertices."""
    return {stem: trimesh.Trimesh(o.v, o.triangles(), process=False) for stem, o in objs.items()}


# ----------------------------------------------------------------------------------------------
# Topology helpers
# ----------------------------------------------------------------------------------------------
def edge_report(T):
    """(max faces on an undirected edge, min faces on one, number of repeated half-edges)."""
    he = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])
    und = np.sort(he, axis=1)
    _, counts = np.unique(und, axis=0, return_counts=True)
    _, dcounts = np.unique(he, axis=0, return_counts=True)
    return counts.max(), counts.min(), int((dcounts > 1).sum())


def non_manifold_vertices(T, nv):
    """Vertices whose incident triangles do not form one edge-connected fan."""
    nt = len(T)
    he = np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]])       # he i = k*nt + t
    key = he[:, 0] * nv + he[:, 1]
    rev = he[:, 1] * nv + he[:, 0]
    order = np.argsort(key)
    pos = np.searchsorted(key[order], rev)
    twin = order[np.clip(pos, 0, len(order) - 1)]
    ok = key[twin] == rev
    i = np.flatnonzero(ok)
    t_i, k_i = i % nt, i // nt
    t_j, k_j = twin[i] % nt, (twin[i] // nt + 1) % 3
    # corner (t, k) has id k * nt + t; the start corner of a half-edge and the end corner of its
    # twin hold the same vertex and are adjacent in that vertex's fan.
    a = k_i * nt + t_i
    b = k_j * nt + t_j
    G = coo_matrix((np.ones(len(a)), (a, b)), shape=(3 * nt, 3 * nt))
    _, lab = connected_components(G, directed=False)
    vert = T.T.ravel()
    fans = np.unique(np.stack([vert, lab], axis=1), axis=0)[:, 0]
    counts = np.bincount(fans, minlength=nv)
    return np.flatnonzero(counts > 1)


def signed_volume(V, T):
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def tri_areas_angles(V, T):
    e0 = V[T[:, 1]] - V[T[:, 0]]
    e1 = V[T[:, 2]] - V[T[:, 1]]
    e2 = V[T[:, 0]] - V[T[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(e0, -e2), axis=1)

    def ang(u, w):
        c = -np.einsum("ij,ij->i", u, w) / (np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
        return np.degrees(np.arccos(np.clip(c, -1, 1)))

    return area, np.minimum(np.minimum(ang(e0, e1), ang(e1, e2)), ang(e2, e0))


def all_shells():
    return [(stem, shell) for stem, shells in SHELLS.items() for shell in shells]


# ----------------------------------------------------------------------------------------------
# Mesh validity
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("stem", list(SHELLS))
def test_trimesh_loads_file(stem):
    # As-is (process=False): nothing merged or dropped, so the face count is the file's.
    raw = trimesh.load(DATA / f"{stem}.obj", process=False, force="mesh")
    n_tri = len(Obj(DATA / f"{stem}.obj").triangles())
    assert len(raw.faces) == n_tri
    # Merged: UV seams split vertices on load; fused again, the surface must be closed.
    merged = trimesh.load(DATA / f"{stem}.obj", process=False, force="mesh")
    merged.merge_vertices(merge_tex=True, merge_norm=True)
    assert merged.is_watertight
    assert merged.is_winding_consistent
    assert merged.is_volume
    assert merged.volume > 0


@pytest.mark.parametrize("stem,shell", all_shells())
def test_shell_closed_manifold_outward(objs, stem, shell):
    V, T = objs[stem].shell(shell)
    most, least, repeated = edge_report(T)
    assert most == 2 and least == 2, "every edge in exactly two faces (closed, edge-manifold)"
    assert repeated == 0, "a half-edge used twice means inconsistent winding"
    assert len(non_manifold_vertices(T, len(V))) == 0
    assert signed_volume(V, T) > 0, "outward-facing"
    # One connected piece per shell.
    e = np.concatenate([T[:, [0, 1]], T[:, [1, 2]]])
    n, _ = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])),
                                           shape=(len(V), len(V))), directed=False)
    assert n == 1


@pytest.mark.parametrize("stem,shell", all_shells())
def test_no_degenerate_or_sliver_faces(objs, stem, shell):
    V, T = objs[stem].shell(shell)
    area, min_angle = tri_areas_angles(V, T)
    # 1e-9 m^2 = 0.001 mm^2: positions are stored to 1 um, so a zero-area face would show up as
    # ~1e-12; the smallest real faces here (pole fans of a 3.5 mm tendon) are ~0.02 mm^2.
    assert area.min() > 1e-9
    # Bones are contoured and relaxed: no angle below 5 deg (they reach about 9). Muscles are
    # swept cylinders: their thinnest triangles are the cap rings and pole fans of flat ends,
    # where a 48-segment fan has apex angles near 360/48 = 7.5 deg and the flat brachialis caps
    # go down to about 3 deg; 2 deg leaves room for rounding without admitting slivers.
    assert min_angle.min() > (2.0 if stem in MUSCLES else 5.0)
    # No duplicate vertices (contouring leftovers): all positions distinct at 1 um.
    assert len(np.unique(np.round(V * 1e6).astype(np.int64), axis=0)) == len(V)


@pytest.mark.parametrize("stem", list(SHELLS))
def test_triangle_budget(objs, arm, stem):
    n = len(objs[stem].triangles())
    # The brief's budget per muscle / per bone file: detailed enough to look anatomical, small
    # enough for interactive placement and a fast test suite.
    assert 5000 <= n <= 20000
    section = arm["muscles"] if stem in MUSCLES else arm["bones"]
    assert section[stem]["triangles"] == n


def test_forearm_holds_radius_and_ulna(objs, arm):
    o = objs["forearm"]
    assert o.objects == ["radius", "ulna"]
    for name in ("radius", "ulna"):
        assert arm["bones"]["forearm"]["objects"][name] == len(o.triangles(name))


@pytest.mark.parametrize("stem", MUSCLES)
def test_muscles_look_like_maya_exports(objs, arm, stem):
    o = objs[stem]
    sizes = np.array([len(p) for p in o.polys])
    # Quads, apart from the two pole fans (2 x segments triangles out of ~5000 faces: < 2 %).
    assert (sizes == 4).sum() > 0.95 * len(sizes)
    assert set(sizes) <= {3, 4}
    assert o.n_vt > 0 and o.n_vn > 0
    assert all(tok.count("/") == 2 and "" not in tok.split("/") for f in o.face_refs for tok in f)
    assert o.objects == [stem] and o.groups == [stem]
    assert o.comments >= 3                      # a header: what, who made it, units/frame
    # Normals agree with the outward winding (vn index = v index here).
    lines = (DATA / f"{stem}.obj").read_text().splitlines()
    vn = np.array([[float(x) for x in ln.split()[1:]] for ln in lines if ln.startswith("vn ")])
    assert len(vn) == len(o.v)
    assert np.allclose(np.linalg.norm(vn, axis=1), 1.0, atol=2e-6)   # unit to the 6 digits
    # UVs in [0, 1], and no face straddles the seam (its u values stay within one column: a
    # face wrapping from u = 1 back to 0 would smear the whole texture across it).
    vt = np.array([[float(x) for x in ln.split()[1:3]] for ln in lines if ln.startswith("vt ")])
    assert vt.min() >= 0.0 and vt.max() <= 1.0
    ti = [[int(tok.split("/")[1]) - 1 for tok in f] for f in o.face_refs]
    assert max(max(t) for t in ti) < len(vt)
    span = np.array([np.ptp(vt[t, 0]) for t in ti])
    # one column is 1/segments wide; 2e-6 covers the 6-digit rounding of the two ends.
    assert span.max() <= 1.0 / arm["muscles"][stem]["segments"] + 2e-6
    V, T = o.v, o.triangles()
    fn = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
    # Smooth vertex normals may disagree with a face only on tightly curved pole caps: allow 1 %.
    assert (np.einsum("ij,ij->i", fn, vn[T[:, 0]]) > 0).mean() > 0.99


# ----------------------------------------------------------------------------------------------
# Anatomy and frame
# ----------------------------------------------------------------------------------------------
def test_frame_and_hinge(objs, arm, tm):
    Vh = objs["humerus"].v
    length = Vh[:, 2].max() - Vh[:, 2].min()
    assert 0.28 < length < 0.33                    # "about 0.30 m" (an adult's is 0.28-0.33)
    assert abs(Vh[:, 2].max()) < 0.005             # head top at z ~ 0 (5 mm)
    Vf = objs["forearm"].v
    # Extended forearm: nothing above the olecranon tip (~ -0.28) and reaching the wrist (~ -0.55).
    assert Vf[:, 2].max() < -0.27 and Vf[:, 2].min() < -0.50
    hinge = arm["elbow_hinge"]
    axis, pivot = np.array(hinge["axis"]), np.array(hinge["pivot"])
    assert abs(np.linalg.norm(axis) - 1) < 1e-5    # unit, to the 6 digits written
    assert abs(axis[0]) > 0.95                     # medial-lateral within 18 deg (a carrying tilt)
    # The axis runs through the centres of trochlea and capitulum, so the pivot is inside the
    # distal humerus (positive signed distance), less than a trochlear radius (12 mm) deep, and
    # the forearm bones wrap it within 15 mm (trochlear radius + joint gap + margin).
    depth = trimesh.proximity.signed_distance(tm["humerus"], pivot[None, :])[0]
    assert 0.0 < depth < 0.012
    _, dist, _ = trimesh.proximity.closest_point(tm["forearm"], pivot[None, :])
    assert dist[0] < 0.015
    # Radius lateral of the ulna (supinated forearm).
    xr = objs["forearm"].shell("radius")[0][:, 0].mean()
    xu = objs["forearm"].shell("ulna")[0][:, 0].mean()
    assert xr > xu


def test_muscle_layout(objs, arm):
    Vb, Vr = objs["biceps"].v, objs["brachialis"].v
    Vh = objs["humerus"].v
    b = arm["muscles"]["biceps"]
    # Tendons thin (a few mm), belly 2-3 cm: half-widths of the rings.
    S = b["segments"]
    rings = Vb[:-2].reshape(b["rings"], S, 3)
    half = 0.5 * np.ptp(rings[:, :, 0], axis=1)
    # Tendons "a few mm" thick (under 5 mm radius), the belly "2-3 cm" (18-30 mm half-width).
    assert half[:8].max() < 0.005 and half[-8:].max() < 0.005
    assert 0.018 < half.max() < 0.03
    # Origin at the shoulder (within 2 cm of the head's top at z = 0) and in front of the head
    # (y > 2 cm; the head's front is at y ~ 0.02); insertion target 2-6 cm below the elbow
    # (hinge at z ~ -0.30), and the template tip within 3 cm of it (placement has work to do).
    origin, insertion = np.array(b["origin_tip"]), np.array(b["insertion_tip"])
    assert origin[2] > -0.02 and origin[1] > 0.02
    assert -0.36 < b["insertion_target"][2] < -0.32
    assert 0.01 < np.linalg.norm(insertion - b["insertion_target"]) < 0.03
    # Biceps anterior to the brachialis, brachialis anterior on the distal half of the humerus.
    band = lambda V: V[(V[:, 2] < -0.19) & (V[:, 2] > -0.23)]
    assert band(Vb)[:, 1].mean() > band(Vr)[:, 1].mean() > band(Vh)[:, 1].mean()
    # Brachialis on the distal half (starts below z = -0.12, i.e. 40 % down the humerus) and
    # crossing the elbow (hinge at -0.30) to the ulna.
    assert Vr[:, 2].max() < -0.12 and Vr[:, 2].min() < -0.31
    # Flat and broad: at least 1.8 times as wide as it is thick (a round muscle would be 1).
    mid = band(Vr)
    assert np.ptp(mid[:, 0]) > 1.8 * np.ptp(mid[:, 1])


# ----------------------------------------------------------------------------------------------
# Interpenetration (trimesh signed distance, positive inside)
# ----------------------------------------------------------------------------------------------
def max_depth(mesh: trimesh.Trimesh, points: np.ndarray) -> float:
    """Max over ``points`` of trimesh.proximity.signed_distance to ``mesh`` (0 if none inside).

    signed_distance ray-tests every point for its sign, which is slow; so only points inside the
    mesh's bounding box whose closest surface point has them behind its face are measured
    (a point the face test misjudges lies within a hair of the surface and cannot hold the max).
    """
    lo, hi = mesh.bounds
    pts = points[np.all((points >= lo) & (points <= hi), axis=1)]
    if len(pts) == 0:
        return 0.0
    cp, dist, tid = trimesh.proximity.closest_point(mesh, pts)
    behind = np.einsum("ij,ij->i", pts - cp, mesh.face_normals[tid]) < 0
    cand = pts[behind]
    if len(cand) == 0:
        return 0.0
    cand = cand[np.argsort(-dist[behind], kind="stable")[:300]]
    return float(max(0.0, trimesh.proximity.signed_distance(mesh, cand).max()))


DEPTH_CASES = [
    # (muscle, into, key in arm.json, low, high). The ranges are the brief's: enough overlap for
    # placement to resolve, not so much that a muscle starts inside a bone.
    ("biceps", "brachialis", "biceps_in_brachialis", 0.002, 0.005),
    ("brachialis", "humerus", "brachialis_in_humerus", 0.001, 0.004),
    # Must not penetrate by more than 1 mm (a tendon attachment may touch).
    ("biceps", "humerus", "biceps_in_humerus", 0.0, 0.001),
    ("biceps", "forearm", "biceps_in_forearm", 0.0, 0.001),
    ("brachialis", "forearm", "brachialis_in_forearm", 0.0, 0.001),
]


@pytest.mark.parametrize("muscle,into,key,low,high", DEPTH_CASES)
def test_interpenetration(objs, tm, arm, muscle, into, key, low, high):
    d = max_depth(tm[into], objs[muscle].v)
    assert low <= d <= high, f"{key}: {d * 1e3:.3f} mm"
    # arm.json records the same measurement (written to 1 um, so 2 um of slack).
    assert abs(arm["interpenetration_m"][key] - d) <= 2e-6


def test_bones_do_not_overlap(objs, tm):
    # Joint gaps are built in: no bone vertex inside another bone (0.1 mm: contouring noise).
    assert max_depth(tm["humerus"], objs["forearm"].v) < 1e-4
    assert max_depth(tm["forearm"], objs["humerus"].v) < 1e-4
    Vr, Tr = objs["forearm"].shell("radius")
    Vu, Tu = objs["forearm"].shell("ulna")
    assert max_depth(trimesh.Trimesh(Vu, Tu, process=False), Vr) < 1e-4
    assert max_depth(trimesh.Trimesh(Vr, Tr, process=False), Vu) < 1e-4


# ----------------------------------------------------------------------------------------------
# Constraints and activation
# ----------------------------------------------------------------------------------------------
def euler_xyz(deg):
    """XYZ Euler angles in degrees, x applied first (R = Rz Ry Rx)."""
    ax, ay, az = np.radians(deg)
    Rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    Ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    Rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def select(sel, V, base: Path):
    """Boolean mask of the vertices ``V`` a selector picks (plain numpy; trimesh for ``near``)."""
    (kind, arg), = sel.items()
    if kind == "box":
        return np.all((V >= np.array(arg["min"])) & (V <= np.array(arg["max"])), axis=1)
    if kind == "sphere":
        return np.linalg.norm(V - np.array(arg["center"]), axis=1) <= arg["radius"]
    if kind == "nodes":
        m = np.zeros(len(V), dtype=bool)
        m[np.asarray(arg, dtype=int)] = True
        return m
    if kind == "near":
        mesh = trimesh.load(base / arg["mesh"], process=False, force="mesh")
        lo, hi = mesh.bounds
        d = arg["distance"]
        m = np.zeros(len(V), dtype=bool)
        idx = np.flatnonzero(np.all((V >= lo - d) & (V <= hi + d), axis=1))
        if len(idx):
            _, dist, _ = trimesh.proximity.closest_point(mesh, V[idx])
            m[idx] = dist <= d
        return m
    if kind in ("all", "any"):
        masks = [select(s, V, base) for s in arg]
        return np.logical_and.reduce(masks) if kind == "all" else np.logical_or.reduce(masks)
    raise AssertionError(f"unknown selector {kind}")


def uses_near(sel):
    (kind, arg), = sel.items()
    return kind == "near" or (kind in ("all", "any") and any(uses_near(s) for s in arg))


def placed_biceps(objs):
    """The biceps moved rigidly by the last key of place_biceps.json's insertion manipulator.

    Rigid for the whole mesh is right only near the insertion (placement deforms the rest), which
    is the only place the placed pose is used.
    """
    c = next(c for c in json.loads((DATA / "place_biceps.json").read_text())["constraints"]
             if c.get("keys"))
    k = c["keys"][-1]
    p = np.array(c["pivot"])
    return p + np.array(k["translate"]) + (objs["biceps"].v - p) @ euler_xyz(k["rotate"]).T


@pytest.mark.parametrize("fname", ["place_biceps.json", "place_brachialis.json", "simulate_arm.json"])
def test_constraint_selectors(objs, fname):
    doc = json.loads((DATA / fname).read_text())
    assert doc["version"] == 1
    names = [c["name"] for c in doc["constraints"]]
    assert len(set(names)) == len(names)
    for c in doc["constraints"]:
        assert c["type"] in ("hard", "soft", "sliding")
        muscle = c.get("muscle", "biceps")
        poses = [objs[muscle].v]
        if fname == "simulate_arm.json" and muscle == "biceps" and "insertion" in c["name"]:
            poses.append(placed_biceps(objs))   # simulation normally runs on the placed biceps
        for V in poses:
            n = int(select(c["select"], V, DATA).sum())
            if uses_near(c["select"]):
                # Fascia / gliding bands cover a strip of the surface: at least 50 vertices
                # (a single ring of a muscle has 40-48), and not the whole muscle.
                assert 50 <= n < 0.8 * len(V), f"{c['name']}: {n}"
            else:
                # Attachment patches at the tendon tips: 8 mm spheres holding the tendon's last
                # ~8 mm, so a 400-2,000-tet cage (tendon nodes ~3.5 mm apart) has several nodes
                # in them: more than two 40-48-vertex rings (80) and far below a whole muscle
                # (10k+ vertices), i.e. a tip (measured 147-213).
                assert 80 <= n <= 400, f"{c['name']}: {n}"
        if c["type"] == "sliding":
            assert (DATA / c["surface"]).exists()
        if c["type"] in ("soft", "sliding"):
            assert c["stiffness"] > 0
        for k in c.get("keys", []):
            assert set(k) >= {"time", "translate", "rotate"}


def test_placement_key_lands_on_the_radius(objs, tm, arm):
    doc = json.loads((DATA / "place_biceps.json").read_text())
    by = {c["name"]: c for c in doc["constraints"]}
    assert "keys" not in by["origin"] and by["origin"]["type"] == "hard"
    ins = by["insertion"]
    keys = ins["keys"]
    assert keys[0]["time"] == 0.0 and keys[-1]["time"] == 0.5
    move = np.linalg.norm(keys[-1]["translate"])
    assert 0.01 <= move <= 0.04                        # "a couple of cm": 1-4 cm
    assert 1.0 <= np.abs(keys[-1]["rotate"]).max() <= 15.0   # "a few degrees": 1-15 deg
    V = placed_biceps(objs)
    picked = V[select(ins["select"], objs["biceps"].v, DATA)]
    # After the last key the held tip lies on the radius: within 3 mm of it (the tendon's axis
    # sits one tendon radius off the bone) and not inside it by more than 1 mm.
    radius = trimesh.Trimesh(*objs["forearm"].shell("radius"), process=False)
    _, dist, _ = trimesh.proximity.closest_point(radius, picked)
    assert dist.min() < 0.003
    assert max_depth(radius, picked) <= 0.001


def test_activation_curve():
    doc = json.loads((DATA / "activation.json").read_text())
    assert doc == {"version": 1, "keys": [{"time": 0.0, "value": 0.0},
                                          {"time": 0.5, "value": 1.0},
                                          {"time": 1.0, "value": 1.0}]}


# ----------------------------------------------------------------------------------------------
# Determinism
# ----------------------------------------------------------------------------------------------
def test_regeneration_is_byte_identical(tmp_path):
    out = tmp_path / "arm"
    subprocess.run([sys.executable, str(DATA / "make_arm.py"), str(out), "-q"], check=True,
                   timeout=120)
    for name in GENERATED:
        assert (out / name).read_bytes() == (DATA / name).read_bytes(), name
