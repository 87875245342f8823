"""Suction arrays (several cups on one frame) on parts whose right answer is known by hand."""
from __future__ import annotations

import json

import numpy as np
import pytest

from cadgrasp import PlanOptions, load_part, plan_part
from cadgrasp.cad import shapes
from cadgrasp.core.physics import lift_load_n
from cadgrasp.families.suction_array import statics
from cadgrasp.families.suction_array.spec import SuctionArray
from cadgrasp.tools import builtin_catalogue, parse_tool

#: The catalogue's S-50 (tools/catalogue/suction_cups.json) as an array's cup.
S50 = next(t for t in builtin_catalogue() if t.name == "Piab piGRIP S-50")
S50_CUP = {k: v for k, v in S50.model_dump().items() if k not in ("name", "type")}
STEEL, ALUMINIUM = 7.85, 2.7
FAST = {"resolution_mm": 2.0, "poses": "none"}


def frame(name="Frame 2x2", cup=None, rows=2, cols=2, pitch=(200.0, 150.0), **fields) -> SuctionArray:
    return parse_tool({"name": name, "type": "suction_array", "cup": cup or S50_CUP,
                       "layout": {"rows": rows, "cols": cols, "pitch_mm": list(pitch)}, **fields})


def planned(path, tools, density, spacing=10.0, **options):
    part = load_part(path, density=density)
    result = plan_part(part, tools, spacing=spacing, options=PlanOptions(**{**FAST, **options}))
    return part, result.grasp_sets


def candidates(path, tools, density, spacing=10.0, **options):
    """Every tool's grasps before clustering (the family's planner alone)."""
    from cadgrasp.families import family
    from cadgrasp.families.planning import PlanContext
    from cadgrasp.geometry.raycast import RayCaster
    from cadgrasp.part.sampling import sample_surface

    part = load_part(path, density=density)
    ctx = PlanContext(part, sample_surface(part, spacing), RayCaster(part.mesh), PlanOptions(**{**FAST, **options}))
    return part, family(tools[0].family).plan(ctx, tools)


def sheet(hole=None):
    """600 x 400 x 2 mm, top face at z = 2, centre of mass over the origin; ``hole`` (x, y, r)."""
    plate = shapes.box(600, 400, 2, -300, -200, 0)
    if hole is not None:
        x, y, r = hole
        plate = shapes.cut(plate, shapes.cylinder(r, 10, (x, y, -1)))
    return plate


def top_side(grasps):
    return np.flatnonzero(grasps.approach[:, 2] > 0.99)


def at_com(grasps, part):
    """The top-side grasps whose frame centre is the sample over the centre of mass (every plane
    face has one: ``part.sampling``)."""
    top = top_side(grasps)
    return top[np.hypot(*(grasps.positions[top, :2] - part.centre_of_mass[:2]).T) < 1e-6]


# --- the tool ----------------------------------------------------------------------------------------

def test_grid_layout_rows_along_x_and_symmetry_period():
    tool = frame(cols=3, rows=2, pitch=(100.0, 60.0))
    np.testing.assert_allclose(tool.offsets_mm, [[-100, -30], [0, -30], [100, -30], [-100, 30], [0, 30], [100, 30]])
    np.testing.assert_allclose(tool.rotations_deg(), np.arange(0, 180, 15))  # a rectangle looks the same turned 180
    square = frame(pitch=(100.0, 100.0), rotation_step_deg=30)
    np.testing.assert_allclose(square.rotations_deg(), [0, 30, 60])
    odd = parse_tool({"name": "L", "type": "suction_array", "cup": S50_CUP,
                      "layout": {"positions_mm": [[0, 0], [100, 0], [0, 80]]}, "rotation_step_deg": 90})
    np.testing.assert_allclose(odd.rotations_deg(), [0, 90, 180, 270])
    # Default outline: the cups' bounding rectangle grown by one radius.
    np.testing.assert_allclose(tool.outline().min(axis=0), [-150, -80])


def test_bad_array_files_name_the_problem():
    with pytest.raises(ValueError, match="overlap"):
        frame(pitch=(40.0, 150.0))
    with pytest.raises(ValueError, match="shared circuit needs every cup"):
        frame(circuit="shared", min_sealed=3)
    with pytest.raises(ValueError, match="either cup"):
        parse_tool({"name": "x", "type": "suction_array", "layout": {"rows": 1, "cols": 2, "pitch_mm": [100, 0]}})
    with pytest.raises(ValueError, match="min_sealed"):
        frame(circuit="valve_per_cup", min_sealed=5)


def test_template_form_gives_the_native_array():
    entry = {"name": "Frame T", "type": "suction_array", "source": "test",
             "specification": {"end_effector": {"type": "circular", "dimensions": {"diameter": 50, "z": 120}},
                               "max_load": {"max_force": 94.2, "max_torque": 1.793, "max_payload": 20},
                               "max_distances": {"max_height_diff": 0.5, "max_stroke": 10},
                               "array": {"rows": 2, "cols": 2, "pitch": [200, 150], "circuit": "valve_per_cup",
                                         "min_sealed": 3}}}
    tool = parse_tool(entry)
    assert tool.stroke_mm == 10 and tool.needed == 3 and tool.max_payload_kg == 20 and tool.body_length_mm == 120
    assert tool.cup.rated_force_n == 94.2 and tool.cup.penetration_mm == 0.5
    entry["specification"]["array"]["pich"] = [1, 2]
    with pytest.raises(ValueError, match=r"specification\.array\.pich: unknown field"):
        parse_tool(entry)


# --- statics -----------------------------------------------------------------------------------------

def test_off_centre_load_is_shared_as_hand_statics_say():
    """A 2 x 2 frame, centre of mass at (50, 20) mm: the pile-group formula p_i = W (1/4 + x_c x_i /
    sum x^2 + y_c y_i / sum y^2), the lips' own rings adding r^2 / 2 to each sum of squares."""
    offsets = np.array([[-100, -75], [100, -75], [-100, 75], [100, 75]], dtype=float)
    radii = np.full(4, 25.0)
    weight = 50.0
    force, moment = statics.lift_wrench(weight, np.array([[50.0, 20.0, -1.0]]), np.array([[[0, 0, -1.0]]]))
    cups = statics.share(force, moment, offsets, radii, np.ones((1, 4), dtype=bool))
    ring = 4 * 25.0 ** 2 / 2
    hand = weight * (0.25 + 50 * offsets[:, 0] / (4 * 100 ** 2 + ring) + 20 * offsets[:, 1] / (4 * 75 ** 2 + ring))
    np.testing.assert_allclose(cups.pull_n[0, 0], hand, rtol=1e-9)
    assert np.argmax(cups.pull_n[0, 0]) == 3  # the cup nearest the centre of mass's side
    np.testing.assert_allclose(cups.pull_n.sum(), weight)
    # Moments balance: the pulls' and the rings' together give the load's moment about the centre.
    tilt = cups.bending_nm[0, 0] * 1000
    assert tilt.max() > 0 and np.allclose(tilt, tilt[0])


def test_one_cup_carries_everything_as_its_peel_torque():
    force, moment = statics.lift_wrench(30.0, np.array([[12.0, -5.0, 0.0]]), np.array([[[0, 0, -1.0]]]))
    cups = statics.share(force, moment, np.zeros((1, 2)), np.array([20.0]), np.ones((1, 1), dtype=bool))
    np.testing.assert_allclose(cups.pull_n[0, 0], [30.0])
    np.testing.assert_allclose(cups.bending_nm[0, 0], [30.0 * 13.0 / 1000])  # m (g + a) x lever


def test_a_cup_the_frame_would_push_carries_nothing():
    """Centre of mass beyond the line of two cups: the far cup would be pushed, so it lets go and the
    near cup takes the pull and the moment alone."""
    offsets = np.array([[-50.0, 0.0], [50.0, 0.0]])
    force, moment = statics.lift_wrench(10.0, np.array([[70.0, 0.0, 0.0]]), np.array([[[0, 0, -1.0]]]))
    cups = statics.share(force, moment, offsets, np.full(2, 10.0), np.ones((1, 2), dtype=bool))
    np.testing.assert_allclose(cups.pull_n[0, 0], [0.0, 10.0])
    np.testing.assert_allclose(cups.bending_nm[0, 0], [0.0, 10.0 * 20.0 / 1000])


# --- planning, known answers --------------------------------------------------------------------------

@pytest.fixture(scope="module")
def steel_sheet(tmp_path_factory):
    return shapes.write_step(sheet(), str(tmp_path_factory.mktemp("sheet") / "sheet.step"))


def test_sheet_one_cup_cannot_hold_a_2x2_of_the_same_cups_can(steel_sheet):
    array = frame(stroke_mm=10, circuit="valve_per_cup", min_sealed=3)
    part, (single, grid) = planned(steel_sheet, [S50, array], STEEL)
    assert part.mass_kg == pytest.approx(3.768, rel=1e-3)
    assert len(single) == 0 and single.rejected["force"] == single.n_samples  # 94.2 N < m (g + a) S = 111.6 N
    assert len(grid) > 0
    best = grid.take([0])
    cups = best.extras["cups"][0]
    assert cups["sealed"].all()
    # All four near the centre of mass, sharing the pull m (g + a) equally.
    np.testing.assert_allclose(best.positions[0, :2], 0.0, atol=1e-6)
    np.testing.assert_allclose(cups["load_n"], lift_load_n(part.mass) / 4, rtol=1e-6)
    assert best.score_parts["force_safety_factor"][0] == pytest.approx(94.2 / (lift_load_n(part.mass) / 4))
    assert best.score_parts["sealed_share"][0] == 1.0


def test_sheet_with_a_hole_under_one_cup(write_part):
    path = write_part(sheet(hole=(100.0, 75.0, 30.0)))
    valve = frame("valve", stroke_mm=10, circuit="valve_per_cup", min_sealed=3, rotation_step_deg=90)
    strict = frame("valve 4", stroke_mm=10, circuit="valve_per_cup", min_sealed=4, rotation_step_deg=90)
    shared = frame("shared", stroke_mm=10, circuit="shared", rotation_step_deg=90)
    part, (v, s4, sh) = candidates(path, [valve, strict, shared], STEEL)
    (k,) = at_com(v, part)
    cups = v.extras["cups"][k]
    # The cup over the hole does not seal; the other three carry the whole pull within their rating.
    over_hole = np.hypot(cups["position"][:, 0] - 100, cups["position"][:, 1] - 75) < 30 + 25
    assert over_hole.sum() == 1 and not cups["sealed"][over_hole].any() and cups["sealed"][~over_hole].all()
    assert cups["load_n"].sum() == pytest.approx(lift_load_n(part.mass))
    assert (cups["load_n"] * 2 <= 94.2).all() and cups["load_n"][over_hole] == 0
    # Needing all four, the frame is refused there, whether the circuit is shared or not.
    assert len(at_com(s4, part)) == 0 and len(at_com(sh, part)) == 0
    assert len(sh) > 0 and all(g["sealed"].all() for g in sh.extras["cups"])


def test_narrow_plate_holds_with_a_one_by_two_subset(write_part):
    """A 100 mm wide plate under a 200 x 150 mm frame of 50 mm cups: no turn puts every cup on it.
    Turned by right angles only (at other turns a diagonal pair may lie along the plate), two cups
    of one row or one column seal, the frame's centre beside the plate."""
    path = write_part(shapes.box(400, 100, 3, -200, -50, 0))
    every = frame("every cup", stroke_mm=10, circuit="valve_per_cup", rotation_step_deg=45)
    two = frame("two cups", stroke_mm=10, circuit="valve_per_cup", min_sealed=2, rotation_step_deg=90)
    _, (all_four, subset) = planned(path, [every, two], ALUMINIUM)
    assert len(all_four) == 0 and all_four.rejected["no_flat_area"] == all_four.n_samples
    assert len(subset) > 0
    offsets = two.offsets_mm
    for cups, position in zip(subset.extras["cups"], subset.positions):
        sealed = np.flatnonzero(cups["sealed"])
        assert len(sealed) == 2
        gap = np.hypot(*(offsets[sealed[0]] - offsets[sealed[1]]))
        assert gap in (150.0, 200.0)  # two neighbours of one row or one column: a 1 x 2 subset
        assert abs(position[1]) > 50  # the frame's centre lies off the plate
        assert (np.abs(cups["position"][sealed, 1]) <= 50 - 25).all()


@pytest.fixture(scope="module")
def panel(tmp_path_factory):
    """A cylinder section, radius 1500 mm (outside), 2 mm thick, axis along y, 160 mm long, crown at
    z = 1500 and 490 mm of arc."""
    tube = shapes.tube(1500.0, 1498.0, 160.0, base=(0.0, -80.0, 0.0), axis=(0.0, 1.0, 0.0))
    section = shapes.cut(tube, shapes.box(4000, 400, 2980, -2000, -200, -1500))
    return shapes.write_step(section, str(tmp_path_factory.mktemp("panel") / "panel.step"))


BELLOWS = {"diameter_mm": 30, "penetration_mm": 2.0, "rated_force_n": 25.0, "rated_torque_nm": 0.3}


def _across(grasps):
    """Grasps whose rows lie across the cylinder's axis (frame x within 20 deg of x), on the outside."""
    from cadgrasp.core.frames import matrices_from_quaternions

    x = matrices_from_quaternions(grasps.quaternions)[:, :, 0]
    return np.flatnonzero((np.abs(x[:, 0]) > np.cos(np.radians(20))) & (grasps.approach[:, 2] > 0.9))


def test_curved_panel_cups_reach_within_the_stroke(panel):
    """Across the curvature the outer cups of a 1 x 3 row (pitch 150 mm) land 150^2 / 3000 = 7.5 mm
    below the middle one: within a 10 mm stroke they seal, on a rigid frame (stroke 0) they hang
    7.5 mm above the surface, more than the lip's 2 mm, and do not."""
    kw = {"cup": BELLOWS, "rows": 1, "cols": 3, "pitch": (150.0, 0.0), "rotation_step_deg": 45}
    sprung = frame("sprung", stroke_mm=10, circuit="shared", **kw)
    rigid = frame("rigid", stroke_mm=0, circuit="shared", **kw)
    loose = frame("rigid valves", stroke_mm=0, circuit="valve_per_cup", min_sealed=1, **kw)
    part, (s, r, lv) = planned(panel, [sprung, rigid, loose], ALUMINIUM, spacing=12.0)
    across = _across(s)
    assert len(across) > 0 and all(s.extras["cups"][k]["sealed"].all() for k in across)
    levels = [s.extras["cups"][k]["position"][:, 2] for k in across]
    assert all(np.ptp(z) > 2.0 for z in levels)  # the plungers took up more than a lip can
    assert len(_across(r)) == 0
    across = _across(lv)
    assert len(across) > 0
    for k in across:
        cups = lv.extras["cups"][k]
        assert cups["sealed"][1] and not cups["sealed"][[0, 2]].any()


# --- the grasp file --------------------------------------------------------------------------------

def test_grasp_file_records_every_cup(steel_sheet):
    import jsonschema

    from cadgrasp.export import load_schema, to_document
    from cadgrasp.planning.pipeline import plan

    array = frame(stroke_mm=10, circuit="valve_per_cup", min_sealed=3)
    result = plan(steel_sheet, [array], spacing=10.0, density=STEEL, options=PlanOptions(resolution_mm=2.0))
    document = json.loads(json.dumps(to_document(result)))
    jsonschema.validate(document, load_schema())
    point = document["point_sets"]["tool_0"]["points"]["point_0"]
    assert len(point["cups"]) == 4 and {"position", "sealed", "load_n"} <= set(point["cups"][0])
    assert point["score_parts"]["margin_mm"] > 0 and "rotation_deg" in point
    # The TCP lies at the frame's centre, pressed in by the cups' lip compression.
    assert point["tcp"]["position"]["z"] == pytest.approx(point["position"]["z"] - 0.5 * np.sign(point["normal"]["z"]))
    assert parse_tool(document["point_sets"]["tool_0"]["tool"]) == array


# --- simulation --------------------------------------------------------------------------------------

def _trial(part, tool, position, quaternion):
    """One simulated lift of ``tool`` at a grasp pose (the part's own convex hull for collisions:
    the vacuum trials touch nothing else)."""
    pytest.importorskip("pybullet")
    from cadgrasp.core.frames import matrices_from_quaternions
    from cadgrasp.families import family
    from cadgrasp.geometry.raycast import RayCaster
    from cadgrasp.sim.world import M_PER_MM, PartWorld

    frame_axes = matrices_from_quaternions(np.asarray(quaternion)[None])[0]
    simulation = family(tool.family).simulation(tool)
    with PartWorld(part, hulls=[np.asarray(part.mesh.vertices) * M_PER_MM]) as world:
        (trial,) = simulation.run_trials(world, RayCaster(part.mesh), np.asarray(position)[None],
                                         frame_axes[None, :, 2], frame_axes[None, :, 0])
    return trial


def test_simulation_agrees_with_the_planner_on_the_sheets(write_part):
    pytest.importorskip("pybullet")
    # The 2 x 2 frame's best grasp on the sheet lifts; the frame of S-15 cups the planner refuses
    # (4 x 8.5 N < m g) drops.
    path = write_part(sheet())
    array = frame(stroke_mm=10, circuit="valve_per_cup", min_sealed=3)
    weak = frame("S-15 frame", cup={"diameter_mm": 15, "penetration_mm": 0.5, "rated_force_n": 8.5,
                                    "rated_torque_nm": 0.0637})
    part, (grid, too_weak) = planned(path, [array, weak], STEEL)
    assert len(too_weak) == 0
    assert _trial(part, array, grid.positions[0], grid.quaternions[0]).code == "success"
    assert _trial(part, weak, grid.positions[0], grid.quaternions[0]).code == "insufficient_vacuum"
    # Off in a corner the planner finds no grasp for a frame of S-25 cups; lifted there, a cup lets go.
    light = frame("S-25 frame", cup={"diameter_mm": 25, "penetration_mm": 0.5, "rated_force_n": 23.5,
                                     "rated_torque_nm": 0.235})
    _, (corner,) = candidates(path, [light], STEEL)
    assert not (np.abs(corner.positions[:, 0]) > 150).any()
    trial = _trial(part, light, [-180.0, -100.0, 2.0], [0.0, 0.0, 0.0, 1.0])
    assert trial.code in ("torque_exceeded_lift", "lost_during_lift") and trial.detail["first_cup"] is not None


def test_a_light_thin_plate_lifts_with_each_cup_carrying_its_share(write_part):
    pytest.importorskip("pybullet")
    from cadgrasp.core.physics import G

    # 264 x 254 x 1.6 mm of ABS (113 g): the cups at +-100, +-75 mm stiffen the plate's tipping
    # about its long axis more than its lift, so the springs' stable step is set by that rotation;
    # sized by the lift alone, the trial oscillates and a cup reports tens of newtons.
    path = write_part(shapes.box(264, 254, 1.6, -132, -127, 0))
    array = frame(stroke_mm=10)
    part, (grid,) = planned(path, [array], 1.05)
    top = top_side(grid)
    trial = _trial(part, array, grid.positions[top[0]], grid.quaternions[top[0]])
    assert trial.code == "success"
    share = part.mass * 1e-3 * G / 4  # four cups about the centre of mass: a quarter each
    assert share * 0.5 < trial.detail["pull_n"] < share * 2.0


def test_simulation_agrees_on_the_hole_and_the_stroke(write_part, panel):
    pytest.importorskip("pybullet")
    path = write_part(sheet(hole=(100.0, 75.0, 30.0)))
    valve = frame("valve", stroke_mm=10, circuit="valve_per_cup", min_sealed=3, rotation_step_deg=90)
    shared = frame("shared", stroke_mm=10, circuit="shared", rotation_step_deg=90)
    part, (v,) = candidates(path, [valve], STEEL)
    (k,) = at_com(v, part)
    held = _trial(part, valve, v.positions[k], v.quaternions[k])
    assert held.code == "success" and held.detail["sealed_cups"] == 3
    assert _trial(part, shared, v.positions[k], v.quaternions[k]).code == "insufficient_vacuum"
    kw = {"cup": BELLOWS, "rows": 1, "cols": 3, "pitch": (150.0, 0.0), "rotation_step_deg": 45}
    sprung = frame("sprung", stroke_mm=10, circuit="shared", **kw)
    rigid = frame("rigid", stroke_mm=0, circuit="shared", **kw)
    curved, (s,) = planned(panel, [sprung], ALUMINIUM, spacing=12.0)
    k = _across(s)[0]
    assert _trial(curved, sprung, s.positions[k], s.quaternions[k]).code == "success"
    refused = _trial(curved, rigid, s.positions[k], s.quaternions[k])
    assert refused.code == "insufficient_vacuum" and refused.detail["seal"].count("out of stroke") == 2


# --- drawing and selection ----------------------------------------------------------------------------

def test_png_and_page_draw_the_frame_and_every_cup(steel_sheet, tmp_path):
    from cadgrasp.export import to_document
    from cadgrasp.export.views import tool_grasps
    from cadgrasp.planning.pipeline import plan
    from cadgrasp.viewer.render import grasp_marker

    narrow = shapes.write_step(shapes.box(400, 100, 3, -200, -50, 0), str(tmp_path / "narrow.step"))
    two = frame(stroke_mm=10, circuit="valve_per_cup", min_sealed=2, rotation_step_deg=90)
    result = plan(narrow, [two], spacing=10.0, density=ALUMINIUM, options=PlanOptions(**FAST))
    (drawn,) = tool_grasps(json.loads(json.dumps(to_document(result))))
    assert drawn.caption == "suction array 2 x 2, cups \u00d850 mm"
    some = next(g for g in drawn.grasps if not all(c["sealed"] for c in g.raw["cups"]))
    marker = grasp_marker(drawn, some, arrow_mm=20.0)
    assert len(marker.outlines) == 5                       # the frame and four cups
    assert len(marker.pads) == sum(c["sealed"] for c in some.raw["cups"])  # sealed cups drawn solid
    for outline, cup in zip(marker.outlines[1:], some.raw["cups"]):
        centre = np.array([cup["position"][k] for k in "xyz"])
        np.testing.assert_allclose(np.linalg.norm(outline - centre, axis=1), 25.0, atol=1e-9)


def test_selection_compares_the_frame_with_single_cups(steel_sheet):
    from cadgrasp.planning.pipeline import plan
    from cadgrasp.planning.selection import select_tools

    array = frame(stroke_mm=10, circuit="valve_per_cup", min_sealed=3)
    result = plan(steel_sheet, [S50, array], spacing=10.0, density=STEEL, options=PlanOptions(resolution_mm=2.0))
    selection = select_tools(result)
    assert selection["recommended"] == "Frame 2x2"
    single = next(row for row in selection["tools"] if row["tool"] == S50.name)
    assert single["verdict"] == "rejected" and single["reason"].startswith("force: holds 94.2 N, needs 111.")
    # As the sheet lies flat on a table its top face is reached from above: the frame picks it there.
    assert result.poses and any(len(entry.order[1]) for entry in result.poses)


def test_holding_as_it_lies_checks_every_cup_as_a_lip():
    """A 2 x 2 frame of 94.2 N cups with the centre of mass at its centre, in the lips' plane. Hung
    from it (gravity along -z) each cup pulls W / 4; on a vertical face (gravity across the axis)
    each carries W / 4 of shear, which its friction mu F holds while S W / 4 <= 0.5 x 94.2 N."""
    from types import SimpleNamespace

    from cadgrasp.core import statics as lips
    from cadgrasp.core.grasps import GraspSet
    from cadgrasp.families.suction_array.planner import CUP_RECORD

    array = frame(stroke_mm=10, circuit="valve_per_cup", min_sealed=3)
    cups = np.zeros((1, 4), dtype=CUP_RECORD)
    cups["sealed"] = True
    grasps = GraspSet(tool=array, positions=np.zeros((1, 3)), approach=np.array([[0, 0, 1.0]]),
                      quaternions=np.array([[0, 0, 0, 1.0]]), torque_nm=np.zeros(1), score=np.ones(1),
                      face=np.zeros(1, dtype=np.int64), extras={"cups": cups})
    options = PlanOptions()
    limit = 4 * 0.5 * 94.2 / options.safety_factor / (9.80665 + options.acceleration)  # kg, by friction
    for mass_kg, holds in ((0.95 * limit, True), (1.05 * limit, False)):
        part = SimpleNamespace(mass=mass_kg * 1000, centre_of_mass=np.zeros(3))
        verdict = statics.frame_holding(part, grasps, np.array([[0, 0, -1.0], [-1.0, 0, 0]]), options)
        assert verdict.ok[0, 0]  # hanging: 4 x 94.2 N hold far more than S m (g + a)
        assert verdict.ok[0, 1] == holds
        if not holds:
            assert verdict.limit[0, 1] == lips.SHEAR
            assert verdict.need[0, 1] == pytest.approx(options.safety_factor * mass_kg * (9.80665 + 5.0) / 4)


# --- robustness (planning.robust: the share of perturbed placements that still pass) -----------------

def _sheet_context(path, density, **options):
    from cadgrasp.families.planning import PlanContext
    from cadgrasp.geometry.raycast import RayCaster
    from cadgrasp.part.sampling import sample_surface

    part = load_part(path, density=density)
    return PlanContext(part, sample_surface(part, 50.0), RayCaster(part.mesh), PlanOptions(**options))


def _cup_heights_on_a_plane(grasps, noise):
    """(K, M, n) mm: each cup's surface along the perturbed axis from the perturbed frame's plane,
    for grasps on one plane face through their positions (normal: their approach), in closed form."""
    from cadgrasp.planning import robust

    positions, axes, x_axes = robust.perturbed_poses(grasps, noise)
    normal = grasps.approach[:, None, :]
    y_axes = np.cross(axes, x_axes)
    offsets = grasps.tool.offsets_mm
    # A cup centre o_x x' + o_y y' from the frame's centre (on the plane) meets the plane going down
    # the axis z' after (o_x x'.n + o_y y'.n) / z'.n.
    rise = (offsets[:, 0] * np.einsum("kmi,kmi->km", x_axes, normal)[..., None]
            + offsets[:, 1] * np.einsum("kmi,kmi->km", y_axes, normal)[..., None])
    return -rise / np.einsum("kmi,kmi->km", axes, normal)[..., None]


def test_robustness_on_a_large_sheet_follows_the_plungers(steel_sheet):
    """At the centre of mass of the 600 x 400 sheet nothing but the tilt matters: a frame tilted t
    sets its cups at heights the plungers must take up. With a stroke longer than any tilt of 3 deg
    needs across the 250 mm diagonal (13.1 mm) every perturbed placement holds; with 10 mm, shared,
    a placement holds exactly when every cup hangs at most 3/4 of d_p (the lip then tests with a
    quarter of d_p left) below the frame's rest (the highest cup's surface less the stroke)."""
    from cadgrasp.planning import robust

    long, short = (frame(f"shared {s}", stroke_mm=s, circuit="shared", rotation_step_deg=90) for s in (15, 10))
    part, (roomy, tight) = planned(steel_sheet, [long, short], STEEL)
    centre = at_com(roomy, part)
    assert len(centre) and np.all(roomy.score_parts["robustness"][centre] == 1.0)
    centre = at_com(tight, part)
    assert len(centre)

    def share(draws, seed):
        heights = _cup_heights_on_a_plane(tight.take(centre), robust.placement_noise(draws, 2.0, 3.0, seed))
        hang = heights.max(axis=2, keepdims=True) - short.stroke_mm - heights
        return np.all(hang <= 0.75 * short.cup.penetration_mm + 1e-6, axis=2).mean(axis=1)

    # The first 32 draws, and where they leave 0.9 undecided, 128 more (``robust.refined_robustness``).
    expected = share(32, robust.SEED)
    assert 0.5 < expected.max() < 1.0                      # the draws do tilt some placements too far
    open_ = robust.undecided(np.rint(expected * 32), 32, 0.9)
    expected[open_] = (32 * expected[open_] + 128 * share(128, robust.REFINE_SEED)[open_]) / 160
    np.testing.assert_allclose(tight.score_parts["robustness"][centre], expected)


def test_robustness_of_a_frame_a_millimetre_from_the_edge(steel_sheet):
    """The 2 x 2 frame's grasp at the centre of mass moved along +x until its two +x cups' lips end
    1 mm short of the sheet's edge (x = 300 mm): a perturbed placement holds (shared circuit) while
    those lips stay on the sheet, i.e. while the frame slides less than about 1 mm toward the edge
    (the tilt moves the landing a few tenths of a millimetre more); the planner's own grasp in the
    middle holds under every one, tested with rays too (margin 0: no slide is within it). The sheet
    is light (96 g), so that the loads pass wherever the frame sits and the edge alone decides."""
    from cadgrasp.core.frames import matrices_from_quaternions
    from cadgrasp.planning import robust

    tool = frame("shared", stroke_mm=15, circuit="shared", rotation_step_deg=90)
    part, (grasps,) = planned(steel_sheet, [tool], 0.2)
    middle = grasps.take([next(i for i in at_com(grasps, part) if grasps.extras["rotation_deg"][i] == 0.0)])
    ctx = _sheet_context(steel_sheet, 0.2)
    noise = robust.placement_noise(32, 2.0, 3.0)
    middle.score_parts["margin_mm"] = np.zeros(1)
    assert robust.robustness(ctx, middle, noise)[0] == 1.0
    edge = middle.take([0])
    shift = np.array([300.0 - 1.0 - 25.0 - edge.extras["cups"]["position"][0, :, 0].max(), 0.0, 0.0])
    edge.positions = edge.positions + shift
    edge.extras["cups"] = edge.extras["cups"].copy()
    edge.extras["cups"]["position"] += shift
    edge.score_parts["margin_mm"] = np.array([1.0 - 0.5])
    share = robust.robustness(ctx, edge, noise)[0]
    rotation = matrices_from_quaternions(edge.quaternions)[0]
    toward = noise.offsets @ rotation[0, :2]                 # the slide along the part's +x, mm
    assert np.mean(toward < 0.5) <= share <= np.mean(toward < 1.5) and share < 1.0


def test_fragile_frames_are_not_reachable(steel_sheet):
    """Reachability holds arrays to ``min_robustness`` as it holds every family: the 9 mm shared
    frame (some tilts leave a cup hanging) is reachable on the sheet lying flat only once the rule is
    relaxed below its robustness; the fragile grasps are counted under ``robustness``."""
    from cadgrasp.planning import reach

    tool = frame("shared", stroke_mm=9, circuit="shared", rotation_step_deg=90)
    reachable = {}
    for least in (0.9, 0.5):
        _, (grasps,) = planned(steel_sheet, [tool], STEEL, poses="none", min_robustness=least)
        poses = reach.reach(load_part(steel_sheet, density=STEEL), [grasps], PlanOptions(min_robustness=least))
        reachable[least] = sum(len(entry.order[0]) for entry in poses)
        robustness = grasps.score_parts["robustness"]
        if least == 0.9:
            assert robustness.max() < 0.9
            assert all(np.all(entry.why[0][robustness < 0.9] != reach.REACHABLE) for entry in poses)
            assert any(np.any(entry.why[0] == reach.FRAGILE) for entry in poses)
    assert reachable[0.9] == 0 < reachable[0.5]


def test_perturbed_frame_clearance_is_the_exact_re_test(steel_sheet, write_part):
    """A rib 100 mm tall standing 1 mm beyond the frame's outline (x = 151..161 mm) at the sheet's
    centre: a slide or tilt toward it puts the frame's body over the rib. The bound that settles
    most placements without rays gives the exact re-test's answer on every one, and some of them
    fail."""
    from cadgrasp.families.suction_array import clearance, perturbed
    from cadgrasp.families.suction_array.placements import Placements
    from cadgrasp.planning import robust

    tool = frame("shared", stroke_mm=15, circuit="shared", rotation_step_deg=90)
    part, (grasps,) = planned(steel_sheet, [tool], 0.2)
    middle = grasps.take([next(i for i in at_com(grasps, part) if grasps.extras["rotation_deg"][i] == 0.0)])
    assert tool.outline()[:, 0].max() == 150.0 and abs(middle.extras["cups"]["position"][0, :, 0]).max() == 100.0
    ribbed = write_part(shapes.fuse(sheet(), shapes.box(10, 100, 100, 151, -50, 2)), "ribbed")
    ctx = _sheet_context(ribbed, 0.2)
    positions, axes, x_axes = robust.perturbed_poses(middle, robust.placement_noise(64, 2.0, 3.0))
    placed = Placements(sample=np.zeros(64, dtype=np.int64), origin=positions[0], x=x_axes[0], z=axes[0],
                        turn_deg=np.zeros(64), heights=np.zeros((64, 4)))
    level = np.zeros(64)
    fast = perturbed._frame_clears(ctx, middle, placed, level)
    exact = clearance.frame_clears(ctx, tool, positions[0], x_axes[0], axes[0])
    np.testing.assert_array_equal(fast, exact)
    assert 0 < exact.sum() < 64
    assert clearance.verify(ctx, middle)[0]  # the planned grasp itself clears the rib


def test_tools_lists_a_frame_in_one_row_like_the_other_families(capsys, monkeypatch):
    """``cadgrasp tools`` at 80 columns: the frame's layout in words and its cup's parameters in
    parentheses, as a cup's own row lists them; no nested dicts, no free text; several kinds of
    cup name the positions they sit at."""
    from cadgrasp.cli.main import main

    tool = next(t for t in builtin_catalogue() if t.name == "Frame 2x2 S-50")
    cup = next(t for t in builtin_catalogue() if t.name == "Piab piGRIP S-50")
    listing = tool.listing()
    assert listing["layout"] == "2 x 2, pitch 200 x 150 mm"
    assert listing["cup"].startswith("(diameter_mm 50.0, penetration_mm 0.5, rated_force_n 94.2,")
    assert listing["stroke_mm"] == 10.0 and listing["min_sealed"] == 3 and "source" not in listing
    assert "max_payload_kg" not in tool.cup.listing() and "max_payload_kg" in cup.listing()
    mixed = parse_tool({"name": "L", "type": "suction_array", "layout": {"positions_mm": [[0, 0], [100, 0], [0, 80]]},
                        "cups": [S50_CUP, {**S50_CUP, "diameter_mm": 30}, S50_CUP]})
    assert mixed.listing()["layout"] == "(0, 0), (100, 0), (0, 80) mm"
    kinds = mixed.listing()["cups"].split("; ")
    assert kinds[0].startswith("0, 2: (diameter_mm 50.0") and kinds[1].startswith("1: (diameter_mm 30.0")
    monkeypatch.setenv("COLUMNS", "80")
    assert main(["tools"]) == 0
    text = capsys.readouterr().out
    assert "{" not in text and "'" not in text and max(len(line) for line in text.splitlines()) <= 80
    rows = [line for line in text.splitlines() if "Frame 2x2 S-50" in line]
    assert rows and "layout 2 x 2, pitch 200 x 150 mm, cup" in rows[0]
