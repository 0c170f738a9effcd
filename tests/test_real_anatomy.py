"""`muscle tetra` and `muscle check` on real, segmentation-derived anatomy (issue #14).

The three BodyParts3D muscles in ``sample_data/bodyparts3d/`` (STL, millimetres) are meshed
raw, through the CLI, at 500, 2,000 and 10,000 tets. Every figure the issue asks for is measured
here independently of the package where that is cheap: the STL is parsed with numpy from its
bytes (vertices merged where they are bitwise equal, as meshio does), the cage is read back from
the VTU with meshio, and the tet volumes, dihedral angles, boundary, containment and outside
distances are computed here (numpy, trimesh) and compared with the command's report.

Measured (2026-12, AMD EPYC, 2 cores, the other one busy with another job; `muscle tetra` wall
time from the report, one run each; see benchmarks/RESULTS.md for the timing benchmark):

| muscle | target | tets | min dihedral deg | volume error | max outside mm | s |
|---|---|---|---|---|---|---|
| FMA37686 long head of biceps | 500 | 497 | 8.29 | -0.31 % | 4.89 | 21.5 |
| FMA37686 long head of biceps | 2,000 | 2,073 | 8.38 | -0.29 % | 3.01 | 18.8 |
| FMA37686 long head of biceps | 10,000 | 10,388 | 8.07 | -0.18 % | 1.42 | 27.8 |
| FMA37684 short head of biceps | 500 | 517 | 8.05 | -0.16 % | 5.23 | 28.8 |
| FMA37684 short head of biceps | 2,000 | 2,057 | 8.66 | -0.22 % | 3.50 | 23.3 |
| FMA37684 short head of biceps | 10,000 | 10,713 | 8.00 | -0.20 % | 6.95 | 27.1 |
| FMA37668 brachialis | 500 | 490 | 8.35 | -0.19 % | 6.21 | 42.6 |
| FMA37668 brachialis | 2,000 | 1,959 | 8.61 | -0.15 % | 3.46 | 39.3 |
| FMA37668 brachialis | 10,000 | 10,668 | 8.32 | -0.14 % | 1.62 | 47.2 |

The nine slow cases take 4 min 40 s on 2 cores (`pytest -m slow`). The `check` tests at the end
are fast and run with `make test`: 4.4 s for the four (2.4 s for the first, which loads numba's
cached kernels, then 0.6-0.8 s per file).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import SAMPLE

BP3D = SAMPLE / "bodyparts3d"
MUSCLES = {"FMA37686": "long head of biceps", "FMA37684": "short head of biceps", "FMA37668": "brachialis"}
TARGETS = (500, 2000, 10000)
MM = 1e-3


# --- independent readers and measures --------------------------------------------------------------
def raw_stl_triangles(path: Path) -> np.ndarray:
    """(t,3,3) float64 mm: the triangles of a binary STL, read from its bytes (80-byte header,
    uint32 count, 50-byte records: normal, three vertices as float32, attribute)."""
    b = path.read_bytes()
    n = int(np.frombuffer(b, np.uint32, 1, 80)[0])
    assert len(b) == 84 + 50 * n, f"{path} is not a binary STL"
    rec = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    return np.frombuffer(b, rec, n, 84)["v"].astype(np.float64)


def merged(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique vertices (n,3) and triangles (t,3) of ``tri`` (t,3,3), bitwise-equal corners merged."""
    V, inv = np.unique(tri.reshape(-1, 3), axis=0, return_inverse=True)
    return V, inv.reshape(-1, 3)


def enclosed_volume(tri: np.ndarray) -> float:
    """Signed volume (units^3) enclosed by the triangles ``tri`` (t,3,3), divergence theorem."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def min_dihedral_deg(X: np.ndarray, T: np.ndarray) -> float:
    """Smallest interior dihedral angle (degrees) over the tets: at each edge (i, j), the angle
    between the other two vertices projected onto the plane normal to the edge (not the package's
    face-normal formula)."""
    best = 180.0
    for i, j, k, l in ((0, 1, 2, 3), (0, 2, 1, 3), (0, 3, 1, 2), (1, 2, 0, 3), (1, 3, 0, 2), (2, 3, 0, 1)):
        a, b = X[T[:, i]], X[T[:, j]]
        e = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)

        def perp(p):  # called in this iteration only, so a and e are this iteration's
            d = p - a  # noqa: B023
            return d - np.einsum("ij,ij->i", d, e)[:, None] * e  # noqa: B023

        u, w = perp(X[T[:, k]]), perp(X[T[:, l]])
        c = np.einsum("ij,ij->i", u, w) / (np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
        best = min(best, float(np.degrees(np.arccos(np.clip(c, -1, 1))).min()))
    return best


def boundary_triangles(T: np.ndarray) -> np.ndarray:
    """(b,3) outward boundary triangles of the positively oriented tets ``T`` (m,4)."""
    faces = np.concatenate([T[:, [1, 2, 3]], T[:, [0, 3, 2]], T[:, [0, 1, 3]], T[:, [0, 2, 1]]])
    _, inv, cnt = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    return faces[cnt[inv.ravel()] == 1]


def segment_crosses_triangle(p, q, a, b, c) -> bool:
    """Does the segment p-q pass through the inside of the triangle a, b, c (Moller-Trumbore,
    strict: a segment that only touches the triangle's border, or ends on it, as the edges of two
    triangles sharing a corner do, does not count)?"""
    d, e1, e2 = q - p, b - a, c - a
    h = np.cross(d, e2)
    det = e1 @ h
    if abs(det) < 1e-30:
        return False
    s = p - a
    u = (s @ h) / det
    qv = np.cross(s, e1)
    v = (d @ qv) / det
    t = (e2 @ qv) / det
    return 0 < u and 0 < v and u + v < 1 and 0 < t < 1


def triangles_cross(A: np.ndarray, B: np.ndarray) -> bool:
    """Do two triangles (3,3) cross? Two non-coplanar triangles in general position do iff an edge
    of one passes through the inside of the other."""
    return any(segment_crosses_triangle(X[i], X[(i + 1) % 3], *Y) for X, Y in ((A, B), (B, A)) for i in range(3))


def corner_angles_deg(tri: np.ndarray) -> np.ndarray:
    """(t,) float64: the smallest corner angle (degrees) of each triangle (t,3,3)."""
    out = []
    for i in range(3):
        u = tri[:, (i + 1) % 3] - tri[:, i]
        w = tri[:, (i + 2) % 3] - tri[:, i]
        c = np.einsum("ij,ij->i", u, w) / (np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
        out.append(np.degrees(np.arccos(np.clip(c, -1, 1))))
    return np.min(out, axis=0)


def shell_count(F: np.ndarray, n: int) -> int:
    """Connected pieces of the triangles ``F`` (t,3) over ``n`` vertices (vertices joined by edges)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    k, _ = connected_components(coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n)), directed=False)
    return int(k)


# --- tetra at 500, 2,000 and 10,000 tets ------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("target", TARGETS)
@pytest.mark.parametrize("stem", list(MUSCLES))
def test_raw_muscle_tetra(cli, tmp_path, stem, target):
    """The issue's bars on a raw BodyParts3D muscle: exit 0, tets within +-15 % of the target, none
    inverted, every dihedral at least 5 degrees, the cage's volume within 3 % of the surface's,
    every render vertex embedded and the largest outside distance reported."""
    src = BP3D / f"{stem}.stl"
    out, rep = tmp_path / f"{stem}.vtu", tmp_path / f"{stem}.json"
    r = cli("tetra", src, "-o", out, "--units", "mm", "--target-tets", target, "--report", rep)
    assert r.code == 0, r.err
    check_cage_of(src, out, json.loads(rep.read_text()), target)


@pytest.mark.slow
def test_raw_long_head_enclose(cli, tmp_path):
    """Issue #14's "--enclose works on it": the raw long head at 2,000 tets with --enclose puts
    every render vertex inside the cage by the margin, checked here by trimesh's ray test and
    distance on the cage's boundary, with tets within +-15 %, none inverted and every dihedral
    at least 5 degrees. The cage grows (measured 2026-12-21: +18.3 % volume, 2,171 tets, min
    dihedral 7.4 degrees, 17 s): that is what enclosing the scan's bumps costs at this size."""
    import meshio
    import trimesh

    out, rep = tmp_path / "long.vtu", tmp_path / "long.json"
    r = cli("tetra", BP3D / "FMA37686.stl", "-o", out, "--units", "mm", "--target-tets", 2000, "--enclose",
            "--report", rep)
    assert r.code == 0, r.err
    d = json.loads(rep.read_text())
    m = meshio.read(out)
    X, T = np.asarray(m.points, dtype=np.float64), np.asarray(m.cells_dict["tetra"], dtype=np.int64)
    assert abs(len(T) / 2000 - 1) <= 0.15 and d["inverted_tets"] == 0
    assert min_dihedral_deg(X, T) >= 5.0
    faces = np.sort(T[:, [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]]].reshape(-1, 3), axis=1)
    uniq, count = np.unique(faces, axis=0, return_counts=True)
    oriented = T[:, [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]]].reshape(-1, 3)
    keys = {tuple(f) for f in uniq[count == 1]}
    boundary = np.array([f for f, k in zip(oriented, map(tuple, faces)) if k in keys])
    cage = trimesh.Trimesh(X, boundary, process=False)
    P = obj_vertices(tmp_path / "long.render.obj")
    assert cage.contains(P).all()
    margin_mm = d["enclose"]["margin_m"] / MM
    # the report's own minimum is the margin (to rounding); trimesh's distance, independent, agrees
    # to 1e-6 mm (float64 closest points on a ~300 mm mesh)
    dist = trimesh.proximity.closest_point(cage, P)[1]
    assert dist.min() >= margin_mm - 1e-6, dist.min()


def check_cage_of(src: Path, out: Path, d: dict, target: int) -> None:
    """The assertions of `test_raw_muscle_tetra` on the cage ``out`` made from ``src`` and its
    report ``d`` (a function, so that a cage made outside pytest can be checked too)."""
    import meshio
    import trimesh

    tri = raw_stl_triangles(src)
    V, _ = merged(tri)
    m = meshio.read(out)
    assert bytes(np.asarray(m.field_data["units"], dtype=np.uint8)) == b"mm"   # so X is in mm, like the STL
    X = np.asarray(m.points, dtype=np.float64)
    T = np.asarray(m.cells_dict["tetra"], dtype=np.int64)

    # the bars (requirements, not measurement tolerances)
    assert len(T) == d["tets"]
    assert abs(len(T) / target - 1) <= 0.15, d["search"]
    a = X[T[:, 0]]
    vol = np.einsum("ij,ij->i", X[T[:, 1]] - a, np.cross(X[T[:, 2]] - a, X[T[:, 3]] - a)) / 6.0
    assert int((vol <= 0).sum()) == 0 == d["inverted_tets"]
    dmin = min_dihedral_deg(X, T)
    assert dmin >= 5.0
    surf_vol = enclosed_volume(tri)           # mm^3, debris shells included, as the command counts it
    vol_err = vol.sum() / surf_vol - 1.0
    assert abs(vol_err) <= 0.03

    # the report says what the file holds. Tolerances: the same sums and angles in another order or
    # formula, in float64 (round-off ~1e-13 relative; measured <= 3e-13); 1e-9 is far below any
    # figure's meaning and far above that. The STL's float32 coordinates are exact in float64.
    assert d["surface_volume_m3"] == pytest.approx(surf_vol * MM**3, rel=1e-9)
    assert d["volume_error"] == pytest.approx(vol_err, abs=1e-9)
    assert d["dihedral_min_deg"] == pytest.approx(dmin, abs=1e-6)

    # every render vertex embedded: as many as the STL has distinct vertices, and the embedding
    # carries each of them (weights reproduce them to round-off: 1e-9 mm is a millionth of a
    # micrometre, at coordinates of ~1,000 mm whose float64 spacing is 1e-13 mm)
    et = np.asarray(m.field_data["embed_tet"], dtype=np.int64).reshape(-1)   # meshio: (k, 1)
    ew = np.asarray(m.field_data["embed_weights"], dtype=np.float64)
    assert len(et) == len(V) == d["embedding"]["vertices"]
    P = np.einsum("kj,kjd->kd", ew, X[T[et]])
    from scipy.spatial import cKDTree

    gap, _ = cKDTree(P).query(V)
    assert gap.max() < 1e-9

    # the largest outside distance is reported, and is what trimesh measures to the cage boundary
    # (its exact closest point: the same geometry, so 1e-9 relative)
    out_max = d["embedding"]["outside_max_m"]
    assert isinstance(out_max, float) and math.isfinite(out_max)
    cage = trimesh.Trimesh(X, boundary_triangles(T), process=False)
    assert cage.is_watertight
    outside = ~cage.contains(V)
    _, dist, _ = trimesh.proximity.closest_point(cage, V)
    assert out_max == pytest.approx(dist[outside].max() * MM, rel=1e-9)
    # the outside count, up to the vertices on the boundary: trimesh's ray containment called a
    # vertex 1.4e-6 mm outside inside (FMA37684 at 2,000; the command's barycentric test and its
    # distance agree on 1.4e-6 mm). A band of 1e-4 mm (0.1 um) is 70 times that, and the mm-sized
    # figures above are 10,000 times it.
    near = dist < 1e-4
    clear_out = int((outside & ~near).sum())
    assert clear_out <= d["embedding"]["outside"] <= clear_out + int(near.sum())


# --- check on the raw muscles (fast) ----------------------------------------------------------------
@pytest.mark.parametrize("stem", list(MUSCLES))
def test_check_names_shells_intersections_and_what_tetra_does(cli, stem):
    """`muscle check --units mm` on a raw muscle exits 0 and says what tetra will meet: the shells,
    the self-intersections and the slivers, each with what tetra does about it; counted here from
    the STL's bytes."""
    src = BP3D / f"{stem}.stl"
    r = cli("check", "--units", "mm", src)
    assert r.code == 0, r.err
    assert r.err == ""                                  # in mm it is a body part's size: no warning
    tri = raw_stl_triangles(src)
    V, F = merged(tri)
    shells = shell_count(F, len(V))
    ang = corner_angles_deg(tri)
    slivers = int((ang < 5.0).sum())
    assert shells > 1 and slivers > 0                   # the point of the data: none of it is clean
    assert f"vertices {len(V)}, faces {len(F)}" in r.out
    assert f"components {shells}" in r.out
    head = f"{src}: surface usable, 3 finding(s): tetra --target-tets meshes it as said below"
    assert r.out.startswith(head), r.out
    line = next(ln for ln in r.out.splitlines() if ln.startswith("  shells "))
    assert line.startswith(f"  shells {shells}, self-intersecting triangles ")
    # the corner angle printed to 2 digits: the same float32 corners, so the same digits
    assert line.endswith(f"sliver triangles {slivers} (min corner {ang.min():.2g} deg)"), line
    assert f"  - {shells - 1} debris shell(s) besides the main one of" in r.out
    assert "tetra leaves them out of the cage (those inside the muscle merge into it)" in r.out
    assert "tetra meshes through them (inside/outside by winding number)" in r.out
    assert f"  - {slivers} sliver triangles" in r.out and "tetra remeshes the cage surface" in r.out

    # the first intersecting pair it names (1-based faces, as in the file) really crosses, and the
    # point is their six corners' mean, printed to 4 digits in metres
    f = next(ln for ln in r.out.splitlines() if "self-intersecting triangles (" in ln)
    n_tri = int(line.split("self-intersecting triangles ")[1].split(",")[0])
    assert f.startswith(f"  - {n_tri} self-intersecting triangles (") and n_tri > 0
    i, j = (int(x) - 1 for x in f.split("first faces ")[1].split(" near")[0].split(" and "))
    assert triangles_cross(tri[i], tri[j])
    assert not triangles_cross(tri[i], tri[j] + 1000.0)  # the checker can say no (1 m away)
    at = tri[[i, j]].reshape(-1, 3).mean(axis=0) * MM
    assert f"near [{at[0]:.4g}, {at[1]:.4g}, {at[2]:.4g}] m)" in f


def test_check_mm_file_without_units_asks_for_mm(cli):
    """Read as metres, the long head (346 mm long) is 346 m: check warns on stderr, naming
    --units mm, and goes on (exit 0)."""
    src = BP3D / "FMA37686.stl"
    r = cli("check", src)
    assert r.code == 0, r.err
    V, _ = merged(raw_stl_triangles(src))
    L = float(np.ptp(V, axis=0).max())                  # mm in the file, so metres as read
    assert L == pytest.approx(346, abs=0.5)
    assert r.err.strip() == f"muscle check: {src}: {L:.3g} m long: did you mean --units mm?"


def obj_vertices(path: Path) -> np.ndarray:
    """(n,3) float64: the ``v`` lines of an OBJ, parsed here."""
    rows = [ln.split()[1:4] for ln in path.read_text().splitlines() if ln.startswith("v ")]
    return np.asarray(rows, dtype=np.float64)


@pytest.mark.slow
def test_place_real_long_head_moves_about_as_far_as_its_manipulator_and_settles(cli, tmp_path):
    """Issue #14's place bar on the raw long head (tetra at 2,000 tets, tendons by geometry): its
    origin moved 5 mm up (place_long.json) against the humerus and the radius, which its scan
    mesh overlaps, run until at rest: the render mesh moves on average at most 1.5x the move
    (it moved 18.7 mm before the contact ramp), the report and console say settled, and no
    vertex ends deeper in a bone than the offset + 0.5 mm allows outside it.

    Measured (2026-12-21): mean render displacement 5.04 mm, settled at 2.3 s, max penetration
    0.05 mm (the radius), 3 of 230 steps unconverged (reported); 51 s with the tetra."""
    cage = tmp_path / "long.vtu"
    r = cli("tetra", BP3D / "FMA37686.stl", "-o", cage, "--units", "mm", "--target-tets", 2000, "--tendon", "auto")
    assert r.code == 0, r.err
    cons = json.loads((BP3D / "place_long.json").read_text())
    move = max(float(np.linalg.norm(k["translate"])) for c in cons["constraints"] for k in c.get("keys", []))
    assert move == pytest.approx(5.0)                   # mm: the file's unit
    out, obj, rep = tmp_path / "placed.vtu", tmp_path / "placed.obj", tmp_path / "place.json"
    r = cli("place", cage, "--constraints", BP3D / "place_long.json", "--bone", BP3D / "FMA23130.stl",
            "--bone", BP3D / "FMA23464.stl", "--material", "fixed_corotated", "--settle", "auto",
            "--damping-mass", 5, "--tol", 1e-3, "-o", out, "--render-out", obj, "--report", rep)
    assert r.code == 0, r.err
    d = json.loads(rep.read_text())
    assert d["settled"] is True and "not settled" not in r.out + r.err
    before = obj_vertices(tmp_path / "long.render.obj")   # the artist's mesh, as embedded
    after = obj_vertices(obj)
    assert before.shape == after.shape and len(before) == d["scene"]["render_vertices"]
    mean = float(np.linalg.norm(after - before, axis=1).mean())
    # 1.5x the move is the bar; below 0.3x would mean the origin's move did not carry
    assert 0.3 * move < mean < 1.5 * move, mean
    offset_mm = d["options"]["collision_offset_m"] / MM
    assert max(d["max_penetration_m"].values()) / MM < offset_mm + 0.5


def _place(cli, tmp_path, cage, cons, bones, muscles, tag):
    """Place as pipelines/arm_bodyparts3d.yaml does (0.2 mm hull, run until at rest); the
    report and the placed render vertices (mm)."""
    out, obj, rep = tmp_path / f"{tag}.vtu", tmp_path / f"{tag}.obj", tmp_path / f"{tag}.json"
    args = [a for b in bones for a in ("--bone", BP3D / f"{b}.stl")] + [a for m in muscles for a in ("--muscle", m)]
    r = cli("place", cage, "--constraints", BP3D / cons, *args, "--material", "fixed_corotated", "--settle", "auto",
            "--damping-mass", 5, "--tol", 1e-3, "--collision-offset", 0.2, "-o", out, "--render-out", obj,
            "--report", rep, "--sdf-cache", tmp_path / "sdf")
    assert r.code == 0, r.err
    assert "not settled" not in r.out + r.err
    return json.loads(rep.read_text()), obj_vertices(obj), out


def _inside_depths(stem, P, trimesh):
    """(k,) mm: for each point of P (k,3) mm that trimesh's ray test puts inside the raw scan
    mesh ``stem``, its distance to that mesh (an independent check of our SDF's penetration)."""
    V, T = merged(raw_stl_triangles(BP3D / f"{stem}.stl"))
    scan = trimesh.Trimesh(V, T, process=False)
    inside = scan.contains(P)
    return trimesh.proximity.closest_point(scan, P[inside])[1] if inside.any() else np.zeros(0)


@pytest.mark.slow
def test_place_real_heads_against_the_bones_and_each_other(cli, tmp_path):
    """Issue #14's "place against the humerus and each other" on the raw scans, as the demo
    does it: the long head (2,000 tets) against the humerus, the radius and the brachialis
    straight from its scan (a 500-tet cage: the collider is its embedded render surface, the
    artist's mesh, whatever the cage size), then the short head (2,000) against the humerus, the
    brachialis and the placed long head. The muscles are grid SDFs (the default
    --muscle-collider): with the BVH and the 1 mm hull the long head left 325 of 350 steps
    unconverged, did not settle in 3 s and ended 1.75 mm inside the placed brachialis
    (2026-12-21). Bars: the issue's (settled, mean render displacement within 1.5x of the 5 mm
    moves, no colliding vertex deeper than the offset + 0.5 mm), the depth checked independently
    by trimesh for the long head in the brachialis: no placed vertex both inside the scan mesh by
    ray test and farther than offset + 0.5 mm from it. The heads share their distal tendon: the
    short head's attachments (render vertices in a tet with a hard node) do not collide with the
    long head, and the report gives their depth apart.

    Measured (2026-12-21; this and the bones-only test take 99 s together): long head 205 steps, 2
    unconverged (reported), settled 1.55 s after the last key, 0.33 -> 0 mm in the brachialis,
    mean render displacement 2.84 mm (the origin moved 5 mm, the insertion held); short head 140
    steps, 1 unconverged, settled 0.90 s after, 1.35 -> 0 mm in the long head, its attachments
    1.12 mm in it (the common tendon), mean displacement 4.08 mm."""
    trimesh = pytest.importorskip("trimesh")
    cages = {}
    for src, tag, n in (("FMA37686", "long", 2000), ("FMA37668", "brachialis", 500), ("FMA37684", "short", 2000)):
        cages[tag] = tmp_path / f"{tag}.vtu"
        r = cli("tetra", BP3D / f"{src}.stl", "-o", cages[tag], "--units", "mm", "--target-tets", n, "--tendon", "auto")
        assert r.code == 0, r.err
    bar = 0.2 + 0.5     # mm: the offset + 0.5 mm
    d, after, long_placed = _place(cli, tmp_path, cages["long"], "place_long.json", ["FMA23130", "FMA23464"],
                                   [cages["brachialis"]], "long_placed")
    assert d["scene"]["colliders"] == ["FMA23130", "FMA23464", "brachialis"]
    assert d["contact_ramp"]["start_inside"]["brachialis"]["vertices"] > 0    # the scans overlap
    assert max(d["max_penetration_m"].values()) / MM < bar
    mean = float(np.linalg.norm(after - obj_vertices(tmp_path / "long.render.obj"), axis=1).mean())
    assert 0.3 * 5.0 < mean < 1.5 * 5.0, mean           # mm; the 5 mm move of place_long.json
    dist = _inside_depths("FMA37668", after, trimesh)
    assert not np.any(dist > bar), (len(dist), float(dist.max()))
    d, after, _ = _place(cli, tmp_path, cages["short"], "place_short.json", ["FMA23130"],
                         [cages["brachialis"], long_placed], "short_placed")
    assert max(d["max_penetration_m"].values()) / MM < bar
    att = d["scene"]["attached_render_vertices"]
    assert 0 < att < d["scene"]["render_vertices"] / 5        # the two ends' tets only
    assert set(d["max_penetration_attachments_m"]) == {"brachialis", "long_placed"}
    mean = float(np.linalg.norm(after - obj_vertices(tmp_path / "short.render.obj"), axis=1).mean())
    assert 0.3 * 5.0 < mean < 1.5 * 5.0, mean
