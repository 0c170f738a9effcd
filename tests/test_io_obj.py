"""OBJ round trips: what the artist exported comes back as the same mesh."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import QUAD_CUBE_OBJ

from muscle_cli.errors import InputError
from muscle_cli.io.obj import ObjMesh, read_obj, write_obj


def test_quad_obj_reads_faces_uvs_groups(quad_cube):
    m = read_obj(quad_cube)
    assert len(m.vertices) == 8 and m.n_faces == 6
    assert np.all(m.polygon_sizes() == 4)
    assert m.triangles.shape == (12, 3)                 # fan triangulation, 2 per quad
    assert np.array_equal(m.triangle_face, np.repeat(np.arange(6), 2))
    assert m.groups == ["cube", "cube_front", "cube_back"]
    assert m.has_uv and m.has_normals
    # first polygon is f 1 2 4 3 -> 0-based [0, 1, 3, 2]
    assert m.face_vertices[:4].tolist() == [0, 1, 3, 2]


def test_unchanged_mesh_round_trips_byte_for_byte(quad_cube, tmp_path):
    m = read_obj(quad_cube)
    out = tmp_path / "out.obj"
    write_obj(out, m)
    assert out.read_text() == QUAD_CUBE_OBJ


def test_moved_vertices_keep_faces_uvs_groups_and_order(quad_cube, tmp_path):
    m = read_obj(quad_cube)
    v = m.vertices.copy()
    v[3] += [0.1, 0.2, 0.05]
    out = tmp_path / "moved.obj"
    write_obj(out, m.copy_with(v))
    src = QUAD_CUBE_OBJ.splitlines()
    dst = out.read_text().splitlines()
    assert len(src) == len(dst)
    for a, b in zip(src, dst):
        if a.startswith("v "):
            continue
        if a.startswith("vn "):
            continue
        assert a == b                                      # faces, vt, groups, comments untouched
    back = read_obj(out)
    # positions are written as the shortest repr that reads back to the same double: exact
    assert np.array_equal(back.vertices, v)
    # only the moved vertex's line changed
    changed = [i for i, (a, b) in enumerate(zip([l for l in src if l.startswith("v ")],
                                                [l for l in dst if l.startswith("v ")])) if a != b]
    assert changed == [3]


def test_normals_recomputed_per_normal_index_keep_hard_edges(quad_cube, tmp_path):
    m = read_obj(quad_cube)
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 degrees about z
    out = tmp_path / "rotated.obj"
    write_obj(out, m.copy_with(2.0 * m.vertices @ R.T))
    vn = [list(map(float, l.split()[1:])) for l in out.read_text().splitlines() if l.startswith("vn ")]
    original = np.array([[0, 0, 1], [0, 1, 0], [0, 0, -1], [0, -1, 0], [1, 0, 0], [-1, 0, 0]], dtype=float)
    # each vn index is used by one cube face only (hard edges): it must rotate with that face,
    # not be averaged with its neighbours. Written with 6 decimals: exact for axis-aligned normals.
    assert np.allclose(vn, original @ R.T, atol=1e-6)


def test_units_cm_round_trip(quad_cube, tmp_path):
    m = read_obj(quad_cube, units="cm")
    assert np.allclose(np.ptp(m.vertices, axis=0), 0.01)  # 1 cm cube in metres
    out = tmp_path / "cm.obj"
    write_obj(out, m)                                     # unchanged: original text
    assert out.read_text() == QUAD_CUBE_OBJ
    v = m.vertices.copy()
    v[0, 0] -= 0.001                                      # move 1 mm
    write_obj(out, m.copy_with(v))
    back = read_obj(out, units="cm")
    # cm -> m -> cm multiplies and divides by 0.01: a few ulps of the value, never more
    assert np.allclose(back.vertices, v, rtol=1e-15, atol=1e-17)
    line = [l for l in out.read_text().splitlines() if l.startswith("v ")][0]
    assert line.split()[1] == "-0.6"                      # written back in centimetres


def test_ngons_and_negative_indices(tmp_path):
    p = tmp_path / "ngon.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 1.5 1 0\nv 0.5 1.5 0\nv -0.5 1 0\nf -5 -4 -3 -2 -1\n")
    m = read_obj(p)
    assert m.n_faces == 1 and m.polygon_sizes().tolist() == [5]
    assert m.triangles.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4]]


def test_line_continuation_and_vertex_colours(tmp_path):
    p = tmp_path / "c.obj"
    p.write_text("v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 \\\n 3\n")
    m = read_obj(p)
    assert m.triangles.tolist() == [[0, 1, 2]]
    v = m.vertices.copy()
    v[0] = [0.25, 0, 0]
    text = m.copy_with(v).to_text()
    assert text.splitlines()[0] == "v 0.25 0 0 1 0 0"     # colour tokens kept


@pytest.mark.parametrize("body, msg", [
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4: face references vertex 4 but only 3 vertices"),
    ("v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "line 1: vertex 1 has a non-finite coordinate"),
    ("v 0 0 inf\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "non-finite coordinate"),
    ("v 0 0 x\n", "line 1: vertex coordinates are not numbers"),
    ("v 0 0 0\nv 1 0 0\nf 1 2\n", "line 3: a face needs at least 3 vertices"),
    ("# nothing\n", "empty mesh (no vertices)"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "empty mesh (no faces)"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3/1/x\n", "face index '3/1/x' is not an integer"),
])
def test_bad_obj_messages(tmp_path, body, msg):
    p = tmp_path / "bad.obj"
    p.write_text(body)
    with pytest.raises(InputError) as e:
        read_obj(p)
    assert msg in str(e.value) and str(p) in str(e.value)
    assert "\n" not in str(e.value)


def test_from_triangles_writes_plain_obj(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    T = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    p = tmp_path / "t.obj"
    write_obj(p, ObjMesh.from_triangles(V, T))
    back = read_obj(p)
    assert np.array_equal(back.vertices, V) and np.array_equal(back.triangles, T)


def test_refuses_to_write_nan(quad_cube):
    m = read_obj(quad_cube)
    v = m.vertices.copy()
    v[2, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        m.copy_with(v).to_text()
