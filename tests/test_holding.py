"""Grasps reachable in a resting pose hold the part as it lies (planning/reach.py rule 4, the
families' ``holding`` on core/statics.py), with known answers, and the simulation agrees."""
from __future__ import annotations

import numpy as np
import pytest

import cadgrasp
from cadgrasp.cad import shapes
from cadgrasp.core.frames import matrices_from_axes, quaternions_from_matrices
from cadgrasp.core.grasps import GraspSet
from cadgrasp.core.physics import G
from cadgrasp.families import family
from cadgrasp.families.gripper.spec import ParallelGripper
from cadgrasp.families.planning import PlanOptions
from cadgrasp.families.suction.spec import SuctionCup
from cadgrasp.geometry import poses
from cadgrasp.planning import reach

ACCEL = 5.0


def _side_cups(result):
    """Grasps of each cup on the box's +X side (x = 50), by tool."""
    return [np.flatnonzero((g.approach @ [1.0, 0, 0] > 0.999) & np.isclose(g.positions[:, 0], 50.0))
            for g in result.grasp_sets]


@pytest.fixture(scope="module")
def box(tmp_path_factory):
    """A 100 x 60 x 40 mm ABS box, lying on its 100 x 60 face (z = 0) in pose ``up = +Z``."""
    path = shapes.write_step(shapes.box(100, 60, 40, -50, -30, 0), str(tmp_path_factory.mktemp("box") / "box.step"))
    return cadgrasp.load_part(path, material="abs")


@pytest.mark.parametrize("safety", [1.0, 2.0])
def test_cup_on_a_vertical_face_needs_m_g_plus_a_s_over_mu(box, safety):
    weight = box.mass / 1000.0 * (G + ACCEL)
    need = weight * safety / 0.5
    cups = [SuctionCup(name=f"cup {k}", diameter_mm=20, penetration_mm=0.5, rated_force_n=need * k,
                       rated_torque_nm=5.0) for k in (0.97, 1.03)]
    options = PlanOptions(up=(0.0, 0.0, 1.0), max_tilt_deg=90.0, safety_factor=safety, acceleration=ACCEL)
    result = cadgrasp.plan_part(box, cups, spacing=4.0, options=options)
    (entry,) = result.poses
    weak, strong = _side_cups(result)
    assert len(weak) and len(strong)   # both hold the box lifted along their axis (the planner's own test)
    # As the box lies, the side cups carry its weight as shear on the lip: mu F against S m (g + a).
    assert not set(weak) & set(entry.order[0])
    assert set(entry.why[0][weak]) == {reach.LOAD}
    # Up the side, clear of the table, every strong cup holds.
    clear = strong[result.grasp_sets[1].positions[strong, 2] > 10 + reach.SUPPORT_CLEARANCE_MM + 0.1]
    assert len(clear) and set(clear) <= set(entry.order[1])
    if safety == 2.0:
        from cadgrasp.planning.selection import select_tools

        row = next(r for r in reach.select_in_pose(result, select_tools(result), entry)["tools"]
                   if r["tool"] == "cup 0.97")
        assert row["unreachable"]["load"] >= len(weak)   # every side face alike
        assert row["load_reason"] == (f"load as it lies: needs {safety * weight:.3g} N across the lip, "
                                      f"holds {0.5 * need * 0.97:.3g} N")


@pytest.mark.slow
def test_simulation_agrees_with_the_side_cup_threshold(box):
    pytest.importorskip("pybullet")
    import dataclasses

    from cadgrasp.geometry.raycast import RayCaster
    from cadgrasp.sim import vacuum
    from cadgrasp.sim.world import PartWorld, SimOptions

    weight = box.mass / 1000.0 * (G + ACCEL)
    need = weight / 0.5                       # S = 1: the simulation has no safety factor
    options = dataclasses.replace(SimOptions(lift_mm=30.0, settle_s=0.05, hold_s=0.1, perturb_s=0.0,
                                             acceleration=ACCEL), up=(0.0, 0.0, 1.0))
    codes = {}
    with PartWorld(box, options) as world:
        for k in (0.97, 1.03):
            cup = family("suction").simulation(SuctionCup(name="c", diameter_mm=20, penetration_mm=0.5,
                                                          rated_force_n=need * k, rated_torque_nm=5.0)).tool
            trial = vacuum.run_trial(world, RayCaster(box.mesh), cup, np.array([50.0, 0, 20.0]), [1, 0, 0], [0, 1, 0])
            codes[k] = trial.lift_code
    assert codes[0.97] != "success" and codes[1.03] == "success", codes


def _bar_grasp(tool, bar):
    """One pinch across the bar's width (closing axis Y) from above (+Z), at its centre of mass."""
    com = np.asarray(bar.centre_of_mass, dtype=float)
    rotation = matrices_from_axes(np.array([[0.0, 1.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]))
    return GraspSet(tool=tool, positions=com[None], approach=np.array([[0.0, 0.0, 1.0]]),
                    quaternions=quaternions_from_matrices(rotation), torque_nm=np.zeros(1), score=np.ones(1),
                    face=np.zeros(1, dtype=np.int64),
                    extras={"jaw_width": np.array([20.0]), "pad_overlap": np.ones(1)})


def test_gripper_pinching_a_bar_tilted_45_degrees_holds_at_the_friction_law_grip(write_part):
    bar = cadgrasp.load_part(write_part(shapes.box(200, 20, 20, -100, -10, 0), "bar"))   # 628 g of steel
    weight = bar.mass / 1000.0 * (G + ACCEL)
    mu, safety = 0.5, 2.0
    # The pose turns the bar 45 deg about its length: the closing axis (Y) then rises 45 deg, so
    # W / sqrt 2 lies along the pads and W / sqrt 2 along the closing axis, which unloads one pad:
    # S W / sqrt 2 <= mu (2 F - S W / sqrt 2).
    grip = safety * weight * (1.0 + mu) / (2.0 * np.sqrt(2.0) * mu)
    pose = poses.pose_from_up(bar, (0.0, -np.sqrt(0.5), np.sqrt(0.5)))
    options = PlanOptions(safety_factor=safety, acceleration=ACCEL)
    verdicts = {}
    for k in (0.98, 1.02):
        tool = ParallelGripper(name="g", max_opening_mm=85, finger_width_mm=22, finger_depth_mm=40,
                               grip_force_n=grip * k, friction_coefficient=mu)
        grasps = _bar_grasp(tool, bar)
        # Lifted along its approach it holds either way: 2 mu F > S m (g + a).
        assert 2 * mu * tool.grip_force_n > safety * weight
        (held,) = reach.pose_holding(bar, grasps, [pose], options)
        verdicts[k] = bool(held.ok[0])
        assert np.degrees(np.arccos(pose.up @ [0, 0, 1.0])) == pytest.approx(45.0)
    assert verdicts == {0.98: False, 1.02: True}
