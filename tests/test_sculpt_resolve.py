"""`muscle sculpt-resolve`: stop sculpted vertices at the first collider hit."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from muscle_cli.geometry.bvh import BVH
from muscle_cli.geometry.resolve import resolve
from muscle_cli.io.meshes import write_surface
from muscle_cli.io.obj import ObjMesh, read_obj


def _sheet(n=30, z=0.03):
    """An open square sheet of (n+1)^2 vertices at height z, 10 cm wide."""
    u = np.linspace(-0.05, 0.05, n + 1)
    X, Y = np.meshgrid(u, u, indexing="ij")
    V = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    T = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, T


@pytest.fixture
def scene(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.02)
    V1, T = _sheet()
    V2 = V1.copy()
    r = np.linalg.norm(V1[:, :2], axis=1)
    V2[:, 2] -= 0.05 * np.clip(1 - r / 0.04, 0, 1)        # a push of up to 5 cm down through the ball
    V2[:, 0] += 0.01 * np.clip(1 - r / 0.04, 0, 1)        # and a bit sideways: oblique rays
    p1, p2, pc = tmp_path / "s1.obj", tmp_path / "s2.obj", tmp_path / "ball.obj"
    write_surface(p1, ObjMesh.from_triangles(V1, T))
    write_surface(p2, ObjMesh.from_triangles(V2, T))
    write_surface(pc, ObjMesh.from_triangles(np.asarray(ball.vertices), np.asarray(ball.faces)))
    return p1, p2, pc, ball


@pytest.mark.parametrize("offset", [0.0, 0.002])
def test_resolved_vertices_stay_outside(cli, tmp_path, scene, offset):
    p1, p2, pc, ball = scene
    out = tmp_path / "res.obj"
    r = cli("sculpt-resolve", p1, p2, "-o", out, "--collider", pc, "--offset", offset, "--report", tmp_path / "r.json")
    assert r.code == 0, r.err
    V1, V2, V3 = read_obj(p1).vertices, read_obj(p2).vertices, read_obj(out).vertices
    rep = json.loads((tmp_path / "r.json").read_text())
    moved = np.any(V1 != V2, axis=1)
    assert rep["moved"] == int(moved.sum()) and rep["stopped"] > 20
    bvh = BVH.build(np.asarray(ball.vertices), np.asarray(ball.faces, dtype=np.int64))
    # no moved vertex inside the ball: generalised winding number below 1/2 (exact sum); trimesh's
    # ray-parity `contains` agrees wherever it is reliable, i.e. away from the surface (it calls
    # points 1 nm outside "inside"), so it is checked beyond 1 micrometre only
    assert np.all(bvh.winding_number(V3[moved]) < 0.5)
    _, dist_all, _ = bvh.closest(V3[moved])
    far = dist_all > 1e-6
    assert not ball.contains(V3[moved][far]).any()
    # no resolved segment from s1 crosses a ball triangle (the segment stops at or before the hit)
    assert not bvh.segments_hit(V1[moved], V3[moved]).any()
    if offset:
        stopped = np.any(V3[moved] != V2[moved], axis=1)
        # every stopped vertex at least the offset from the ball (bisection to 2^-60 of the motion)
        assert dist_all[stopped].min() >= offset - 1e-9
    # vertices the sculpt did not move come back as in s2, text and all
    src = p2.read_text().splitlines()
    dst = out.read_text().splitlines()
    vi = [i for i, l in enumerate(src) if l.startswith("v ")]
    for k, i in enumerate(vi):
        if not moved[k]:
            assert src[i] == dst[i]


def test_sculpt_touching_nothing_is_returned_bitwise(cli, tmp_path, scene):
    p1, p2, pc, ball = scene
    far = tmp_path / "far.obj"
    write_surface(far, ObjMesh.from_triangles(np.asarray(ball.vertices) + [1.0, 0, 0], np.asarray(ball.faces)))
    out = tmp_path / "res.obj"
    r = cli("sculpt-resolve", p1, p2, "-o", out, "--collider", far, "--report", tmp_path / "r.json")
    assert r.code == 0, r.err
    assert out.read_bytes() == p2.read_bytes()
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["stopped"] == 0 and rep["colliders_skipped"] == [str(far)]


def test_topology_mismatch_exits_2(cli, tmp_path, scene):
    p1, p2, pc, _ = scene
    V, T = _sheet(n=10)
    other = tmp_path / "other.obj"
    write_surface(other, ObjMesh.from_triangles(V, T))
    r = cli("sculpt-resolve", p1, other, "-o", tmp_path / "o.obj", "--collider", pc)
    assert r.code == 2 and "has 121 vertices but" in r.err and "has 961" in r.err


def test_resolve_function_matches_first_hit():
    """Straight rays into a ball stop exactly on its surface (to the ray-triangle round-off)."""
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.02)
    bvh = BVH.build(np.asarray(ball.vertices), np.asarray(ball.faces, dtype=np.int64))
    V1 = np.array([[0.0, 0.0, 0.05], [0.003, 0.001, 0.05], [0.1, 0.0, 0.05]])
    V2 = V1 - [0, 0, 0.06]
    res = resolve(V1, V2, [bvh])
    hits = ball.ray.intersects_location(V1[:2], V2[:2] - V1[:2], multiple_hits=True)
    first = {}
    for loc, ri in zip(hits[0], hits[1]):
        if ri not in first or loc[2] > first[ri][2]:
            first[ri] = loc
    for i in range(2):
        # stopped on the hit, backed off by the 1 nm minimum clearance along the ray
        assert np.allclose(res.V[i], first[i], atol=1.5e-9)
        assert np.linalg.norm(res.V[i] - first[i]) > 0
    assert np.array_equal(res.V[2], V2[2]) and res.stopped.tolist() == [True, True, False]


def test_vertices_starting_inside_are_left_and_counted(cli, tmp_path):
    """The method assumes s1 resolved; vertices already inside are not 'stopped on the way out'."""
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.02)
    bvh = BVH.build(np.asarray(ball.vertices), np.asarray(ball.faces, dtype=np.int64))
    V1 = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.05]])      # the first starts at the ball's centre
    V2 = V1 + [0.0, 0.0, -0.06]
    res = resolve(V1, V2, [bvh])
    assert res.started_inside.tolist() == [True, False]
    assert np.array_equal(res.V[0], V2[0]) and res.stopped.tolist() == [False, True]
