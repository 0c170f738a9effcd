"""Surface validation: each bad-input class gives its one-line message; topology agrees with trimesh."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from muscle_cli.errors import InputError
from muscle_cli.geometry.surface import signed_volume, topology, validate_surface
from muscle_cli.io.meshes import read_surface, write_surface
from muscle_cli.io.obj import ObjMesh


def _write(tmp_path, V, F, name="m.obj"):
    p = tmp_path / name
    write_surface(p, ObjMesh.from_triangles(np.asarray(V, float), np.asarray(F)))
    return p


def test_closed_sphere_passes_and_volume_matches_trimesh():
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    topo = validate_surface(np.asarray(s.vertices), np.asarray(s.faces, dtype=np.int64), "sphere")
    assert topo.closed and topo.manifold and topo.oriented and topo.components == 1
    # divergence theorem vs trimesh's own volume: same formula, round-off only
    assert signed_volume(s.vertices, s.faces) == pytest.approx(s.volume, rel=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_topology_matches_trimesh_on_damaged_meshes(seed):
    rng = np.random.default_rng(seed)
    s = trimesh.creation.icosphere(subdivisions=2)
    F = np.asarray(s.faces, dtype=np.int64).copy()
    F = F[rng.permutation(len(F))[: len(F) - rng.integers(0, 4)]]     # maybe open it
    flip = rng.random(len(F)) < 0.02
    F[flip] = F[flip][:, ::-1]                                         # maybe misorient some
    t = trimesh.Trimesh(s.vertices, F, process=False)
    topo = topology(F, len(s.vertices))
    assert topo.closed == t.is_watertight or (topo.closed and not t.is_winding_consistent)
    assert topo.oriented == t.is_winding_consistent
    assert topo.boundary_edges == int((trimesh.grouping.group_rows(t.edges_sorted, require_count=1)).size)


def test_open_surface_message(tmp_path):
    s = trimesh.creation.icosphere(subdivisions=2)
    p = _write(tmp_path, s.vertices, s.faces[1:])
    with pytest.raises(InputError, match=r"open surface \(3 boundary edges, first at face \d+\); expected a closed"):
        read_surface(p)
    read_surface(p, closed=False)  # accepted where an open surface is fine


def test_nonmanifold_edge_message(tmp_path):
    s = trimesh.creation.icosphere(subdivisions=1)
    F = np.vstack([s.faces, [[s.faces[0][0], s.faces[0][1], len(s.vertices)]]])
    V = np.vstack([s.vertices, [[2.0, 2.0, 2.0]]])
    p = _write(tmp_path, V, F)
    with pytest.raises(InputError, match="non-manifold surface .*edges shared by more than two faces"):
        read_surface(p)


def test_bowtie_vertex_message(tmp_path):
    a = trimesh.creation.box()
    b = trimesh.creation.box()
    b.apply_translation([1, 1, 1])
    V = np.vstack([a.vertices, b.vertices])
    F = np.vstack([a.faces, b.faces + 8])
    ia = int(np.argmin(np.linalg.norm(a.vertices - 0.5, axis=1)))
    ib = int(np.argmin(np.linalg.norm(b.vertices - 0.5, axis=1))) + 8
    F[F == ib] = ia
    keep = np.setdiff1d(np.arange(len(V)), [ib])
    remap = -np.ones(len(V), dtype=int)
    remap[keep] = np.arange(len(keep))
    p = _write(tmp_path, V[keep], remap[F])
    with pytest.raises(InputError, match=r"vertices where separate sheets touch, first is vertex \d+"):
        read_surface(p)


def test_misoriented_and_inward_messages(tmp_path):
    s = trimesh.creation.icosphere(subdivisions=2)
    F = np.asarray(s.faces).copy()
    F[5] = F[5][::-1]
    with pytest.raises(InputError, match=r"inconsistently oriented faces \(3 edges, first at face"):
        read_surface(_write(tmp_path, s.vertices, F, "mis.obj"))
    with pytest.raises(InputError, match="normals face inward"):
        read_surface(_write(tmp_path, s.vertices, np.asarray(s.faces)[:, ::-1], "inward.obj"))


def test_zero_area_face_message(tmp_path):
    s = trimesh.creation.icosphere(subdivisions=1)
    V = np.asarray(s.vertices).copy()
    F = np.asarray(s.faces)
    a, b, c = F[7]
    V[c] = 0.5 * (V[a] + V[b])  # collinear corners: exactly zero area
    with pytest.raises(InputError, match="zero-area face.*first is face 8"):
        read_surface(_write(tmp_path, V, F), closed=False)


def test_unknown_suffix_lists_known(tmp_path):
    p = tmp_path / "m.fbx"
    p.write_text("x")
    with pytest.raises(InputError, match=r"unknown surface file suffix '\.fbx'; known: \.obj \(Wavefront OBJ\), \.stl"):
        read_surface(p)


@pytest.mark.parametrize("suffix", [".stl", ".ply", ".off"])
def test_other_surface_formats_round_trip(tmp_path, suffix):
    s = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    p = tmp_path / f"s{suffix}"
    write_surface(p, ObjMesh.from_triangles(s.vertices, s.faces))
    m = read_surface(p)
    # STL stores float32: positions come back within float32 round-off of a 4 cm sphere
    tol = 1e-8 if suffix == ".stl" else 1e-12
    if suffix == ".stl":  # STL has no shared vertices; compare as point sets
        assert abs(signed_volume(m.vertices, m.triangles) - s.volume) < 1e-6 * s.volume
    else:
        assert np.allclose(m.vertices, s.vertices, atol=tol)
        assert np.array_equal(m.triangles, s.faces)
