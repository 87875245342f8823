"""Physics check of grasps (cadgrasp.sim): known-answer trials on analytic boxes."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("pybullet")

from cadgrasp import load_part  # noqa: E402
from cadgrasp.cad import shapes  # noqa: E402
from cadgrasp.geometry.raycast import RayCaster  # noqa: E402
from cadgrasp.families import family  # noqa: E402
from cadgrasp.families.gripper import simulation as gripper  # noqa: E402
from cadgrasp.families.gripper.spec import ParallelGripper  # noqa: E402
from cadgrasp.families.sponge.spec import FoamPad  # noqa: E402
from cadgrasp.families.suction.spec import SuctionCup  # noqa: E402
from cadgrasp.sim import baseline, vacuum  # noqa: E402
from cadgrasp.sim.world import PartWorld, SimOptions  # noqa: E402
from conftest import SHARED_CAD  # noqa: E402

FAST = SimOptions(lift_mm=30.0, settle_s=0.05, hold_s=0.1, perturb_s=0.2)


def _sim_tool(spec):
    """What the trials take of a spec, as ``simulate`` gets it: from the spec's family."""
    return family(spec.family).simulation(spec).tool


def _cup(**fields):
    base = {"name": "cup", "diameter_mm": 30.0, "penetration_mm": 0.5}
    return _sim_tool(SuctionCup(**{**base, **fields}))


def _trial(path, cup, point, density=None):
    part = load_part(path, density=density)
    with PartWorld(part, FAST) as world:
        return part, vacuum.run_trial(world, RayCaster(part.mesh), cup, np.array(point, float), [0, 0, 1], [1, 0, 0])


def test_cup_at_face_centre_holds_box(write_part):
    path = write_part(shapes.centred_box(100, 60, 20), "box")      # 942 g of steel: 9.2 N
    _, trial = _trial(path, _cup(rated_force_n=60.0, rated_torque_nm=1.0), [0, 0, 10])
    assert trial.code == "success" and trial.lift_code == "success", trial.detail
    # The lift accelerates at 5 m/s^2: the cup must have felt more than the weight.
    assert trial.detail["pull_n"] > 1.2 * trial.detail["weight_n"]


def test_cup_rated_below_weight_fails_insufficient_vacuum(write_part):
    path = write_part(shapes.centred_box(100, 60, 20), "box")
    _, trial = _trial(path, _cup(rated_force_n=5.0, rated_torque_nm=1.0), [0, 0, 10])
    assert trial.code == "insufficient_vacuum"


def test_cup_over_the_edge_does_not_seal(write_part):
    path = write_part(shapes.centred_box(100, 60, 20), "box")
    _, trial = _trial(path, _cup(rated_force_n=60.0, rated_torque_nm=1.0), [45, 0, 10])
    assert trial.code == "insufficient_vacuum" and trial.detail["seal"] == "rim off the part"


def test_grasp_far_from_centre_of_mass_exceeds_low_torque_limit(write_part):
    path = write_part(shapes.centred_box(200, 40, 10), "bar")       # 628 g; lever 80 mm -> 0.49 N*m
    _, far = _trial(path, _cup(rated_force_n=60.0, rated_torque_nm=0.1), [80, 0, 5])
    assert far.code == "torque_exceeded_lift", far.detail
    _, centre = _trial(path, _cup(rated_force_n=60.0, rated_torque_nm=0.1), [0, 0, 5])
    assert centre.lift_code == "success", centre.detail


def test_perturbation_peels_a_tall_part(write_part):
    # A tall block held on top: the weight has no lever, the lateral push m*g has the COM's depth.
    path = write_part(shapes.centred_box(40, 40, 120), "tall")      # 1.5 kg, push 14.8 N x 60 mm = 0.89 N*m
    _, trial = _trial(path, _cup(diameter_mm=35.0, rated_force_n=200.0, rated_torque_nm=0.5), [0, 0, 60])
    assert trial.lift_code == "success" and trial.code == "torque_exceeded_perturb", trial.detail


def test_random_baseline_is_seeded_and_tilted_at_most_five_degrees(write_part):
    part = load_part(write_part(shapes.centred_box(100, 60, 20), "box"))
    a = baseline.random_surface_points(part.mesh, 20, np.random.default_rng(3))
    b = baseline.random_surface_points(part.mesh, 20, np.random.default_rng(3))
    assert np.array_equal(a[0], b[0])
    _, axes, _ = baseline.random_vacuum_grasps(a[0], a[1], np.random.default_rng(4))
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", axes, a[1]), -1, 1)))
    assert angle.max() <= 5.0 + 1e-9 and angle.max() > 0.5


def _gripper_trial(write_part, density, options=FAST):
    tool = _sim_tool(ParallelGripper(
        name="g", max_opening_mm=85, finger_width_mm=20, finger_depth_mm=40, grip_force_n=100,
        friction_coefficient=0.5))                                   # holds 2 * 0.5 * 100 N = 100 N
    part = load_part(write_part(shapes.centred_box(40, 60, 30), "gbox"), density=density)
    with PartWorld(part, options, friction=1.0) as world:
        return gripper.run_trial(world, tool, [0, 0, 5], [0, 0, 1], [1, 0, 0], 40.0)


def test_gripper_across_box_holds_it(write_part):
    trial = _gripper_trial(write_part, 7.85)                         # 565 g
    assert trial.code == "success", trial.detail


def test_gripper_drops_box_heavier_than_friction_capacity(write_part):
    trial = _gripper_trial(write_part, 300.0)                        # 21.6 kg: 212 N > 100 N
    assert trial.code == "lost_during_lift", trial.detail


def test_cup_over_a_step_of_exactly_d_p_seals(write_part):
    # Half the rim 0.5 mm lower: the lip compresses 0.5 mm = d_p on the untilted plane. A least-squares
    # plane would tilt to split the step and spread the rim 0.88 mm (prusa_psu_cover, S-15).
    step = shapes.fuse(shapes.box(50, 40, 10, x=-50, y=-20, z=0), shapes.box(50, 40, 10.5, x=0, y=-20, z=0))
    part = load_part(write_part(step, "step"))
    seal = vacuum.evaluate_seal(RayCaster(part.mesh), part.mesh, _cup(diameter_mm=15.0), np.array([0, 0, 10.5]),
                                np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), SimOptions())
    # Any tilt up to atan(0.5 / 7.5) keeps the rim within 0.5 mm; more would lift the low side clear.
    assert seal.sealed and seal.tilt_deg < 3.9, (seal.reason, seal.tilt_deg)


def test_rim_plane_follows_an_incline_within_the_tilt_limit():
    angle = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    rim = 10 * np.column_stack([np.cos(angle), np.sin(angle)])
    a, b, _, tilt = vacuum._rim_plane(rim, np.tan(np.radians(5)) * rim[:, 0], 10.0)
    assert abs(tilt - 5.0) < 1e-3
    *_, tilt = vacuum._rim_plane(rim, np.tan(np.radians(30)) * rim[:, 0], 10.0)
    assert tilt <= 10.0 + 1e-6


def test_gripper_holds_half_capacity_through_the_push_without_creep(write_part):
    # m (g + a) = half of 2 mu F (the planner's S = 2): the push adds m g sideways, still inside the
    # friction cone, so the part must not creep (it did, 1-2 mm, at 100 solver iterations).
    capacity = 100.0
    part0 = load_part(write_part(shapes.centred_box(40, 60, 30), "gbox"), density=1.0)
    density = 0.5 * capacity / (9.81 + 5.0) * 1000.0 / part0.mass
    trial = _gripper_trial(write_part, density)
    assert trial.code == "success" and trial.detail["slip_mm"] < 0.5, trial.detail


@pytest.mark.parametrize("share, holds", [(0.8, True), (1.25, False)])
def test_a_pinched_box_holds_below_the_friction_law_and_slips_out_above(write_part, share, holds):
    # The 40 x 60 x 30 mm box pinched across its 40 mm with 100 N a side, mu 0.5: the pads hold
    # 2 mu F = 100 N along them; the lift loads them with m (g + a) = share x that, and no push.
    part0 = load_part(write_part(shapes.centred_box(40, 60, 30), "gbox"), density=1.0)
    density = share * 100.0 / (9.81 + FAST.acceleration) * 1000.0 / part0.mass
    trial = _gripper_trial(write_part, density, replace(FAST, perturb_s=0.0))
    if holds:
        assert trial.code == "success" and trial.detail["slip_mm"] < 0.5, trial.detail
    else:
        assert trial.lift_code == "lost_during_lift", trial.detail


_TWIST_GRIPPER = ParallelGripper(name="g", max_opening_mm=85, finger_width_mm=20, finger_depth_mm=40,
                                 grip_force_n=100, friction_coefficient=0.5)


def _twist_trial(write_part, twist_nm, past_edge_mm=0.0):
    """A 120 x 120 x 8 mm plate pinched through its 8 mm at its edge, ``past_edge_mm`` of the 20 mm
    pads beyond it, its centre of mass 30 mm from the closing line across the pads, weighing so that
    m (g + a) x 30 mm is ``twist_nm``, N*m; lifted with no push (across the jaws at the centre of
    mass, 50 mm below the pads, it adds a twist of its own)."""
    part0 = load_part(write_part(shapes.centred_box(120, 120, 8), "tplate"), density=1.0)
    density = twist_nm / (0.030 * (9.81 + FAST.acceleration)) * 1000.0 / part0.mass
    part = load_part(write_part(shapes.centred_box(120, 120, 8), "tplate"), density=density)
    with PartWorld(part, replace(FAST, perturb_s=0.0), friction=1.0) as world:
        # Approach along +X onto the edge; the fingers close along Z; the weight turns the plate about Z.
        return gripper.run_trial(world, _sim_tool(_TWIST_GRIPPER), [50.0 + past_edge_mm, -30.0, 0], [1, 0, 0],
                                 [0, 0, 1], 8.0)


def _pads_twist_nm() -> float:
    """The pads' twisting friction 2 mu F r_mean, uniform pressure on two flat 20 x 20 mm pads, N*m."""
    return 2 * 0.5 * 100 * _TWIST_GRIPPER.pad_mean_radius_mm() / 1000.0


def test_flat_pads_hold_half_their_twisting_friction_without_turning(write_part):
    # Rigid pads on a flat face: Bullet put each pad's whole grip on one point, the two points were
    # opposite and the example plate turned about them at a fifth of the pads' twist capacity.
    trial = _twist_trial(write_part, 0.5 * _pads_twist_nm())
    assert trial.code == "success" and trial.detail["slip_mm"] < 0.5 and trial.detail["turn_deg"] < 1.0, trial.detail


def test_flat_pads_let_a_twist_twice_their_friction_turn_the_part(write_part):
    # Rigid pads lifted it (3.4 mm of slip). Turning about the closing line is not slip (the part turns
    # about the pads' centre, which stays put), so the trial may still count it held.
    trial = _twist_trial(write_part, 2.0 * _pads_twist_nm())
    assert trial.detail["turn_deg"] > 10.0, trial.detail


def test_the_planners_twist_limit_on_a_quarter_pad_holds_and_the_patch_capacity_is_its_limit(write_part):
    # 15 of the 20 mm pads past the plate's edge: the planner's limit is the 20 x 5 mm patch's
    # twisting friction / S (0.70 of the whole pads' / 2). The simulation holds it there and turns the
    # part at 1.3 x the patch's friction (the touching share alone, 0.25, would have put the limit a
    # third as high).
    from cadgrasp.families.gripper import planner as gp
    from cadgrasp.families.planning import PlanContext, PlanOptions

    part = load_part(write_part(shapes.centred_box(120, 120, 8), "tplate"))
    ctx = PlanContext(part=part, samples=None, caster=RayCaster(part.mesh), options=PlanOptions())
    inward, along = np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]])
    _, twist = gp._pad_overlap(ctx, _TWIST_GRIPPER, np.array([[65.0, -30.0, -4.0]]), inward,
                               np.cross(along, inward), along)
    limit_nm = gp._torque_limit_nm(ctx, _TWIST_GRIPPER) * twist[0]
    held = _twist_trial(write_part, limit_nm, past_edge_mm=15.0)
    assert held.code == "success" and held.detail["turn_deg"] < 1.0, held.detail
    turned = _twist_trial(write_part, 1.3 * ctx.options.safety_factor * limit_nm, past_edge_mm=15.0)
    assert turned.detail["turn_deg"] > 10.0 or turned.code != "success", turned.detail


def test_a_face_drafted_4_degrees_across_the_pad_holds_at_the_planners_twist_limit(write_part):
    # The caxif_b1_fork_lever case: a plate 10 mm thick at x = 0 whose +Y face is drafted 4 deg along
    # X, pinched across Y at its top edge by 27 mm pads (1.9 mm of draft across each). The planner
    # counts the drafted pad as touching within its 1 mm tolerance; a rubber pad giving 0.2 mm
    # touches 46 % of it with the pressure rising toward the thick side, which keeps 0.73 of the
    # pad's twisting friction (both pads: 0.87), so the planner's limit (/ S = 2) is inside it and
    # twice the limit is past it. On the fork lever, rigid pads bore on two points and the part turned out.
    from cadgrasp.families.gripper import planner as gp
    from cadgrasp.families.planning import PlanContext, PlanOptions

    slope = np.tan(np.radians(4.0))
    wedge = shapes.prism([(-60.0, 0.0), (60.0, 0.0), (60.0, 10.0 + 60 * slope), (-60.0, 10.0 - 60 * slope)],
                         120.0, -60.0)
    tool = ParallelGripper(name="g", max_opening_mm=85, finger_width_mm=27, finger_depth_mm=65, pad_length_mm=27,
                           grip_force_n=125, friction_coefficient=0.5)
    part0 = load_part(write_part(wedge, "wedge"), density=1.0)
    ctx = PlanContext(part=part0, samples=None, caster=RayCaster(part0.mesh), options=PlanOptions())
    jaw = 10.0 + 30.0 * slope
    mid = np.array([30.0, jaw / 2, 60.0 - 13.5])
    inward, along = np.array([[0, 1.0, 0]]), np.array([[0, 0, 1.0]])
    side = np.cross(along, inward)
    twist = [gp._pad_overlap(ctx, tool, (mid + sign * jaw / 2 * inward[0])[None], -sign * inward, side, along)[1][0]
             for sign in (-1.0, 1.0)]
    limit_nm = gp._torque_limit_nm(ctx, tool) * 0.5 * sum(twist)
    lever_m = abs(part0.centre_of_mass[0] - mid[0]) / 1000.0
    trials = []
    for share in (1.0, 2.0):
        density = share * limit_nm / (lever_m * (9.81 + FAST.acceleration)) * 1000.0 / part0.mass
        part = load_part(write_part(wedge, "wedge"), density=density)
        with PartWorld(part, replace(FAST, perturb_s=0.0), friction=1.0) as world:
            trials.append(gripper.run_trial(world, _sim_tool(tool), mid, [0, 0, 1], [0, 1, 0], jaw))
    held, turned = trials
    assert held.code == "success" and held.detail["slip_mm"] < 1.0 and held.detail["turn_deg"] < 5.0, held.detail
    assert turned.detail["turn_deg"] > 10.0 or turned.code != "success", turned.detail


def test_every_hull_collides_at_its_true_surface(write_part, monkeypatch):
    # A 200 mm bar as 20 hulls of 10 mm: PyBullet's createCollisionShapeArray kept only the first 16,
    # and its default 1 mm margin put every surface 1 mm proud. A short ray down onto each hull's top
    # (z = 10) must hit it within the 0.1 mm margin.
    from cadgrasp.sim import world as world_module

    part = load_part(write_part(shapes.box(200, 10, 10), "bar"))
    corners = np.array([[x, y, z] for x in (0, 10) for y in (0, 10) for z in (0, 10)], float)
    hulls = [(corners + [10.0 * k, 0, 0]) * 1e-3 for k in range(20)]
    monkeypatch.setattr(world_module, "convex_hulls", lambda *args, **kwargs: (hulls, []))
    with PartWorld(part, FAST) as world:
        world.place(np.zeros(3), np.eye(3))
        centres = np.array([[10.0 * k + 5, 5, 10] for k in range(20)])
        tops = np.array([world.to_world(c) for c in centres])
        hits = world.p.rayTestBatch((tops + [0, 0, 0.005]).tolist(), (tops - [0, 0, 0.005]).tolist())
    assert all(h[0] == world.body for h in hits)
    heights_mm = np.array([(h[3][2] - t[2]) * 1000 for h, t in zip(hits, tops)])
    assert np.all(np.abs(heights_mm) < 0.15), heights_mm


def test_gripper_holds_a_light_thin_plate_across_its_thickness(write_part):
    # 60 x 40 x 2.5 mm ABS (6.3 g) pinched through its 2.5 mm: with 50 g fingers and the part pinned by
    # a constraint while they closed, both fingers went through the wall ("closed without holding").
    tool = _sim_tool(ParallelGripper(
        name="g", max_opening_mm=85, finger_width_mm=20, finger_depth_mm=40, grip_force_n=100,
        friction_coefficient=0.5))
    part = load_part(write_part(shapes.centred_box(60, 40, 2.5), "thin"), density=1.05)
    with PartWorld(part, FAST, friction=1.0) as world:
        # Fingers close along Z through the thickness, approaching along +X from the plate's edge.
        trial = gripper.run_trial(world, tool, [22.0, 0, 0], [1, 0, 0], [0, 0, 1], 2.5)
    assert trial.code == "success" and trial.detail["slip_mm"] < 1.0, trial.detail


@pytest.mark.slow
@pytest.mark.skipif(not (SHARED_CAD / "prusa_psu_cover.step").exists(), reason="shared parts absent")
def test_a_thin_wall_pushed_to_the_jaws_centre_stays_there():
    # prusa_psu_cover (steel) in its resting pose 0, a 2F-85 on its 2 mm wall, placed 1.8 mm and
    # 1.9 deg off (the report's noisy copy). The first finger pushes the wall to the jaws' centre;
    # a table that held the part to where it started then walked part and fingers 1 mm back until
    # a finger passed its stroke's end, and the trial counted it "closed without holding" while both
    # pads pressed 65 N. The table now resists motion only (friction), as a real one does.
    part = load_part(str(SHARED_CAD / "prusa_psu_cover.step"), material="steel")
    tool = _sim_tool(ParallelGripper(name="Robotiq 2F-85 style", max_opening_mm=85, finger_width_mm=22,
                                     finger_depth_mm=40, finger_thickness_mm=8, pad_length_mm=22, grip_force_n=235,
                                     friction_coefficient=0.5, max_payload_kg=5.0))
    with PartWorld(part, SimOptions(up=(1.0, 0.0, 0.0)), friction=1.0) as world:
        trial = gripper.run_trial(world, tool, [24.2152066393, 51.0621027040, -16.2114531865],
                                  [0.8591923823, -0.5107412113, 0.0305264690], [0.0262403387, -0.0155983952, -0.9995339587],
                                  2.0)
    assert trial.code == "success" and trial.detail["slip_mm"] < 1.0, trial.detail


@pytest.mark.slow
def test_gripper_holds_a_plate_by_its_edge_with_the_pads_overhanging(write_part):
    # 120 x 120 x 7 mm steel plate (790 g) pinched through its 7 mm at the edge, pads (22 mm) reaching
    # 7 mm past it. One-box pads pressed at one point each, at different corners: the couple turned
    # the plate out of the grasp (a steel disc held at its rim was lost in 10 trials of 10).
    tool = _sim_tool(ParallelGripper(
        name="g", max_opening_mm=85, finger_width_mm=22, finger_depth_mm=40, pad_length_mm=22,
        grip_force_n=235, friction_coefficient=0.5))
    part = load_part(write_part(shapes.centred_box(120, 120, 7), "edge"))
    with PartWorld(part, FAST, friction=1.0) as world:
        trials = [gripper.run_trial(world, tool, [56.0, y, 0], [1, 0, 0], [0, 0, 1], 7.0) for y in (-30.0, 0.0)]
    assert all(t.code == "success" and t.detail["slip_mm"] < 2.0 for t in trials), [t.detail for t in trials]


def test_foam_coverage_on_a_cylinder_is_the_share_of_the_footprint_within_the_usable_depth(write_part):
    # Pad 60 x 60, d_p 5 mm, 7.5 mm thick: it seals over d = 5 - 0.15 x 7.5 = 3.875 mm. On top of a
    # cylinder R 30 (axis along Y) the surface lies within d of the crest for |x| <= sqrt(2 R d - d^2)
    # = 14.75 mm, so 29.5 / 60 = 0.492 of the footprint seals. (Weighting footprint cells by the
    # slope's cosine as well understated it by the mean cosine.)
    spec = FoamPad(name="pad", width_mm=60, height_mm=60, penetration_mm=5.0, thickness_mm=7.5, min_coverage=0.45)
    assert spec.usable_depth_mm == pytest.approx(3.875)
    pad = _sim_tool(spec)
    part = load_part(write_part(shapes.cylinder(30, 200, base=(0, -100, 0), axis=(0, 1, 0)), "cyl"))
    seal = vacuum.evaluate_seal(RayCaster(part.mesh), part.mesh, pad, np.array([0, 0, 30.0]),
                                np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), SimOptions())
    d = spec.usable_depth_mm
    expected = 2 * np.sqrt(2 * 30 * d - d ** 2) / 60
    assert seal.sealed and abs(seal.coverage - expected) < 0.015, (seal.coverage, expected)


def _side_trial(path, cup, up):
    """A cup on the +X face of the 100 x 60 x 20 box, picked with world up ``up`` (part frame)."""
    import dataclasses

    part = load_part(path)
    with PartWorld(part, dataclasses.replace(FAST, up=up)) as world:
        trial = vacuum.run_trial(world, RayCaster(part.mesh), cup, np.array([50.0, 0, 0]), [1, 0, 0], [0, 1, 0])
        return trial, world.lift_axis


def test_picked_as_it_lies_gravity_turns_with_the_pose(write_part):
    path = write_part(shapes.centred_box(100, 60, 20), "box")      # 942 g of steel: 9.2 N, 13.9 N at a = 5
    weak = _cup(diameter_mm=16.0, rated_force_n=15.0, rated_torque_nm=5.0)
    # Lifted along its axis the cup pulls 13.9 N of its 15 N.
    trial, axis = _side_trial(path, weak, None)
    assert trial.lift_code == "success", trial.detail
    assert axis == pytest.approx([0, 0, 1])
    # The box lying on its 100 x 60 face: the cup on the side carries the weight as shear, and its lip
    # holds at most 0.5 x 15 N = 7.5 N of it.
    trial, axis = _side_trial(path, weak, (0.0, 0.0, 1.0))
    assert axis @ [0, 0, 1] == pytest.approx(0.0, abs=1e-9)  # world up across the tool axis
    assert trial.lift_code != "success", trial.detail
    strong = _cup(diameter_mm=16.0, rated_force_n=60.0, rated_torque_nm=5.0)  # 30 N of lip friction
    trial, _ = _side_trial(path, strong, (0.0, 0.0, 1.0))
    assert trial.lift_code == "success", trial.detail


def test_a_finger_that_misses_its_contact_points_for_a_step_still_holds_but_one_that_lets_go_does_not():
    """Bullet may drop a pressed pad's contact points for one step (thin walls, 0.5 mm breaking
    threshold): the grasp is lost only after a finger has touched nothing for _CONTACT_GAP_S."""
    class Contacts:
        def __init__(self, script):
            self.script, self.step = script, 0

        def getContactPoints(self, gripper, body, link, _):
            return [("point",)] if self.script[self.step][link] else []

    trial = object.__new__(gripper._GripperTrial)
    options = SimOptions()
    gap = options.steps(gripper._CONTACT_GAP_S)
    assert 1 <= gap <= 10  # a few steps at the simulation's rate, far below a falling part's time to leave
    flicker = [(True, True)] * 5 + [(True, False)] + [(True, True)] * 5 + [(False, True)] * gap + [(True, True)]
    let_go = [(True, True)] * 5 + [(True, False)] * (gap + 1)
    for script, expected in ((flicker, True), (let_go, False)):
        trial.p, trial.options, trial.gripper, trial.world = Contacts(script), options, 0, type("W", (), {"body": 1})
        trial.untouched_steps = [0, 0]
        held = []
        for step in range(len(script)):
            trial.p.step = step
            trial._count_touching()
            held.append(trial._both_touch())
        assert all(held) is expected, held
        assert held[-1] is expected
