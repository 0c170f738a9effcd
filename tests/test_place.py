"""`muscle place` on the sample arm: manipulators, volume, contacts, outputs and reports."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import SAMPLE
from muscle_cli.io.cage import read_cage
from muscle_cli.io.constraints import apply_pose, manipulator_pose, read_constraints
from muscle_cli.io.obj import read_obj


@pytest.fixture(scope="module")
def cages(tmp_path_factory):
    """Biceps and brachialis cages of ~600 tets (fast to place, coarse like the paper's 400)."""
    from muscle_cli.cli import main

    d = tmp_path_factory.mktemp("cages")
    for m in ("biceps", "brachialis"):
        try:
            main(["tetra", str(SAMPLE / f"{m}.obj"), "-o", str(d / f"{m}.vtu"), "--target-tets", "600", "-q"])
        except SystemExit as e:
            assert e.code == 0
    return d


def test_place_without_colliders_follows_manipulator_exactly(cli, cages, tmp_path):
    out = tmp_path / "placed.vtu"
    r = cli("place", cages / "biceps.vtu", "--constraints", SAMPLE / "place_biceps.json", "-o", out,
            "--render-out", tmp_path / "placed.obj", "--report", tmp_path / "r.json")
    assert r.code == 0, r.err
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["components"] == [] or "sdf" not in rep["components"] and "bvh" not in rep["components"]
    placed = read_cage(out)
    rest = read_cage(cages / "biceps.vtu")
    assert np.array_equal(placed.rest, rest.points)
    # the manipulated nodes are exactly where the keys put them at the end (held after 0.5 s)
    cs = read_constraints(SAMPLE / "place_biceps.json")
    ins = cs.constraints[1]
    from muscle_cli.geometry.selectors import select_nodes

    idx = select_nodes(ins, rest.points, "biceps", "place_biceps.json")
    R, T = manipulator_pose(ins.keys, 10.0)
    assert np.array_equal(placed.points[idx], apply_pose(rest.points[idx], ins.pivot, R, T))
    assert rep["hard_node_error_m"] == 0.0
    assert abs(rep["volume_change"]) < 0.02 and rep["inverted_tets"] == 0 and rep["converged"]
    # the placed render mesh is the artist's mesh with new positions: same faces and UVs
    src = read_obj(SAMPLE / "biceps.obj")
    obj = read_obj(tmp_path / "placed.obj")
    assert np.array_equal(obj.face_vertices, src.face_vertices) and obj.groups == src.groups
    assert np.allclose(obj.vertices, placed.render_points(), atol=1e-12)
    assert not np.allclose(obj.vertices, src.vertices, atol=1e-3)   # it did move


def test_existing_output_refused_before_computing(cli, cages, tmp_path):
    out = tmp_path / "placed.vtu"
    out.write_text("keep me")
    r = cli("place", cages / "biceps.vtu", "--constraints", SAMPLE / "place_biceps.json", "-o", out)
    assert r.code == 2 and "file exists; pass --overwrite" in r.err and out.read_text() == "keep me"


def test_bad_options(cli, cages, tmp_path):
    r = cli("place", cages / "biceps.vtu", "--constraints", SAMPLE / "place_biceps.json", "-o", tmp_path / "p.vtu",
            "--poisson", "0.5")
    assert r.code == 2 and "--poisson 0.5: expected a value in (-1, 0.5)" in r.err
    r = cli("place", cages / "biceps.vtu", "--constraints", tmp_path / "none.json", "-o", tmp_path / "p.vtu")
    assert r.code == 2 and "no such file" in r.err
    assert not (tmp_path / "p.vtu").exists()


def test_cage_name_must_match_the_constraints(cli, cages, tmp_path):
    import shutil

    other = tmp_path / "my_cage.vtu"
    shutil.copy(cages / "biceps.vtu", other)
    shutil.copy(cages / "biceps.render.obj", tmp_path / "my_cage.render.obj")
    r = cli("place", other, "--constraints", SAMPLE / "place_biceps.json", "-o", tmp_path / "p.vtu")
    assert r.code == 2 and "no constraint applies to muscle 'my_cage' (the constraints name 'biceps'); pass --name" in r.err
    r = cli("place", other, "--constraints", SAMPLE / "place_biceps.json", "-o", tmp_path / "p.vtu",
            "--name", "biceps", "--steps", "2")
    assert r.code == 0, r.err


def test_place_against_humerus_and_brachialis(cli, cages, tmp_path):
    """Issue #5 on the sample arm: the biceps starts 3.5 mm inside the brachialis; placed, it ends
    with penetration into both colliders below 0.5 mm, volume change under 2%, no inverted tets,
    and its manipulated nodes exactly on the manipulator."""
    rep_p = tmp_path / "r.json"
    r = cli("place", cages / "biceps.vtu", "--constraints", SAMPLE / "place_biceps.json",
            "--bone", SAMPLE / "humerus.obj", "--muscle", cages / "brachialis.vtu", "-o", tmp_path / "p.vtu",
            "--report", rep_p, "--sdf-cache", tmp_path / "sdf")
    assert r.code == 0, r.err
    rep = json.loads(rep_p.read_text())
    assert rep["max_penetration_before_m"]["brachialis"] > 2e-3        # the sample's 3.5 mm, as embedded
    assert rep["max_penetration_m"]["brachialis"] < 0.5e-3
    assert rep["max_penetration_m"]["humerus"] < 0.5e-3
    assert abs(rep["volume_change"]) < 0.02 and rep["inverted_tets"] == 0
    assert rep["hard_node_error_m"] == 0.0
    assert {"sdf", "bvh", "contact"} <= set(rep["components"])
    assert rep["scene"]["sdf"][0]["cache_hit"] is False
    # a second run reuses the cached SDF
    r = cli("place", cages / "biceps.vtu", "--constraints", SAMPLE / "place_biceps.json",
            "--bone", SAMPLE / "humerus.obj", "-o", tmp_path / "p2.vtu", "--report", tmp_path / "r2.json",
            "--sdf-cache", tmp_path / "sdf", "--steps", "2")
    assert r.code == 0, r.err
    rep2 = json.loads((tmp_path / "r2.json").read_text())
    assert rep2["scene"]["sdf"][0]["cache_hit"] is True and "bvh" not in rep2["components"]
