"""`muscle tetra --enclose`: a cage whose surface contains every render vertex by a margin."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from conftest import SAMPLE

from muscle_cli.errors import ComputeError
from muscle_cli.geometry.bvh import BVH
from muscle_cli.geometry.enclose import enclose
from muscle_cli.geometry.remesh import self_intersections
from muscle_cli.io.cage import boundary_faces, read_cage


def _depths(cage):
    """Signed distances (k,) m of the cage's render vertices to its boundary (< 0 inside)."""
    phi, _, _, _ = BVH.build(cage.points, boundary_faces(cage.tets)).signed_distance(cage.render.vertices)
    return phi


@pytest.mark.parametrize("margin", [None, 5e-4])
def test_sample_biceps_cage_encloses_its_render_mesh(cli, tmp_path, margin):
    out, rp = tmp_path / "e.vtu", tmp_path / "e.json"
    args = ["tetra", SAMPLE / "biceps.obj", "-o", out, "--target-tets", 1500, "--enclose", "--report", rp]
    if margin is not None:
        args += ["--enclose-margin", margin]
    r = cli(*args)
    assert r.code == 0, r.err
    m = 1e-4 if margin is None else margin
    rep = json.loads(rp.read_text())
    cage = read_cage(out)
    phi = _depths(cage)
    # every render vertex inside by the margin; TetGen keeps the boundary triangles (it may split
    # them, never move them), so the tets' boundary is the pushed surface to round-off (1e-12 m)
    assert phi.max() <= -m + 1e-12
    assert rep["embedding"]["outside"] == 0 and rep["enclose"]["render_min_inside_m"] >= m
    e = rep["enclose"]
    assert e["margin_m"] == m and e["render_not_inside_before"] > 0 and e["iterations"] >= 1
    # local pushes, not a uniform offset by the largest outside distance: that would add about
    # (largest outside + margin) x area, 40 % of the volume at the default margin; the pushes add
    # under half of that (measured 7 % and 15 %)
    from muscle_cli.geometry.surface import triangle_areas

    area = triangle_areas(cage.points, boundary_faces(cage.tets)).sum()
    uniform = (e["render_outside_max_before_m"] + m) * area / e["volume_before_m3"]
    assert 0 < e["volume_increase"] < 0.5 * uniform
    assert e["push_mean_m"] < 0.5 * e["push_max_m"]
    assert rep["volume_m3"] == pytest.approx(e["volume_after_m3"], rel=1e-9)
    assert rep["inverted_tets"] == 0 and rep["dihedral_min_deg"] >= 3.0
    assert abs(rep["tets"] / 1500 - 1) <= 0.15
    assert "enclose" in rep["components"]
    B = boundary_faces(cage.tets)
    assert len(self_intersections(cage.points, B)) == 0
    assert "0 outside (enclosed by" in r.out


def test_enclose_pushes_only_where_points_stick_out():
    """A coarse sphere around a fine one 1 mm smaller, with a few points of a 2 mm bump poking
    out on +z: only the cage vertices near the bump move; the rest stay exactly put."""
    cage = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    V, F = np.asarray(cage.vertices), np.asarray(cage.faces, dtype=np.int64)
    inner = np.asarray(trimesh.creation.icosphere(subdivisions=4, radius=0.019).vertices)
    bump = inner[inner[:, 2] > 0.0185] * (0.022 / 0.019)
    P = np.concatenate([inner, bump])
    e = enclose(V, F, P, 1e-4)
    phi, _, _, _ = BVH.build(e.V, F).signed_distance(P)
    assert phi.max() <= -1e-4 + 1e-15            # inside by the margin (round-off of phi)
    assert e.min_inside_m == pytest.approx(-phi.max(), abs=1e-15)
    far = V[:, 2] < 0.01
    assert far.sum() > 0.5 * len(V) and np.array_equal(e.V[far], V[far])
    assert (e.push[V[:, 2] > 0.019] > 0).all()
    assert 0 < e.volume_increase < 0.1
    assert len(self_intersections(e.V, F)) == 0


def test_enclose_that_cannot_finish_is_a_one_line_compute_error():
    cage = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    V, F = np.asarray(cage.vertices), np.asarray(cage.faces, dtype=np.int64)
    P = np.array([[0.0, 0.0, 0.03]])
    with pytest.raises(ComputeError) as ei:
        enclose(V, F, P, 1e-4, max_iterations=0)
    assert "not inside the cage" in ei.value.message and "\n" not in ei.value.message


def test_enclose_option_errors(cli, tmp_path):
    out = tmp_path / "e.vtu"
    r = cli("tetra", SAMPLE / "biceps.obj", "-o", out, "--enclose-margin", 1e-4)
    assert r.code == 2 and "--enclose" in r.err
    r = cli("tetra", SAMPLE / "biceps.obj", "-o", out, "--enclose", "--mesher", "ftetwild")
    assert r.code == 2 and "tetgen" in r.err
    r = cli("tetra", SAMPLE / "biceps.obj", "-o", out, "--enclose", "--enclose-margin", 0)
    assert r.code == 2
    assert not out.exists()
