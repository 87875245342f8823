"""Robustness (planning/robust.py and each family's ``perturbed_pass``): the share of perturbed
placements that pass the planner's own tests, with known answers."""
from __future__ import annotations

import numpy as np
import pytest

import cadgrasp
from cadgrasp.cad import shapes
from cadgrasp.core.frames import matrices_from_quaternions
from cadgrasp.families import family
from cadgrasp.families.gripper.spec import ParallelGripper
from cadgrasp.families.planning import PlanContext, PlanOptions
from cadgrasp.families.sponge.spec import FoamPad
from cadgrasp.families.suction.spec import SuctionCup
from cadgrasp.geometry.raycast import RayCaster
from cadgrasp.planning import reach, robust
from cadgrasp.sim import vacuum
from cadgrasp.sim.world import SimOptions

CUP = SuctionCup(name="cup 20", diameter_mm=20, penetration_mm=0.5, rated_force_n=50, rated_torque_nm=2.0)


def test_placement_noise_is_seeded_and_within_its_bounds():
    a, b = robust.placement_noise(500, 2.0, 3.0), robust.placement_noise(500, 2.0, 3.0)
    assert np.array_equal(a.offsets, b.offsets) and np.array_equal(a.tilt_rad, b.tilt_rad)
    assert np.linalg.norm(a.offsets, axis=1).max() <= 2.0 and np.degrees(np.abs(a.tilt_rad)).max() <= 3.0
    # Uniform over the disk: a quarter of the offsets lie within half the radius.
    assert np.mean(np.linalg.norm(a.offsets, axis=1) <= 1.0) == pytest.approx(0.25, abs=0.05)


def test_perturbed_frames_move_across_the_axis_and_tilt_it_rigidly():
    grasps = cadgrasp.plan_part(cadgrasp.load_part(_plate_path()), [CUP], spacing=10.0,
                                options=PlanOptions(poses="none", robustness_samples=0)).grasp_sets[0]
    noise = robust.placement_noise(64, 2.0, 3.0)
    positions, axes, x_axes = robust.perturbed_poses(grasps, noise)
    rotation = matrices_from_quaternions(grasps.quaternions)
    shift = positions - grasps.positions[:, None, :]
    assert np.allclose(np.einsum("kmi,ki->km", shift, rotation[:, :, 2]), 0.0, atol=1e-9)
    assert np.allclose(np.linalg.norm(shift, axis=2), np.linalg.norm(noise.offsets, axis=1)[None], atol=1e-9)
    tilt = np.degrees(np.arccos(np.clip(np.einsum("kmi,ki->km", axes, rotation[:, :, 2]), -1, 1)))
    assert np.allclose(tilt, np.degrees(np.abs(noise.tilt_rad))[None], atol=1e-6)
    assert np.allclose(np.einsum("kmi,kmi->km", axes, x_axes), 0.0, atol=1e-9)
    assert np.allclose(np.linalg.norm(x_axes, axis=2), 1.0)


_PLATE = {}


def _plate_path():
    return _PLATE["path"]


@pytest.fixture(autouse=True)
def plate(write_part):
    """A 120 x 120 x 10 mm plate with a round boss 1 mm wider than the 20 mm cup in each direction."""
    shape = shapes.fuse(shapes.box(120, 120, 10, -60, -60, 0), shapes.cylinder(11.0, 5.0, base=(30.0, 30.0, 10.0)))
    _PLATE["path"] = write_part(shape, "boss_plate")
    return _PLATE["path"]


def _robustness_of(part, tools, **options):
    result = cadgrasp.plan_part(part, tools, spacing=3.0, options=PlanOptions(**{"poses": "none", **options}))
    return result


def test_cup_with_one_mm_of_room_is_not_robust_in_the_middle_of_a_large_face_it_is():
    part = cadgrasp.load_part(_plate_path(), material="aluminium")
    (cups,) = _robustness_of(part, [CUP], cluster=False).grasp_sets
    robustness = cups.score_parts["robustness"]
    top = cups.approach[:, 2] > 0.999
    on_boss = np.flatnonzero(top & np.isclose(cups.positions[:, 2], 15.0))
    # The boss's pole (1 mm from its rim all round) and any sample near it with the minimum margin.
    assert len(on_boss) and np.all(cups.score_parts["margin_mm"][on_boss] <= 1.0)
    pole = on_boss[np.argmin(np.linalg.norm(cups.positions[on_boss, :2] - [30.0, 30.0], axis=1))]
    # Offsets uniform over a 2 mm disk: about the quarter within 1 mm keep the cup on the boss.
    assert 0.0 < robustness[pole] < 0.6
    assert np.all(robustness[on_boss] < 0.9)
    middle = np.flatnonzero(top & np.isclose(cups.positions[:, 2], 10.0)
                            & (np.linalg.norm(cups.positions[:, :2] - [-25.0, -25.0], axis=1) < 10))
    assert len(middle) and np.all(robustness[middle] == 1.0)
    # The score carries it: the fragile grasp ranks below the one in the middle.
    assert cups.score[pole] < cups.score[middle].min()


def test_a_fragile_grasp_is_not_reachable_and_says_why():
    part = cadgrasp.load_part(_plate_path(), material="aluminium")
    result = cadgrasp.plan_part(part, [CUP], spacing=3.0, options=PlanOptions(up=(0.0, 0.0, 1.0)))
    (entry,) = result.poses
    cups = result.grasp_sets[0]
    fragile = np.flatnonzero(cups.score_parts["robustness"] < 0.9)
    assert len(fragile) and not set(fragile) & set(entry.order[0])
    assert set(entry.why[0][fragile]) <= {reach.FRAGILE, reach.TILTED, reach.ON_SUPPORT, reach.TOUCHES_SUPPORT,
                                          reach.LOAD}
    assert reach.FRAGILE in set(entry.why[0][fragile])
    everything = cadgrasp.plan_part(part, [CUP], spacing=3.0,
                                    options=PlanOptions(up=(0.0, 0.0, 1.0), min_robustness=0.0)).poses[0]
    assert set(entry.order[0]) < set(everything.order[0])


def test_every_family_measures_its_own_robustness():
    part = cadgrasp.load_part(_plate_path(), material="aluminium")
    pad = FoamPad(name="pad", width_mm=40, height_mm=40, penetration_mm=6, min_coverage=0.6, rated_force_n=40)
    gripper = ParallelGripper(name="g", max_opening_mm=140, finger_width_mm=20, finger_depth_mm=40,
                              grip_force_n=100)
    result = _robustness_of(part, [CUP, pad, gripper])
    for grasps in result.grasp_sets:
        r = grasps.score_parts["robustness"]
        assert len(r) == len(grasps) > 0 and np.all((r >= 0) & (r <= 1))
        assert np.any(r == 1.0), grasps.tool.name   # some grasp of each is far from every edge
    # No robustness measured: no score part, the score as planned.
    plain = _robustness_of(part, [CUP], robustness_samples=0).grasp_sets[0]
    assert "robustness" not in plain.score_parts


@pytest.mark.parametrize("length, fragile", [(10.4, True), (60.0, False)])
def test_gripper_robustness_sees_a_pad_sliding_off_the_end_of_a_rib(write_part, length, fragile):
    # Fingers 10 mm wide pinch a 4 mm thick rib from above, the pad's width along the rib: on a
    # 10.4 mm rib 0.2 mm of room each side, so an offset along it beyond 1.2 mm leaves under 90 % of
    # the pad touching (min_pad_overlap 0.9); a 60 mm rib keeps the pad on it whatever the offset.
    part = cadgrasp.load_part(write_part(shapes.box(length, 4, 12, -length / 2, -2, 0), f"rib_{length:g}"))
    # A stroke under the rib's length (the fingers close across it only) that opens each finger
    # 2.95 mm off the rib, more than the 2 mm placement error.
    gripper = ParallelGripper(name="g", max_opening_mm=9.9, finger_width_mm=10, finger_depth_mm=30,
                              pad_length_mm=6, grip_force_n=200, min_pad_overlap=0.9)
    result = cadgrasp.plan_part(part, [gripper], spacing=1.0, options=PlanOptions(poses="none", cluster=False))
    grasps = result.grasp_sets[0]
    closing = matrices_from_quaternions(grasps.quaternions)[:, :, 0]
    centred = np.flatnonzero((grasps.approach[:, 2] > 0.999) & (np.abs(closing[:, 1]) > 0.999)
                             & (np.abs(grasps.positions[:, 0]) < 0.3) & (np.abs(grasps.positions[:, 2] - 6) < 1.5))
    assert len(centred)
    robustness = grasps.score_parts["robustness"][centred]
    if fragile:
        assert np.all((robustness > 0.2) & (robustness < 0.9)), robustness
    else:
        assert np.all(robustness == 1.0), robustness


def test_cup_robustness_sees_an_edge_under_the_last_tenths_of_its_lip(write_part):
    # A 15 mm cup centred on a round boss 1 mm wider all round: a placement keeps it sealed exactly
    # when its centre stays within 1 mm of the boss's axis. The height map's 1 mm lattice reaches
    # only 7.0 mm of the 7.5 mm radius along the axes, so without the rim the planner passes
    # placements whose lip hangs up to 0.5 mm over the edge, which the simulation's seal fails.
    cup = SuctionCup(name="cup 15", diameter_mm=15, penetration_mm=0.5, rated_force_n=50, rated_torque_nm=2.0)
    shape = shapes.fuse(shapes.box(120, 120, 10, -60, -60, 0), shapes.cylinder(8.5, 5.0, base=(30.0, 30.0, 10.0)))
    part = cadgrasp.load_part(write_part(shape, "boss_15"), material="aluminium")
    result = _robustness_of(part, [cup], cluster=False, robustness_samples=0)
    cups = result.grasp_sets[0]
    on_boss = np.flatnonzero((cups.approach[:, 2] > 0.999) & np.isclose(cups.positions[:, 2], 15.0))
    pole = cups.take(on_boss[[np.argmin(np.linalg.norm(cups.positions[on_boss, :2] - [30.0, 30.0], axis=1))]])
    noise = robust.placement_noise(96, 2.0, 3.0, seed=3)
    positions, axes, x_axes = robust.perturbed_poses(pole, noise)
    ctx = PlanContext(part=part, samples=result.samples, caster=RayCaster(part.mesh), options=result.options)
    passed = family("suction").perturbed_pass(ctx, pole, positions, axes, x_axes)[0]
    off_axis = np.linalg.norm(positions[0, :, :2] - [30.0, 30.0], axis=1)
    clear = np.abs(off_axis - 1.0) > 0.05          # the mesh's chords blur the boss's rim by a few 1e-2 mm
    assert clear.sum() > 80 and (off_axis[clear] > 1.0).sum() > 20
    assert np.array_equal(passed[clear], off_axis[clear] < 1.0)
    # The simulation's own seal test agrees placement by placement.
    sim_tool = family("suction").simulation(cup).tool
    sealed = [vacuum.evaluate_seal(ctx.caster, part.mesh, sim_tool, positions[0, j], axes[0, j], x_axes[0, j],
                                   SimOptions()).sealed for j in range(len(passed))]
    assert np.array_equal(passed, sealed)


def test_side_of_the_threshold_is_undecided_exactly_where_the_binomial_law_allows_both():
    from math import comb
    draws, t = 32, 0.9

    def at_least(x):
        return sum(comb(draws, i) * t ** i * (1 - t) ** (draws - i) for i in range(x, draws + 1))

    expected = [x for x in range(draws + 1) if at_least(x) > robust.SIDE_LEVEL and 1 - at_least(x + 1) > robust.SIDE_LEVEL]
    assert expected == [26, 27, 28, 29, 30, 31]
    assert np.flatnonzero(robust.undecided(np.arange(draws + 1), draws, t)).tolist() == expected
    # A threshold of 0 or 1 is met or missed by any count.
    assert not robust.undecided(np.arange(draws + 1), draws, 0.0).any()
    assert not robust.undecided(np.arange(draws + 1), draws, 1.0).any()


def test_undecided_robustness_is_refined_towards_the_true_share(write_part):
    # A 15 mm cup on a round boss with 1.855 mm of room all round keeps its seal exactly when its
    # centre stays within that room: offsets uniform over a 2 mm disk keep (1.855 / 2)^2 = 0.86
    # of the placements (the tilt of 3 deg is within the lip's swivel on the flat boss).
    cup = SuctionCup(name="cup 15", diameter_mm=15, penetration_mm=0.5, rated_force_n=50, rated_torque_nm=2.0)
    room = 1.855
    shape = shapes.fuse(shapes.box(120, 120, 10, -60, -60, 0), shapes.cylinder(7.5 + room, 5.0, base=(30.0, 30.0, 10.0)))
    part = cadgrasp.load_part(write_part(shape, "boss_room"), material="aluminium")
    result = _robustness_of(part, [cup], cluster=False, robustness_samples=0)
    cups = result.grasp_sets[0]
    on_boss = np.flatnonzero((cups.approach[:, 2] > 0.999) & np.isclose(cups.positions[:, 2], 15.0))
    pole = cups.take(on_boss[[np.argmin(np.linalg.norm(cups.positions[on_boss, :2] - [30.0, 30.0], axis=1))]])
    ctx = PlanContext(part=part, samples=result.samples, caster=RayCaster(part.mesh), options=result.options)
    first = robust.robustness(ctx, pole, robust.placement_noise(32, 2.0, 3.0, robust.SEED))[0]
    refined = robust.refined_robustness(ctx, pole, 32, 2.0, 3.0, 0.9)[0]
    more = robust.robustness(ctx, pole, robust.placement_noise(128, 2.0, 3.0, robust.REFINE_SEED))[0]
    assert robust.undecided(np.array([round(first * 32)]), 32, 0.9)[0]
    assert refined == pytest.approx((32 * first + 128 * more) / 160)
    # 160 draws estimate 0.86 to about +-0.03; 32 draws to +-0.06.
    assert abs(refined - room ** 2 / 4) < 0.04
    # Far from the threshold the first draws decide (0.999 against about 0.86): none are drawn again.
    assert robust.refined_robustness(ctx, pole, 32, 2.0, 3.0, 0.999)[0] == pytest.approx(first)
