"""Sampling at the classifier's speed, with the classifier's answers: UV grids classified against the
faces' mesh outlines agree with OpenCASCADE's exact classifier point for point; closed-form iso
lengths agree with OpenCASCADE's points; the pole of a face has the room of the largest circle."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from shapely.ops import polylabel

from cadgrasp import load_part
from cadgrasp.cad import classify, shapes
from cadgrasp.part import sampling
from conftest import real_parts


def _holey_plate():
    plate = shapes.box(120, 80, 6)
    for x, y, r in ((30, 40, 12), (80, 25, 6), (95, 60, 9)):
        plate = shapes.cut(plate, shapes.cylinder(r, 20, (x, y, -5)))
    return plate


SHAPES = {
    "holey plate": _holey_plate,
    "tube": lambda: shapes.tube(25, 15, 60),
    "sphere on a box": lambda: shapes.fuse(shapes.box(60, 60, 10), shapes.sphere(14, (30, 30, 10))),
    "cone and torus": lambda: shapes.fuse(shapes.cone(20, 6, 30), shapes.torus(18, 5, (0, 0, 5))),
    "turned notched prism": lambda: shapes.rotated(shapes.prism([(0, 0), (70, 0), (70, 30), (40, 12), (0, 30)], 15),
                                                   (1, 1, 0), 33.0),
    "B-spline plate": lambda: shapes.as_nurbs(_holey_plate()),
}


def _exact_and_fast(part, size: int):
    """Per face: the exact classifier's answer at a (size x size + 7) UV grid over the face's UV box,
    and the fast one; and how many faces the outline served."""
    evaluator = part.brep.evaluator
    faces = list(range(part.brep.n_faces))
    grids = []
    for index in faces:
        u0, u1, v0, v1 = evaluator.geometry(index).uv_bounds
        grids.append((np.linspace(u0, u1, size + 2)[1:-1], np.linspace(v0, v1, size + 9)[1:-1]))
    fast = evaluator.inside_grids(faces, grids)
    exact = [evaluator.inside(index, np.column_stack([np.repeat(us, len(vs)), np.tile(vs, len(us))]))
             .reshape(len(us), len(vs)) for index, (us, vs) in zip(faces, grids)]
    outlined = sum(evaluator._outline(index) is not None for index in faces)
    return exact, fast, outlined


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_grid_classification_is_the_exact_classifiers(write_part, name):
    part = load_part(write_part(SHAPES[name]()))
    exact, fast, outlined = _exact_and_fast(part, 61)
    for index, (a, b) in enumerate(zip(exact, fast)):
        assert np.array_equal(a, b), f"face {index}: {int((a != b).sum())} of {a.size} points differ"
    assert outlined >= part.brep.n_faces - 2  # the outlines, not the classifier, decide almost every face
    assert any(0 < a.mean() < 1 for a in exact)  # trimmed faces: both answers occur


@pytest.mark.parametrize("path", [p for p in real_parts() if p.name in ("nist_ctc_01.stp", "caxif_b1_fork_lever.stp",
                                                                         "occt_cast_arm_m.stp")], ids=lambda p: p.name)
def test_grid_classification_on_real_parts(path):
    part = load_part(path)
    exact, fast, _ = _exact_and_fast(part, 23)
    assert all(np.array_equal(a, b) for a, b in zip(exact, fast))


@pytest.mark.parametrize("name", ["holey plate", "cone and torus"])
def test_a_face_outlined_alone_has_the_outline_of_all_faces_at_once(write_part, name):
    """Outlines are made for the faces asked for (a reader outlines only the faces it samples):
    each face's segments and band are those made with every face at once."""
    path = write_part(SHAPES[name]())
    together, alone = load_part(path).brep.evaluator, load_part(path).brep.evaluator
    faces = list(range(len(together.meshes)))
    together._make_outlines(faces)
    assert sorted(together._outlines) == faces and sorted(alone._outlines) == []
    for index in reversed(faces):
        one, other = alone._outline(index), together._outlines[index]
        assert sorted(alone._outlines) == list(range(index, len(faces)))
        assert (one is None) == (other is None)
        if one is not None:
            assert np.array_equal(one[0], other[0]) and np.array_equal(one[1], other[1])
    assert sum(outline is not None for outline in together._outlines.values()) >= len(faces) - 2


def test_points_clear_of_the_outline_skip_the_classifier(write_part):
    part = load_part(write_part(_holey_plate()))
    evaluator = part.brep.evaluator
    top = next(i for i in range(part.brep.n_faces)
               if evaluator.geometry(i).is_plane and evaluator.geometry(i).plane_normal[2] > 0.5)
    segments, band = evaluator._outline(top)
    assert np.allclose(band, classify.BAND_SAFETY * (evaluator.chord_mm + 1e-7), rtol=0.5)
    us, vs = np.linspace(-200, 200, 401), np.linspace(-200, 200, 399)
    ((inside, unsure),) = classify.grids_inside([(us, vs)], [(segments, band)])
    assert unsure.mean() < 0.01  # a band of a few tenths of a mm around the outline
    far = ~unsure
    uu, vv = np.meshgrid(us, vs, indexing="ij")
    exact = evaluator.inside(top, np.column_stack([uu[far], vv[far]]))
    assert np.array_equal(inside[far], exact)


def test_a_mesh_that_misses_part_of_a_face_is_not_trusted(write_part):
    part = load_part(write_part(shapes.box(40, 30, 10)))
    evaluator = part.brep.evaluator
    meshes = list(evaluator.meshes)
    mesh = meshes[0]
    meshes[0] = type(mesh)(mesh.nodes, mesh.uv, mesh.triangles[: len(mesh.triangles) // 2])  # half the face
    evaluator.use_mesh(meshes, evaluator.chord_mm)
    assert evaluator._outline(0) is None and evaluator._outline(1) is not None


@pytest.mark.parametrize("shape", [shapes.cylinder(12, 30), shapes.cone(20, 6, 30), shapes.sphere(9),
                                   shapes.torus(30, 5)], ids=["cylinder", "cone", "sphere", "torus"])
def test_closed_form_iso_lengths_are_opencascades(write_part, shape):
    part = load_part(write_part(shape))
    evaluator = part.brep.evaluator
    curved = [i for i in range(part.brep.n_faces) if not evaluator.geometry(i).is_plane]
    assert curved
    for index in curved:
        u0, u1, v0, v1 = evaluator.geometry(index).uv_bounds
        uv = np.column_stack([np.linspace(u0, u1, 17), np.linspace(v0, v1, 17)])
        closed = evaluator._analytic_points(index, uv)
        assert closed is not None
        np.testing.assert_allclose(closed, evaluator.points_normals(index, uv)[0], rtol=0, atol=1e-11)


@pytest.mark.parametrize("polygon", [
    shapely.box(0, 0, 900, 8),                                                  # a long strip: its centre line
    shapely.Polygon([(0, 0), (60, 0), (60, 20), (20, 20), (20, 70), (0, 70)]),  # an L
    shapely.Point(0, 0).buffer(50, quad_segs=64).difference(shapely.Point(10, 0).buffer(12, quad_segs=32)),
    shapely.box(0, 0, 200, 200).difference(shapely.box(20, 20, 180, 180)),      # a frame: four equal ridges
], ids=["strip", "L", "disk with an off-centre hole", "frame"])
def test_the_pole_has_the_room_of_the_largest_circle(polygon):
    pole = sampling.polygon_pole(polygon)
    room = polygon.boundary.distance(shapely.Point(pole))
    assert polygon.contains(shapely.Point(pole))
    best = polygon.boundary.distance(polylabel(polygon, tolerance=1e-4))
    # Within the climb's last step of the best room, though the search itself stopped far coarser.
    assert room >= best - 2 * sampling.POLE_STEP_MM


def test_small_faces_keep_the_exact_pole():
    square = shapely.box(0, 0, 3, 2)
    assert np.allclose(sampling.polygon_pole(square), [polylabel(square, tolerance=sampling.POLE_TOLERANCE_MM).x,
                                                       polylabel(square, tolerance=sampling.POLE_TOLERANCE_MM).y])


def test_face_polygon_overlays_triangles_that_do_not_tile():
    # Two overlapping triangles are no coverage: their union still comes out right.
    corners = np.array([[[0, 0, 0], [10, 0, 0], [0, 10, 0]], [[2, 2, 0], [12, 2, 0], [2, 12, 0]]], dtype=float)
    part = SimpleNamespace(face_corners=lambda index: corners)
    region = sampling.face_polygon(part, 0, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
    expected = shapely.union_all([shapely.Polygon(c[:, :2]) for c in corners])
    assert region.symmetric_difference(expected).area < 1e-9
