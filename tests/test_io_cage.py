"""Cage VTU round trips with fields, embedding and render sidecar; bad-cage messages."""

from __future__ import annotations

import meshio
import numpy as np
import pytest

from muscle_cli.errors import InputError
from muscle_cli.io.cage import Cage, boundary_faces, read_cage, render_sidecar, tet_signed_volumes, write_cage
from muscle_cli.io.obj import read_obj


def _cube_cage():
    # 8 nodes of a unit cube (m), 5-tet split; all positive
    X = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float) * 0.1
    T = np.array([[0, 1, 3, 4], [1, 2, 3, 6], [1, 4, 5, 6], [3, 4, 6, 7], [1, 3, 4, 6]])
    vol = tet_signed_volumes(X, T)
    T[vol < 0] = T[vol < 0][:, [0, 2, 1, 3]]
    return X, T


def test_round_trip_with_fields_embedding_and_render(tmp_path, quad_cube):
    X, T = _cube_cage()
    rng = np.random.default_rng(0)
    fib = rng.normal(size=(len(T), 3))
    fib /= np.linalg.norm(fib, axis=1, keepdims=True)
    render = read_obj(quad_cube)
    render = render.copy_with(render.vertices * 0.1 + 0.05)
    w = rng.random((8, 4))
    w /= w.sum(axis=1, keepdims=True)
    c = Cage(X + 0.01, T, rest=X, fibre=fib, region=[0, 1, 0, 1, 0],
             embed_tet=np.arange(8) % 5, embed_weights=w, render=render,
             cell_data={"activation": np.linspace(0, 1, 5)}, point_data={"temp": np.arange(8.0)})
    p = tmp_path / "cage.vtu"
    write_cage(p, c, render_path=render_sidecar(p))
    assert render_sidecar(p).name == "cage.render.obj"
    r = read_cage(p)
    # binary VTU stores float64 and int64 exactly: the round trip is bitwise
    assert np.array_equal(r.points, c.points) and np.array_equal(r.rest, X)
    assert np.array_equal(r.tets, T) and np.array_equal(r.fibre, fib)
    assert r.region.tolist() == [0, 1, 0, 1, 0]
    assert np.array_equal(r.embed_tet, c.embed_tet) and np.array_equal(r.embed_weights, w)
    assert np.array_equal(r.cell_data["activation"], np.linspace(0, 1, 5))
    assert np.array_equal(r.point_data["temp"], np.arange(8.0))
    assert np.array_equal(r.render.vertices, render.vertices) and r.render.groups == render.groups
    # the same file opens with meshio alone (ParaView's reader is VTK's; pyvista uses it)
    m = meshio.read(p)
    assert set(m.field_data) == {"units", "metres_per_unit", "embed_tet", "embed_weights"}
    assert r.units == "m" and r.units_marked   # the marker every VTU we write carries (tests/test_units.py)


def test_field_data_readable_by_vtk(tmp_path):
    pv = pytest.importorskip("pyvista")
    X, T = _cube_cage()
    w = np.full((3, 4), 0.25)
    p = tmp_path / "c.vtu"
    write_cage(p, Cage(X, T, embed_tet=np.array([0, 1, 2]), embed_weights=w))
    g = pv.read(p)
    assert np.array_equal(np.asarray(g.field_data["embed_weights"]).reshape(-1, 4), w)
    assert g.n_cells == 5


def test_units_cm(tmp_path):
    X, T = _cube_cage()
    p = tmp_path / "c.vtu"
    write_cage(p, Cage(X, T), units="cm")
    assert np.allclose(meshio.read(p).points, X * 100)
    assert np.allclose(read_cage(p, units="cm").points, X, rtol=1e-15)


def test_bare_vtu_from_another_mesher_with_negative_orientation(tmp_path):
    X, T = _cube_cage()
    p = tmp_path / "bare.vtu"
    meshio.write(p, meshio.Mesh(X, [("tetra", T[:, [1, 0, 2, 3]])]))
    c = read_cage(p)
    assert np.all(tet_signed_volumes(c.points, c.tets) > 0)   # reoriented
    assert c.fibre is None and np.all(c.region == 0) and c.render is None
    assert len(boundary_faces(c.tets)) == 12                  # 2 triangles per cube side


@pytest.mark.parametrize("case, msg", [
    ("mixed", "1 of 5 rest tets are inverted (first is tet 2)"),
    ("flat", "degenerate (zero-volume) rest tet"),
    ("nan", "point 3 has a non-finite coordinate"),
    ("index", "tet 0 references node 9 but the mesh has 8 points; expected node indices 0 to 7"),
    ("tri", "no tetra cells (found triangle); expected a tet mesh"),
    ("fibre", "cell data 'fibre' of tet 0 has length"),
    ("region", "cell data 'region' must be 0 (belly) or 1 (tendon); found [7]"),
])
def test_bad_cages(tmp_path, case, msg):
    X, T = _cube_cage()
    cells = [("tetra", T.copy())]
    cell_data = {}
    if case == "mixed":
        cells[0][1][2] = cells[0][1][2][[1, 0, 2, 3]]
    elif case == "flat":
        X = X.copy()
        X[:, 2] = 0.0
    elif case == "nan":
        X = X.copy()
        X[3, 1] = np.nan
    elif case == "index":
        cells[0][1][0, 0] = 9
    elif case == "tri":
        cells = [("triangle", np.array([[0, 1, 2]]))]
    elif case == "fibre":
        cell_data["fibre"] = [np.ones((5, 3))]
    elif case == "region":
        cell_data["region"] = [np.array([0, 1, 7, 0, 0], dtype=np.int32)]
    p = tmp_path / "bad.vtu"
    meshio.write(p, meshio.Mesh(X, cells, cell_data=cell_data))
    with pytest.raises(InputError) as e:
        read_cage(p)
    assert msg in str(e.value) and str(p) in str(e.value)


def test_sidecar_of_another_cage_is_refused(tmp_path, quad_cube):
    X, T = _cube_cage()
    render = read_obj(quad_cube)
    p = tmp_path / "c.vtu"
    write_cage(p, Cage(X, T, embed_tet=np.zeros(3, dtype=np.int64), embed_weights=np.full((3, 4), 0.25), render=render),
               render_path=render_sidecar(p))
    with pytest.raises(InputError, match="has 8 vertices but .* embeds 3; the sidecar belongs to another cage"):
        read_cage(p)


def test_missing_sidecar_is_warned_about(tmp_path, quad_cube, caplog):
    """A VTU copied without its render OBJ reads as a bare cage (its boundary stands in for the
    render mesh), and says so, naming the missing file: collisions silently against another
    surface would be garbage nobody sees."""
    X, T = _cube_cage()
    render = read_obj(quad_cube)
    p = tmp_path / "c.vtu"
    write_cage(p, Cage(X, T, embed_tet=np.arange(8) % 5, embed_weights=np.full((8, 4), 0.25), render=render),
               render_path=render_sidecar(p))
    with caplog.at_level("WARNING", logger="muscle_cli"):
        assert read_cage(p).render is not None and not caplog.records     # with its sidecar: silent
    render_sidecar(p).unlink()
    with caplog.at_level("WARNING", logger="muscle_cli"):
        c = read_cage(p)
    assert c.render is None and c.embed_tet is None
    msg = " ".join(r.getMessage() for r in caplog.records)
    assert f"{p} embeds a render mesh but its sidecar {render_sidecar(p)} is missing" in msg


def test_refuses_to_write_nan(tmp_path):
    X, T = _cube_cage()
    X = X.copy()
    X[0, 0] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        write_cage(tmp_path / "c.vtu", Cage(X, T))
