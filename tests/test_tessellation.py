"""Triangulations read in bulk (``brep.face_meshes``) against the one-call-per-node reading."""
import numpy as np
import pytest

from cadgrasp.cad import brep, reader, shapes
from cadgrasp.cad.handle import BRepHandle

from conftest import SHARED_CAD


def _meshed(shape, chord_mm=0.05, angle_rad=0.25):
    """The shape's faces, meshed, and each face's FaceMesh as ``tessellate`` reads it (UV on all)."""
    faces = brep.faces_of(shape)
    vertices, triangles, triangle_face, meshes = brep.tessellate(shape, faces, chord_mm, angle_rad,
                                                                 range(len(faces)))
    return faces, (vertices, triangles, triangle_face), meshes


def _same(mesh, reference):
    assert (mesh is None) == (reference is None)
    if mesh is None:
        return
    assert mesh.nodes.dtype == reference.nodes.dtype == np.float64
    assert mesh.triangles.dtype == reference.triangles.dtype == np.int64
    assert np.array_equal(mesh.nodes, reference.nodes)
    assert np.array_equal(mesh.triangles, reference.triangles)
    assert (mesh.uv is None) == (reference.uv is None)
    if mesh.uv is not None:
        assert np.array_equal(mesh.uv, reference.uv)


def test_box_faces_read_in_bulk_are_its_corners_in_two_triangles():
    faces, (vertices, triangles, triangle_face), meshes = _meshed(shapes.box(30.0, 20.0, 10.0, 5.0, -4.0, 2.0))
    corners = {(x, y, z) for x in (5.0, 35.0) for y in (-4.0, 16.0) for z in (2.0, 12.0)}
    for face, mesh in zip(faces, meshes):
        _same(mesh, brep._face_mesh(face, True))
        assert mesh.triangles.shape == (2, 3) and len(mesh.nodes) == 4
        assert {tuple(node) for node in mesh.nodes} <= corners
        assert mesh.nodes.flags.writeable and mesh.triangles.min() == 0 and mesh.triangles.max() == 3
    # Outward triangles of a closed box: their areas add up to its surface, their signed volume to its volume.
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    cross = np.cross(b - a, c - a)
    assert np.linalg.norm(cross, axis=1).sum() / 2 == pytest.approx(2 * (30 * 20 + 30 * 10 + 20 * 10))
    assert np.einsum("ij,ij->i", a, cross).sum() / 6 == pytest.approx(30 * 20 * 10)
    assert np.array_equal(np.bincount(triangle_face), [2] * 6)


def test_cylinder_reads_the_uv_of_the_faces_asked_for():
    shape = shapes.cylinder(10.0, 20.0)
    faces, _, meshes = _meshed(shape, 0.1, 0.3)
    evaluator = brep.FaceEvaluator(faces)
    curved = [index for index in range(len(faces)) if not evaluator.geometry(index).is_plane]
    assert len(curved) == 1
    side = meshes[curved[0]]
    radius = np.hypot(side.nodes[:, 0], side.nodes[:, 1])
    assert np.allclose(radius, 10.0) and np.allclose(np.cos(side.uv[:, 0]) * 10.0, side.nodes[:, 0])
    assert np.allclose(side.uv[:, 1], side.nodes[:, 2])
    only_side = brep.face_meshes(faces, curved)
    for index, (face, mesh) in enumerate(zip(faces, only_side)):
        _same(mesh, brep._face_mesh(face, index in curved))
        assert (mesh.uv is not None) == (index in curved)


def test_located_and_shared_triangulations_are_read_node_by_node():
    """A face placed by a location keeps its triangulation in its own frame: it is read per node
    (with the location applied). Two faces holding one triangulation do not match the bulk stream's
    count: every face is then read per node. Both give the per-node answers."""
    from OCP.BRep import BRep_Builder, BRep_Tool
    from OCP.gp import gp_Trsf, gp_Vec
    from OCP.TopLoc import TopLoc_Location
    from OCP.TopoDS import TopoDS, TopoDS_Face

    faces, _, meshes = _meshed(shapes.sphere(8.0, (1.0, 2.0, 3.0)), 0.1, 0.3)
    move = gp_Trsf()
    move.SetTranslation(gp_Vec(100.0, 0.0, 0.0))
    located = TopoDS.Face(faces[0].Moved(TopLoc_Location(move)))
    mixed = brep.face_meshes([located, *faces], [0, 1])
    _same(mixed[0], brep._face_mesh(located, True))
    assert np.allclose(mixed[0].nodes, meshes[0].nodes + [100.0, 0.0, 0.0])
    for face, mesh in zip(faces, mixed[1:]):
        _same(mesh, brep._face_mesh(face, face is faces[0]))
    builder, poly = BRep_Builder(), BRep_Tool.Triangulation_s(faces[0], TopLoc_Location())
    twins = []
    for _ in range(2):
        twins.append(TopoDS_Face())
        builder.MakeFace(twins[-1], poly)
    assert brep._binary_meshes([poly, poly]) is None
    for mesh in brep.face_meshes(twins, [0, 1]):
        _same(mesh, brep._face_mesh(twins[0], True))


@pytest.mark.parametrize("name", ["nist_ctc_02.stp", "caxif_pm4_pump_assembly.stp", "pyocc_cylinder_block.stp"])
def test_real_parts_read_in_bulk_as_node_by_node(name):
    path = SHARED_CAD / name
    if not path.is_file():
        pytest.skip(f"{path} not present")
    handle = BRepHandle(reader.read_step(str(path), allow_assembly=True))
    curved = [index for index in range(handle.n_faces) if not handle.evaluator.geometry(index).is_plane]
    handle.tessellate(0.05, 0.25)
    for index, (face, mesh) in enumerate(zip(handle._faces, handle.evaluator.meshes)):
        _same(mesh, brep._face_mesh(face, index in curved))


def test_unlocated_faces_are_not_read_node_by_node(monkeypatch):
    faces, _, meshes = _meshed(shapes.tube(20.0, 15.0, 30.0))
    reference = [brep._face_mesh(face, True) for face in faces]

    def per_node(face, with_uv):
        raise AssertionError("read node by node")

    monkeypatch.setattr(brep, "_face_mesh", per_node)
    for mesh, expected in zip(brep.face_meshes(faces, range(len(faces))), reference):
        _same(mesh, expected)
