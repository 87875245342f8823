"""Surface samples: count, position on the surface, outward normals, holes excluded, determinism."""
import numpy as np
import pytest

from cadgrasp import load_part
from cadgrasp.cad import shapes
from cadgrasp.part.sampling import sample_surface


@pytest.mark.parametrize("shape, area", [
    (shapes.box(100, 60, 20), 2 * (100 * 60 + 100 * 20 + 60 * 20)),
    (shapes.cylinder(25, 100), 2 * np.pi * 25 * 100 + 2 * np.pi * 25 ** 2),
    (shapes.sphere(40), 4 * np.pi * 40 ** 2),
])
def test_count_is_area_over_spacing_squared(write_part, shape, area):
    part = load_part(write_part(shape))
    assert part.area == pytest.approx(area, rel=1e-6)
    samples = sample_surface(part, 4.0)
    assert len(samples) == pytest.approx(area / 16.0, rel=0.12)


def test_points_on_surface_with_outward_normals(write_part):
    part = load_part(write_part(shapes.tube(25, 15, 60)))
    samples = sample_surface(part, 3.0)
    r = np.hypot(samples.points[:, 0], samples.points[:, 1])
    z = samples.points[:, 2]
    on_wall = np.isclose(r, 25, atol=1e-9) | np.isclose(r, 15, atol=1e-9)
    on_cap = (np.isclose(z, 0, atol=1e-9) | np.isclose(z, 60, atol=1e-9)) & (r > 15 - 1e-9) & (r < 25 + 1e-9)
    assert np.all(on_wall | on_cap)  # exact surface points, not mesh points
    radial = (samples.normals[:, 0] * samples.points[:, 0] + samples.normals[:, 1] * samples.points[:, 1]) / r
    outer, inner = np.isclose(r, 25, atol=1e-6), np.isclose(r, 15, atol=1e-6)
    assert outer.sum() > 100 and inner.sum() > 50
    np.testing.assert_allclose(radial[outer], 1.0, atol=1e-9)   # out of the material: away from the axis
    np.testing.assert_allclose(radial[inner], -1.0, atol=1e-9)  # in the bore: toward the axis
    caps = ~(outer | inner)
    np.testing.assert_allclose(np.abs(samples.normals[caps, 2]), 1.0, atol=1e-9)
    assert np.all(np.sign(samples.normals[caps, 2]) == np.sign(samples.points[caps, 2] - 30))


def test_holes_are_excluded(write_part):
    plate = shapes.box(100, 100, 5, -50, -50, 0)
    for x, y in [(-20, -20), (20, 20)]:
        plate = shapes.cut(plate, shapes.cylinder(8, 10, (x, y, -1)))
    samples = sample_surface(load_part(write_part(plate)), 1.0)
    flat = np.abs(samples.normals[:, 2]) > 0.99
    for x, y in [(-20, -20), (20, 20)]:
        assert np.hypot(samples.points[flat, 0] - x, samples.points[flat, 1] - y).min() > 8.0 - 1e-9


def test_centre_of_mass_foot_is_sampled(write_part):
    samples = sample_surface(load_part(write_part(shapes.box(37, 23, 11, -18.5, -11.5, 0))), 5.0)
    top = samples.points[samples.normals[:, 2] > 0.99]
    assert np.linalg.norm(top[:, :2], axis=1).min() < 1e-9


def test_deterministic(write_part):
    part = load_part(write_part(shapes.fuse(shapes.box(50, 50, 10), shapes.sphere(12, (25, 25, 10)))))
    a, b = sample_surface(part, 2.0), sample_surface(part, 2.0)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.normals, b.normals)


def test_flat_bspline_faces_count_as_planes(write_part):
    from cadgrasp import PlanOptions, plan_part
    from cadgrasp.families.suction.spec import SuctionCup

    box = shapes.centred_box(80, 60, 40)
    analytic = load_part(write_part(box, "analytic"), density=1.0)
    nurbs = load_part(write_part(shapes.as_nurbs(box), "nurbs"), density=1.0)
    samples = sample_surface(nurbs, 4.0)
    assert samples.planar.all()
    cup = [SuctionCup(name="c", diameter_mm=15, penetration_mm=0.5)]
    a = plan_part(analytic, cup, spacing=4.0, options=PlanOptions()).grasp_sets[0]
    b = plan_part(nurbs, cup, spacing=4.0, options=PlanOptions()).grasp_sets[0]
    assert len(a) == len(b) == 6
    np.testing.assert_allclose(np.sort(b.positions, axis=0), np.sort(a.positions, axis=0), atol=1e-6)
