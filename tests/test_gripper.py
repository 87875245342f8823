"""Parallel gripper: tool spec, template, and grasps with known answers on analytic parts.

Every planning test checks the grasps against the part without the planner's own machinery: points
sampled inside the fingers and palm, each swept from far out along the approach to the grasp, must
all lie outside the part (trimesh's ``contains``), and the contacts must lie on the part's surface.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import cadgrasp
from cadgrasp.cad import shapes
from cadgrasp.export.thesis_json import to_document
from cadgrasp.tools import load_tools, parse_tool
from cadgrasp.families.gripper.spec import ParallelGripper

SPACING = 4.0
SWEEP_MM = 150.0   # how far back along the approach the swept volumes are checked


def gripper(**overrides) -> ParallelGripper:
    fields = dict(name="test 140", max_opening_mm=140, finger_width_mm=27, finger_depth_mm=65.5,
                  finger_thickness_mm=10, grip_force_n=125, max_payload_kg=2.5)
    fields.update(overrides)
    return ParallelGripper(**fields)


def plan(write_part, shape, tool, name="part", density=1.0):
    """Plan one tool; density 1 g/cm^3 keeps the geometric tests clear of the payload limit."""
    part = cadgrasp.load_part(write_part(shape, name), density=density)
    result = cadgrasp.plan_part(part, [tool], spacing=SPACING)
    return part, result.grasp_sets[0], result


def _box_points(lo, hi, count, rng):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return lo + rng.random((count, 3)) * (hi - lo)


def gripper_volume_points(tool: ParallelGripper, grasps, rng, per_box=300) -> np.ndarray:
    """World points inside both fingers and the palm, each as a column from its final position to
    SWEEP_MM back along the approach (the volume the tool sweeps on its way in)."""
    t, half_w = tool.finger_thickness_mm, tool.finger_width_mm / 2.0
    tip, behind = tool.pad_mm / 2.0, tool.finger_depth_mm - tool.pad_mm / 2.0
    gap = 0.7  # the finger's pad face stands just off the contact: a touch is not a collision
    out = []
    for k in range(len(grasps)):
        w = grasps.extras["jaw_width"][k]
        local = [
            _box_points([w / 2 + gap, -half_w, -tip + 0.1], [w / 2 + t, half_w, behind + SWEEP_MM], per_box, rng),
            _box_points([-w / 2 - t, -half_w, -tip + 0.1], [-w / 2 - gap, half_w, behind + SWEEP_MM], per_box, rng),
            _box_points([-tool.max_opening_mm / 2 - t, -half_w, behind + 0.1],
                        [tool.max_opening_mm / 2 + t, half_w, behind + SWEEP_MM], per_box, rng),
        ]
        rotation = Rotation.from_quat(grasps.quaternions[k]).as_matrix()
        out.append(grasps.positions[k] + np.vstack(local) @ rotation.T)
    return np.vstack(out) if out else np.zeros((0, 3))


def assert_collision_free(part, tool, grasps):
    rng = np.random.default_rng(1)
    points = gripper_volume_points(tool, grasps, rng)
    inside = part.mesh.contains(points)
    assert not inside.any(), f"{inside.sum()} gripper points inside the part"
    # The pose frame: +X along contact_a -> contact_b, +Z the approach, both unit and orthogonal.
    rotation = Rotation.from_quat(grasps.quaternions).as_matrix()
    # Each contact is where the closing line crosses the surface: material just inside, air outside.
    x = rotation[:, :, 0]
    for contact, inward in ((grasps.extras["contact_a"], x), (grasps.extras["contact_b"], -x)):
        assert part.mesh.contains(contact + 0.3 * inward).all()
        assert not part.mesh.contains(contact - 0.3 * inward).any()
    closing = grasps.extras["contact_b"] - grasps.extras["contact_a"]
    closing /= np.linalg.norm(closing, axis=1, keepdims=True)
    assert np.allclose(rotation[:, :, 0], closing, atol=1e-6)
    assert np.allclose(rotation[:, :, 2], grasps.approach, atol=1e-9)
    assert np.allclose(grasps.positions, 0.5 * (grasps.extras["contact_a"] + grasps.extras["contact_b"]))


def test_volume_check_catches_a_finger_in_the_part(write_part):
    """The independent check itself must be able to fail: move every grasp 20 mm into the part."""
    tool = gripper()
    part, grasps, _ = plan(write_part, shapes.centred_box(50, 60, 160), tool)
    assert len(grasps)
    moved = grasps.take(np.arange(len(grasps)))
    moved.positions = moved.positions - 20.0 * moved.approach
    assert part.mesh.contains(gripper_volume_points(tool, moved, np.random.default_rng(0))).any()


def test_box_pairs_on_opposite_faces_only(write_part):
    tool = gripper()
    part, grasps, _ = plan(write_part, shapes.centred_box(50, 60, 160), tool)
    assert len(grasps) > 0
    width = grasps.extras["jaw_width"]
    assert np.all((np.abs(width - 50) < 0.05) | (np.abs(width - 60) < 0.05))  # 160 exceeds the stroke
    assert (np.abs(width - 50) < 0.05).any() and (np.abs(width - 60) < 0.05).any()
    a, b = grasps.extras["contact_a"], grasps.extras["contact_b"]
    closing = (b - a) / width[:, None]
    axis = np.argmax(np.abs(closing), axis=1)
    assert np.allclose(np.abs(closing[np.arange(len(a)), axis]), 1.0, atol=1e-6)
    half = np.array([25.0, 30.0, 80.0])[axis]
    assert np.allclose(np.abs(a[np.arange(len(a)), axis]), half, atol=0.05)
    assert np.allclose(np.abs(b[np.arange(len(b)), axis]), half, atol=0.05)
    assert np.allclose(grasps.positions[np.arange(len(a)), axis], 0.0, atol=0.05)
    # Flat pads on flat faces: the full pad touches wherever the pad is inside the face.
    assert grasps.extras["pad_overlap"].max() == pytest.approx(1.0)
    assert_collision_free(part, tool, grasps)


def test_solid_cylinder_grasped_across_the_diameter(write_part):
    tool = gripper()
    part, grasps, _ = plan(write_part, shapes.cylinder(25, 200), tool)
    assert len(grasps) > 0
    assert np.allclose(grasps.extras["jaw_width"], 50.0, atol=0.2)
    assert np.all(np.hypot(grasps.positions[:, 0], grasps.positions[:, 1]) < 0.2)  # on the axis
    rotation = Rotation.from_quat(grasps.quaternions).as_matrix()
    assert np.all(np.abs(rotation[:, 2, 0]) < 1e-6)   # closing axis horizontal
    # Both a side approach and a top approach (near the top end, palm above the end face) exist.
    assert (np.abs(grasps.approach[:, 2]) < 1e-6).any()
    top = grasps.approach[:, 2] > 0.999
    assert top.any()
    assert np.all(grasps.positions[top, 2] >= 200 - tool.palm_behind_contact_mm - 1e-6)
    assert_collision_free(part, tool, grasps)


def test_tube_outside_diameter_and_no_wide_finger_in_the_bore(write_part):
    tool = gripper()
    part, grasps, _ = plan(write_part, shapes.tube(25, 15, 200), tool)
    assert len(grasps) > 0
    # A 27 mm wide, 10 mm thick finger does not fit a 30 mm bore: only the outside diameter.
    assert np.allclose(grasps.extras["jaw_width"], 50.0, atol=0.2)
    assert_collision_free(part, tool, grasps)


def test_tube_wall_gripped_from_the_open_end_by_a_thin_finger(write_part):
    tool = gripper(name="thin", max_opening_mm=30, finger_width_mm=6, finger_thickness_mm=4,
                   finger_depth_mm=30, pad_length_mm=6)
    # Light (0.1 g/cm^3): 6 mm pads twist out above 0.14 N*m, and a wall grasp at the tube's end has
    # a 100 mm lever; this test is about the geometry of a finger in the bore.
    part, grasps, _ = plan(write_part, shapes.tube(25, 15, 200), tool, density=0.1)
    wall = np.abs(grasps.extras["jaw_width"] - 10.0) < 0.2
    assert wall.any()
    assert np.all(wall | (np.abs(grasps.extras["jaw_width"] - 10.0) < 0.2))
    # The finger in the bore can only come in along the tube's axis, near an open end.
    assert np.all(np.abs(grasps.approach[wall, 2]) > 0.999)
    z = grasps.positions[wall, 2]
    end = np.where(grasps.approach[wall, 2] > 0, 200.0 - z, z)
    assert np.all(end <= tool.palm_behind_contact_mm + 1e-6)
    assert_collision_free(part, tool, grasps)


def test_plate_too_wide_gripped_across_its_thickness_near_the_edges(write_part):
    tool = gripper()
    part, grasps, _ = plan(write_part, shapes.centred_box(200, 180, 10), tool)
    assert len(grasps) > 0
    assert np.allclose(grasps.extras["jaw_width"], 10.0, atol=0.05)   # never across 200 or 180
    assert np.all(np.abs(grasps.approach[:, 2]) < 1e-6)               # from the side
    # The palm stops the plate's edge: the contact is at most palm_behind from the edge it faces.
    p, z = grasps.positions, grasps.approach
    reach = np.min(np.where(np.abs(z[:, :2]) > 1e-9,
                            (np.sign(z[:, :2]) * np.array([100.0, 90.0]) - p[:, :2]) / np.where(
                                np.abs(z[:, :2]) > 1e-9, z[:, :2], 1.0), np.inf), axis=1)
    assert np.all(reach <= tool.palm_behind_contact_mm + 1e-6)
    assert_collision_free(part, tool, grasps)


def test_part_heavier_than_the_friction_capacity_gets_none(write_part):
    shape = shapes.centred_box(50, 50, 50)  # steel: 981 g, needs 29 N at S = 2, a = 5 m/s^2
    weak = gripper(name="weak", grip_force_n=10.0)  # 2 * 0.5 * 10 N = 10 N of friction
    part, grasps, result = plan(write_part, shape, weak, density=7.85)
    assert len(grasps) == 0
    assert grasps.rejected["force"] == len(result.samples)
    _, strong, _ = plan(write_part, shape, gripper(name="strong", grip_force_n=40.0), name="again", density=7.85)
    assert len(strong) > 0
    assert np.allclose(strong.score_parts["force_safety_factor"], 40.0 / (0.981 * (9.80665 + 5.0)), rtol=1e-3)


def test_template_entry_and_missing_field_path():
    entry = {"name": "Example gripper 140 mm stroke", "type": "gripper", "specification": {
        "end_effector": {"type": "rectangular", "dimensions": {"y": 27, "z": 65.5}},
        "max_load": {"max_payload": 2.5, "max_force": 125, "max_torque": False},
        "max_distances": {"min_reach": 0, "max_reach": 142.8, "min_stroke": 0, "max_stroke": 140}}}
    tool = parse_tool(entry)
    assert isinstance(tool, ParallelGripper)
    assert (tool.max_opening_mm, tool.finger_width_mm, tool.finger_depth_mm, tool.grip_force_n) == (140, 27, 65.5, 125)
    assert tool.friction_coefficient == 0.5 and tool.rated_torque_nm is None
    del entry["specification"]["max_distances"]["max_stroke"]
    with pytest.raises(ValueError, match=r"\$\.specification\.max_distances\.max_stroke"):
        parse_tool(entry)
    with pytest.raises(ValueError, match="min_opening_mm"):
        gripper(min_opening_mm=150)


def test_catalogue_has_two_grippers_and_export_writes_contacts(write_part):
    grippers = [t for t in load_tools() if t.family == "gripper"]
    assert len(grippers) == 2
    part = cadgrasp.load_part(write_part(shapes.centred_box(50, 60, 160)), density=1.0)
    result = cadgrasp.plan_part(part, grippers[:1], spacing=SPACING)
    point = to_document(result)["point_sets"]["tool_0"]["points"]["point_0"]
    assert set(point["contact_a"]) == {"x", "y", "z"} and set(point["contact_b"]) == {"x", "y", "z"}
    assert point["jaw_width"] in (pytest.approx(50.0, abs=0.05), pytest.approx(60.0, abs=0.05))
    assert {"force_safety_factor", "torque_ratio", "margin_mm", "overlap"} <= set(point["score_parts"])


def test_hits_within_matches_all_hits():
    import trimesh

    from cadgrasp.geometry.raycast import RayCaster

    caster = RayCaster(trimesh.creation.annulus(15, 25, 200))
    rng = np.random.default_rng(3)
    origins = np.column_stack([np.full(500, 40.0), rng.uniform(-30, 30, 500), rng.uniform(-110, 110, 500)])
    ray, distance, tri = caster.all_hits(origins, [-1.0, 0.0, 0.0])
    near = distance < 40.0
    ray_w, distance_w, tri_w = caster.hits_within(origins, [-1.0, 0.0, 0.0], 40.0)
    assert np.array_equal(ray_w, ray[near]) and np.array_equal(tri_w, tri[near])
    assert np.allclose(distance_w, distance[near], atol=1e-3)
    assert len(caster.hits_within(origins, [-1.0, 0.0, 0.0], 40.0, max_hits=1)[0]) == len(np.unique(ray[near]))


@pytest.mark.parametrize("name", ["caxif_as1_lbracket.stp", "occt_cast_arm_m.stp", "soarm_mounting_plate.step",
                                  "caxif_as1_plate.stp"])
def test_real_parts_grasps_are_collision_free(name):
    from conftest import SHARED_CAD

    path = SHARED_CAD / name
    if not path.exists():
        pytest.skip("shared parts absent")
    part = cadgrasp.load_part(path, material="abs")
    assert part.mesh.is_watertight  # the independent check needs inside/outside
    tools = [t for t in load_tools() if isinstance(t, ParallelGripper)]
    result = cadgrasp.plan_part(part, tools)
    assert sum(map(len, result.grasp_sets)) > 0
    for tool, grasps in zip(tools, result.grasp_sets):
        if len(grasps):
            assert_collision_free(part, tool, grasps)


def test_twisting_friction_limits_grasps_far_from_the_centre_of_mass(write_part):
    """A 400 x 40 x 20 bar (ABS) gripped across its 40 mm width: the weight's moment about the closing
    line grows with the distance x of the grasp from the centre. Pads 27 x 27 mm, mu 0.5, 125 N:
    capacity 2 * 0.5 * 125 N * r_mean (0.3826 * 27 mm = 10.33 mm) = 1.291 N*m, over S = 2: 0.646 N*m."""
    from cadgrasp.families.gripper.planner import _twist_capacity_nm

    tool = gripper()
    assert _twist_capacity_nm(tool) == pytest.approx(2 * 0.5 * 125 * 0.38259785 * 27 / 1000, rel=1e-3)
    part, grasps, _ = plan(write_part, shapes.centred_box(400, 40, 20), tool, density=1.05)
    mass_kg = part.mass / 1000
    # Pads touch 20 of their 27 mm across the 20 mm tall faces: the capacity shrinks by 20 / 27.
    limit_lever_mm = 0.646 * (20 / 27) / (mass_kg * (9.80665 + 5.0)) * 1000  # about 99 mm
    assert 60 < limit_lever_mm < 190
    across = np.abs(grasps.extras["jaw_width"] - 40) < 0.05
    assert across.any()
    lever = np.linalg.norm(np.cross(part.centre_of_mass - grasps.positions, grasps.extras["contact_b"]
                                    - grasps.extras["contact_a"]), axis=1) / grasps.extras["jaw_width"]
    assert lever[across].max() <= limit_lever_mm + 1e-6
    assert np.abs(grasps.positions[across, 0]).max() > 0.5 * limit_lever_mm  # not just at the centre
    # The bar's ends are refused by the twist limit: counted as torque, not as pad overlap (every pad
    # here touches 20 / 27 of its length, far above the 0.25 floor).
    assert grasps.rejected["torque"] > 0 and grasps.rejected["pad_overlap"] == 0, grasps.rejected


def test_pads_must_touch_their_minimum_share(write_part):
    """A 200 x 40 x 5 mm bar gripped across its 40 mm width: the pads (27 x 27 mm) press on 5 mm tall
    side faces, so at most 5 / 27 = 0.19 of each touches: refused at the default 0.25, accepted when
    the tool allows 0.1. Across the 5 mm thickness the pads lie on the broad faces and pass."""
    bar = shapes.centred_box(200, 40, 5)
    _, strict, _ = plan(write_part, bar, gripper(), "bar")
    across_width = np.abs(strict.extras["jaw_width"] - 40) < 0.05
    assert not across_width.any() and strict.rejected["pad_overlap"] > 0
    assert np.all(strict.extras["pad_overlap"] >= 0.25)
    _, loose, _ = plan(write_part, bar, gripper(min_pad_overlap=0.1), "bar2")
    across_width = np.abs(loose.extras["jaw_width"] - 40) < 0.05
    assert across_width.any()
    assert np.all(loose.extras["pad_overlap"][across_width] <= 5 / 27 + 0.07)  # 15 x 15 probes


def test_a_part_where_every_pose_fails_the_torque_limit_gets_none_without_a_crash(write_part):
    """A steel ring 120 mm across (10 mm wall, 10 mm tall) and a gripper rated for 1 N*mm: the centre of
    mass lies in the bore, so every pose holds the weight at a lever and fails the rating. The tool gets
    no grasp, each paired sample counted as a torque rejection (the planner once indexed an empty pose
    list here and crashed)."""
    tool = gripper(name="rated", rated_torque_nm=1e-3)
    part, grasps, result = plan(write_part, shapes.tube(60, 50, 10), tool, density=7.85)
    assert len(grasps) == 0
    assert grasps.rejected["torque"] > 0
    assert grasps.rejected["torque"] + grasps.rejected["no_pair"] == len(result.samples)


def test_jaw_width_and_contacts_are_exact_far_from_the_origin(write_part):
    """Embree casts in float32 (a width of 8 mm came out as 7.9999997); widths and contacts are
    recomputed in float64 from the rays to the planes they hit."""
    shape = shapes.translated(shapes.centred_box(8, 60, 40), 123.456, -77.7, 31.3)
    _, grasps, _ = plan(write_part, shape, gripper(max_opening_mm=30))
    width = grasps.extras["jaw_width"]
    across = np.isclose(width, 8.0, atol=1e-3)
    assert across.sum() >= 3
    assert np.abs(width[across] - 8.0).max() < 1e-9
    contact_x = np.concatenate([grasps.extras["contact_a"][across, 0], grasps.extras["contact_b"][across, 0]])
    assert np.abs(np.abs(contact_x - 123.456) - 4.0).max() < 1e-9


def _mean_radius(width: float, length: float, n: int = 800) -> float:
    """Mean distance (mm) of a width x length rectangle's area from its centre (midpoint rule)."""
    y = ((np.arange(n) + 0.5) / n - 0.5) * width
    z = ((np.arange(n) + 0.5) / n - 0.5) * length
    return float(np.hypot(y[:, None], z[None, :]).mean())


@pytest.mark.parametrize("past_edge_mm", [0.0, 10.0, 15.0])
def test_twist_share_is_the_touching_patch_mean_radius(write_part, past_edge_mm):
    # A 20 x 20 mm pad on a 120 x 120 x 8 plate's face at its edge, past_edge_mm of it beyond the edge:
    # the grip spreads over the 20 x (20 - past) patch, which twists about its own centre.
    from cadgrasp.families.gripper import planner as gp
    from cadgrasp.families.planning import PlanContext, PlanOptions
    from cadgrasp.geometry.raycast import RayCaster

    part = cadgrasp.load_part(write_part(shapes.centred_box(120, 120, 8), "plate"))
    tool = gripper(finger_width_mm=20, pad_length_mm=20)
    ctx = PlanContext(part=part, samples=None, caster=RayCaster(part.mesh), options=PlanOptions())
    inward, along = np.array([[0, 0, 1.0]]), np.array([[1.0, 0, 0]])
    contact = np.array([[60.0 - 10.0 + past_edge_mm, -30.0, -4.0]])
    share, twist = gp._pad_overlap(ctx, tool, contact, inward, np.cross(along, inward), along)
    expected = _mean_radius(20.0, 20.0 - past_edge_mm) / _mean_radius(20.0, 20.0)
    # The 15 x 15 probe grid counts the probes on the edge as touching: within one row of probes.
    assert share[0] == pytest.approx(1.0 - past_edge_mm / 20.0, abs=1.0 / 14.0)
    assert twist[0] == pytest.approx(expected, abs=0.03)


def _one_pass_sweep(ctx, tool, mid, x_axis, y_axis, z_axis, width):
    """Every finger and palm column cast for every pose at once: the verdict and clearance the
    staged sweep must reproduce exactly."""
    from cadgrasp.families.gripper import planner as gp

    step_f = max(ctx.options.resolution_mm, gp._FINGER_STEP_MM)
    rows, ys = gp._finger_local(tool, width, step_f)
    xs = np.repeat(rows, len(ys), axis=1)
    palm = gp._palm_local(tool, max(ctx.options.resolution_mm, gp._PALM_STEP_MM))
    floors = (-tool.tip_past_contact_mm, tool.palm_behind_contact_mm)
    lowest = [f - gp._SWEEP_SAFETY_MM - ctx.options.margin_cap_mm - gp._RAY_SLACK_MM for f in floors]
    k = len(mid)
    finger = gp._column_tops(ctx, mid, x_axis, y_axis, z_axis, xs, np.tile(ys, rows.shape[1]), np.full(k, lowest[0]))
    top = gp._column_tops(ctx, mid, x_axis, y_axis, z_axis, palm[:, 0], palm[:, 1], np.full(k, lowest[1]))
    room = np.minimum(floors[0] - finger.max(axis=1), floors[1] - top.max(axis=1)) - gp._SWEEP_SAFETY_MM
    return room > 0, room


@pytest.mark.parametrize("path", ["examples/mounting_plate.step", "caxif_as1_lbracket.stp"])
def test_staged_collision_sweep_matches_casting_every_column(path):
    """The sweep casts a few finger columns beside the contact first and stops a pose at its first
    collision; every pose's verdict, and every free pose's clearance, is that of all columns cast."""
    from pathlib import Path

    from conftest import SHARED_CAD
    from cadgrasp.families.gripper import planner as gp
    from cadgrasp.families.planning import PlanContext, PlanOptions
    from cadgrasp.geometry.raycast import RayCaster
    from cadgrasp.part.sampling import sample_surface

    full = Path(__file__).resolve().parents[1] / path if path.startswith("examples") else SHARED_CAD / path
    if not full.exists():
        pytest.skip("shared parts absent")
    part = cadgrasp.load_part(full, material="abs")
    ctx = PlanContext(part=part, samples=sample_surface(part, spacing=SPACING), caster=RayCaster(part.mesh),
                      options=PlanOptions())
    tool = gripper()
    pairs = gp._contact_pairs(ctx, tool.max_opening_mm)
    sel = gp._graspable_pairs(pairs, tool)
    pair_of, z_axis = gp._approach_poses(pairs["axis"][sel])
    pick = np.random.default_rng(1).choice(len(pair_of), size=min(3000, len(pair_of)), replace=False)
    p, z_axis = sel[pair_of[pick]], z_axis[pick]
    mid, x_axis, width = 0.5 * (pairs["a"][p] + pairs["b"][p]), pairs["axis"][p], pairs["width"][p]
    y_axis = np.cross(z_axis, x_axis)
    free, clearance = gp._collision_free(ctx, tool, mid, x_axis, y_axis, z_axis, width)
    free_ref, clearance_ref = _one_pass_sweep(ctx, tool, mid, x_axis, y_axis, z_axis, width)
    assert 0 < free.sum() < len(free)   # both verdicts occur, so the comparison means something
    np.testing.assert_array_equal(free, free_ref)
    np.testing.assert_array_equal(clearance[free], clearance_ref[free])
