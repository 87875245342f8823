"""Suction planner on parts whose right answer is known by hand."""
import numpy as np
import pytest

from cadgrasp import PlanOptions, load_part, plan_part
from cadgrasp.cad import shapes
from cadgrasp.families.suction.spec import SuctionCup


def cup(diameter=15.0, penetration=0.5, name=None, **kw):
    return SuctionCup(name=name or f"cup {diameter} {penetration}", diameter_mm=diameter,
                      penetration_mm=penetration, **kw)


def grasps(path, tools, spacing=2.0, density=None, **options):
    part = load_part(path, density=density)
    return part, plan_part(part, tools, spacing=spacing, options=PlanOptions(**options)).grasp_sets


def test_box_one_grasp_per_face_at_the_face_centre(write_part):
    part, (g,) = grasps(write_part(shapes.centred_box(80, 60, 40)), [cup(15)], density=1.0)
    assert len(g) == 6
    normals = {tuple(np.round(n).astype(int)) for n in g.approach}
    assert normals == {(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)}
    half = np.array([40, 30, 20])
    expected = g.approach * half  # the face centre on the face that each normal points out of
    np.testing.assert_allclose(g.positions, expected, atol=1e-6)
    np.testing.assert_allclose(g.torque_nm, 0.0, atol=1e-9)


def test_box_mass_rejects_weak_cup_by_force_and_payload(write_part):
    path = write_part(shapes.centred_box(80, 60, 40))  # 1.507 kg of steel
    _, (weak, light, ok) = grasps(path, [cup(15, rated_force_n=20.0, name="weak"),
                                         cup(15, max_payload_kg=1.0, name="light"),
                                         cup(15, rated_force_n=50.0, name="ok")])
    # required force m (g + a) S = 1.5072 kg * 14.807 * 2 = 44.6 N
    assert len(weak) == 0 and weak.rejected["force"] > 0
    assert len(light) == 0 and light.rejected["payload"] > 0
    assert len(ok) == 6
    # Each sample is counted once: over the payload, every sample is the payload's and no other filter's.
    assert light.rejected["payload"] == light.n_samples and sum(light.rejected.values()) == light.n_samples
    assert sum(weak.rejected.values()) <= weak.n_samples


def test_torque_limit_keeps_only_grasps_near_the_axis(write_part):
    # A 200 x 40 x 10 bar: on the big faces the lever grows with the distance from the centre.
    path = write_part(shapes.centred_box(200, 40, 10))
    part = load_part(path)
    lift_n = part.mass / 1000 * (9.80665 + 5.0)  # the peel torque is checked during the 5 m/s^2 lift
    limit = lift_n * 0.030  # N*m: grasps with a lever up to 30 mm pass
    plan = plan_part(part, [cup(15, rated_torque_nm=limit)], spacing=2.0, options=PlanOptions(cluster=False))
    g = plan.grasp_sets[0]
    lever = np.linalg.norm(np.cross(part.centre_of_mass - g.positions, g.approach), axis=1)
    assert len(g) > 0 and lever.max() <= 30.0 + 1e-9
    top = plan.samples.normals[:, 2] > 0.99
    assert np.abs(plan.samples.points[top, 0]).max() > 60  # samples existed beyond the limit


def test_plate_with_holes_no_disk_over_a_hole(write_part):
    plate = shapes.box(120, 120, 6, -60, -60, 0)
    holes = [(-30, -30, 6), (30, -30, 4), (0, 25, 10)]
    for x, y, r in holes:
        plate = shapes.cut(plate, shapes.cylinder(r, 10, (x, y, -1)))
    _, (g,) = grasps(write_part(plate), [cup(20)], spacing=2.0, density=1.0, cluster=False)
    top = g.approach[:, 2] > 0.99
    assert top.sum() > 100
    for x, y, r in holes:
        clearance = np.hypot(g.positions[top, 0] - x, g.positions[top, 1] - y) - r
        assert clearance.min() >= 10.0 - 1e-6  # the 10 mm cup radius never reaches the hole
    edge = 60 - np.abs(g.positions[top, :2]).max(axis=1)
    assert edge.min() >= 10.0 - 1e-6


def test_plate_with_tall_boss_keeps_approach_free(write_part):
    plate = shapes.fuse(shapes.box(150, 150, 10, -75, -75, 0), shapes.cylinder(10, 60, (0, 0, 10)))
    _, (g,) = grasps(write_part(plate), [cup(30)], spacing=2.5, density=1.0, cluster=False)
    top = np.isclose(g.positions[:, 2], 10.0) & (g.approach[:, 2] > 0.99)
    assert top.sum() > 50
    # The approach column (radius 15) must not meet the boss (radius 10) standing 60 mm above.
    assert np.hypot(g.positions[top, 0], g.positions[top, 1]).min() >= 25.0 - 1e-6
    boss_top = np.isclose(g.positions[:, 2], 70.0)
    assert not boss_top.any()  # a 20 mm boss top cannot carry a 30 mm cup


def test_v_block(write_part):
    # 80 wide (x), 60 high (z), 100 long (y); a 90 degree V groove 20 deep along y in the top.
    profile = [(-40, 0), (40, 0), (40, 60), (20, 60), (0, 40), (-20, 60), (-40, 60)]
    vblock = shapes.rotated(shapes.prism(profile, 100), (1, 0, 0), 90)  # profile y -> z
    _, (g,) = grasps(write_part(vblock), [cup(15)], spacing=2.0, density=1.0)
    inv = 1 / np.sqrt(2)
    flanks = {(-inv, 0.0, inv): 10.0, (inv, 0.0, inv): -10.0}  # normal -> x of the flank centre
    for normal, x_centre in flanks.items():
        on_flank = np.all(np.isclose(g.approach, normal, atol=1e-6), axis=1)
        assert on_flank.sum() == 1  # each 28 mm flank takes one (clustered) grasp...
        p = g.positions[on_flank][0]
        assert abs(p[0] - x_centre) < 4.0 and abs(p[2] - 50.0) < 4.0  # ...near its middle
    # The 20 mm wide top lands take the 15 mm cup only along their middle line x = +-30.
    top = g.approach[:, 2] > 0.999
    assert top.sum() == 2 and np.allclose(np.abs(g.positions[top, 0]), 30.0, atol=2.5)


def test_block_too_small_for_cup_gives_empty_set(write_part):
    _, (g,) = grasps(write_part(shapes.centred_box(12, 12, 12)), [cup(15)], spacing=1.0, density=1.0)
    assert len(g) == 0 and g.rejected["no_flat_area"] == g.n_samples > 0


@pytest.mark.parametrize("penetration, accepted", [(0.5, False), (1.0, True)])
def test_sphere_sag(write_part, penetration, accepted):
    # Sag of a 15 mm cup on a 40 mm sphere: 40 - sqrt(40^2 - 7.5^2) = 0.709 mm.
    _, (g,) = grasps(write_part(shapes.sphere(40)), [cup(15, penetration)], spacing=4.0, density=1.0)
    assert (len(g) > 0) == accepted


def test_inch_file_gives_same_grasps(write_part):
    plate = shapes.cut(shapes.box(101.6, 76.2, 12.7), shapes.cylinder(10, 20, (30, 30, -1)))
    _, (mm,) = grasps(write_part(plate, "mm"), [cup(25)], spacing=2.54, density=1.0)
    _, (inch,) = grasps(write_part(plate, "inch", "INCH"), [cup(25)], spacing=2.54, density=1.0)
    assert len(mm) == len(inch) > 0
    np.testing.assert_allclose(inch.positions, mm.positions, atol=1e-6)
    np.testing.assert_allclose(inch.score, mm.score, atol=1e-9)


@pytest.mark.parametrize("width, height, accepted", [(2.0, 1.5, False), (0.3, 0.3, True)])
def test_rib_inside_the_footprint(write_part, width, height, accepted):
    base = shapes.box(200, 200, 10, -100, -100, 0)
    rib = shapes.box(width, 60, height, 8 - width / 2, -30, 10)  # 8 mm off centre, inside a 50 mm cup
    part = load_part(write_part(shapes.fuse(base, rib)), density=0.1)
    plan = plan_part(part, [cup(50)], spacing=2.0, options=PlanOptions(cluster=False))
    s = plan.samples
    near = (np.linalg.norm(s.points[:, :2], axis=1) < 4.0) & np.isclose(s.points[:, 2], 10.0) & (s.normals[:, 2] > 0.99)
    assert near.sum() >= 4
    g = plan.grasp_sets[0]
    kept = {tuple(p) for p in np.round(g.positions, 9)}
    verdicts = {tuple(p) in kept for p in np.round(s.points[near], 9)}
    assert verdicts == {accepted}


def test_same_inputs_same_grasps_in_same_order(write_part):
    path = write_part(shapes.cut(shapes.box(90, 70, 15), shapes.cylinder(9, 30, (30, 35, -1))))
    first = grasps(path, [cup(15), cup(25)], density=1.0)[1]
    second = grasps(path, [cup(15), cup(25)], density=1.0)[1]
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.score, b.score)


@pytest.mark.parametrize("boss", [18.0, 20.0, 24.0, 30.0])
def test_small_boss_gets_a_cup_exactly_where_it_fits_with_room(write_part, boss):
    # A 200 x 200 mm plate (default spacing 4.7 mm, more than a quarter of the smaller bosses) with a
    # round boss of diameter `boss` standing 8 mm on it. A cup fits on the boss top with (boss - D) / 2
    # of room all round: with >= 1 mm it must be found there, with <= 0 never. The lattice allowance
    # (1.12 mm) plus the 0.5 mm minimum margin alone rejected every cup with less than ~1.6 mm.
    plate = shapes.fuse(shapes.box(200, 200, 10, -100, -100, 0), shapes.cylinder(boss / 2, 8, (37.0, -21.0, 10)))
    cups = [cup(15, rated_force_n=100, rated_torque_nm=10), cup(20, rated_force_n=100, rated_torque_nm=10)]
    part, sets = grasps(write_part(plate), cups, spacing=None, density=0.01)
    for tool, g in zip(cups, sets):
        room = (boss - tool.diameter_mm) / 2
        on_top = np.isclose(g.positions[:, 2], 18.0) & (g.approach[:, 2] > 0.99)
        if room >= 1.0:
            assert on_top.any(), (boss, tool.diameter_mm)
            centre = g.positions[on_top][:, :2] - [37.0, -21.0]
            # every grasp there leaves the cup inside the boss by at least the minimum margin
            assert np.hypot(centre[:, 0], centre[:, 1]).max() <= room - 0.5 + 1e-6
        else:
            assert not on_top.any(), (boss, tool.diameter_mm)


def test_pole_of_a_plane_face_is_sampled(write_part):
    from cadgrasp.part.sampling import sample_surface

    # An L-shaped top (60 x 60 with a 40 x 40 notch): the largest circle inside touches both outer
    # edges at the corner and the notch's inner corner (20, 20): centre c (1, 1) with
    # c = sqrt(2) (20 - c), c = 20 sqrt(2) / (1 + sqrt(2)) = 11.716 mm. No grid point lies there.
    ell = shapes.prism([(0, 0), (60, 0), (60, 20), (20, 20), (20, 60), (0, 60)], 10)
    part = load_part(write_part(ell))
    samples = sample_surface(part, spacing=7.0)
    top = samples.points[np.isclose(samples.points[:, 2], 10.0) & (samples.normals[:, 2] > 0.99)]
    c = 20 * np.sqrt(2) / (1 + np.sqrt(2))
    assert np.hypot(top[:, 0] - c, top[:, 1] - c).min() < 0.05
