"""cadgrasp pick: the planned grasps of a 100 x 60 x 40 box in bins, beside walls and neighbours, with
answers worked out by hand from the tools' geometry (docs/pick.md)."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from cadgrasp.cad import shapes
from cadgrasp.cell import api, picking
from cadgrasp.cell.scene import read_scene
from cadgrasp.core.frames import matrices_from_quaternions
from conftest import real_parts, run_cli

CUP = {"name": "cup 35", "type": "suction", "diameter_mm": 35, "penetration_mm": 0.5, "rated_force_n": 46.1,
       "rated_torque_nm": 0.603, "max_payload_kg": 4.7, "vacuum_kpa": 48}
GRIPPER = {"name": "gripper 85", "type": "gripper", "min_opening_mm": 0, "max_opening_mm": 85,
           "finger_width_mm": 22, "finger_depth_mm": 40, "finger_thickness_mm": 8, "pad_length_mm": 22,
           "grip_force_n": 235, "friction_coefficient": 0.5, "max_payload_kg": 5.0}
BOX = (100.0, 60.0, 40.0)
WALL, FLOOR = 10.0, 10.0
#: The bin's inside, and where the box's centre is when it lies on the bin's floor.
INNER = (400.0, 300.0)
LYING_Z = FLOOR + BOX[2] / 2
#: Grasps this close (mm) to a rule's hand-worked threshold are not counted: the bounds are exact
#: to within the engine's tolerance, not to the last digit.
SLACK = 0.6
IDENTITY = {"position": [0, 0, 0], "quaternion": [0, 0, 0, 1]}
#: The geometry tests keep every grasp whatever its robustness to placement error (the plan's rule,
#: tested with the resting poses below): they test the cell's rules alone.
GEOMETRY = {"min_robustness": 0.0}


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """The box planned (no clustering) with a 35 mm cup and a parallel gripper, in ABS (light enough that every grasp holds it lying flat); and
    with the cup alone, clustered (a small file for the command's tests)."""
    folder = tmp_path_factory.mktemp("pick")
    part = shapes.write_step(shapes.centred_box(*BOX), os.fspath(folder / "box.step"))
    tools = folder / "tools.json"
    tools.write_text(json.dumps([CUP, GRIPPER]))
    out = folder / "box_grasps.json"
    result = run_cli("plan", part, "--tools", tools, "--material", "abs", "--no-cluster", "--spacing", "4",
                     "-o", out, "--quiet")
    assert result.returncode == 0, result.stderr
    small = folder / "box_cup_grasps.json"
    tools.write_text(json.dumps([CUP]))
    result = run_cli("plan", part, "--tools", tools, "--material", "abs", "-o", small, "--quiet")
    assert result.returncode == 0, result.stderr
    return {"folder": folder, "grasps": os.fspath(out), "part": part, "file": api.load_grasps(os.fspath(out)),
            "small": os.fspath(small)}


def same_as_resting_poses(grasp_file: str, part: str, tmp_path) -> tuple[int, int]:
    """Picks in an empty cell (the support plane only, 1 mm clearance as the plan's reachability
    keeps from it) with the part lying in each of its resting poses; returns how many poses the
    check saw and how many grasps the load rule refused in them. Each pose's picks must be what
    the grasp file lists as reachable in it: the same tilt, load (in that pose) and support rules."""
    scene = read_scene(write_scene(tmp_path, "empty_cell"))
    grasps = api.load_grasps(grasp_file, part)
    document = json.loads(open(grasp_file, encoding="utf-8").read())
    load = 0
    for pose in document["poses"]:
        answer = api.pick(grasps, scene, str(pose["id"]), at="0,0,0,0", clearance_mm=1.0)
        picked = {f"{p.set.key}.{p.set.points[p.index]}" for p in answer.picks}
        assert picked == {f"{k}.{point}" for k, points in pose["reachable"].items() for point in points}
        load += answer.refused["load"]
    return len(document["poses"]), load


def write_scene(folder, name: str, obstacles=(), parts=(), base=IDENTITY) -> str:
    path = folder / f"{name}.json"
    path.write_text(json.dumps({"base": base, "obstacles": list(obstacles), "parts": list(parts)}))
    return os.fspath(path)


def bin_obstacle(height=100.0):
    return {"type": "bin", "name": "bin", "inner_mm": list(INNER), "wall_mm": WALL, "floor_mm": FLOOR,
            "height_mm": height, "pose": IDENTITY}


def pose_at(x, y, z=LYING_Z) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, 3] = (x, y, z)
    return pose


def grasp_table(file, pose: np.ndarray):
    """Every candidate's tool name, scene point, approach and closing axis in ``pose``."""
    cands = picking.candidates(file, pose, picking.PickOptions())
    names = [cands.sets[t].name for t in cands.tool]
    keys = [f"{cands.sets[t].key}.{cands.sets[t].points[i]}" for t, i in zip(cands.tool, cands.index)]
    return cands, np.array(names), np.array(keys)


def picked_keys(answer) -> set:
    return {f"{p.set.key}.{p.set.points[p.index]}" for p in answer.picks}


def test_middle_of_the_bin_every_top_face_cup_grasp_survives(planned, tmp_path):
    scene = read_scene(write_scene(tmp_path, "middle", [bin_obstacle()]))
    pose = pose_at(0, 0)
    answer = picking.pick(planned["file"], scene, pose, picking.PickOptions(tools=("cup 35",), **GEOMETRY))
    cands, names, keys = grasp_table(planned["file"], pose)
    top = keys[(names == "cup 35") & (cands.approach[:, 2] > 1 - 1e-9)]
    assert len(top) > 20 and set(top) <= picked_keys(answer)
    assert answer.refused["clearance"] == answer.refused["retreat"] == 0
    assert len(answer.picks) + sum(answer.refused.values()) == answer.considered


def test_in_a_corner_the_cup_refusals_match_the_walls(planned, tmp_path):
    """Pushed into the bin's -x, -y corner (about 1 mm off each wall): a top-face cup grasp is
    refused exactly when its cup (radius 17.5 mm, its body rising past the 100 mm walls) comes within
    the clearance (8 mm here: cups fit the face only 18 mm from its edges) of either wall's inside
    face; no other grasp passes the tilt."""
    scene = read_scene(write_scene(tmp_path, "corner", [bin_obstacle()]))
    clearance, radius = 8.0, CUP["diameter_mm"] / 2
    for gap in np.arange(1.0, 1.9, 0.1):  # the first placement with no grasp at the threshold itself
        pose = pose_at(-INNER[0] / 2 + BOX[0] / 2 + gap, -INNER[1] / 2 + BOX[1] / 2 + gap)
        cands, names, keys = grasp_table(planned["file"], pose)
        top = (names == "cup 35") & (cands.approach[:, 2] > 1 - 1e-9)
        to_wall = np.minimum(cands.origin[:, 0] + INNER[0] / 2, cands.origin[:, 1] + INNER[1] / 2) - radius
        if not (top & (np.abs(to_wall - clearance) <= SLACK)).any():
            break
    else:
        pytest.fail("every placement puts a grasp at the threshold")
    refused = set(keys[top & (to_wall < clearance)])
    kept = set(keys[top & (to_wall >= clearance)])
    assert len(refused) >= 5 and len(kept) >= 5
    answer = picking.pick(planned["file"], scene, pose, picking.PickOptions(tools=("cup 35",), clearance_mm=clearance, **GEOMETRY))
    assert picked_keys(answer) == kept
    assert answer.refused == {"tilt": int((names == "cup 35").sum() - top.sum()), "load": 0, "robustness": 0,
                              "clearance": len(refused), "retreat": 0}


def _gripper_up(cands, names):
    """The gripper's grasps from straight above, with their closing axes in the scene."""
    up = (names == "gripper 85") & (cands.approach[:, 2] > 1 - 1e-9)
    closing = cands.rotation[:, :, 0]
    return up, np.abs(closing[:, 0]) > 1 - 1e-9, np.abs(closing[:, 1]) > 1 - 1e-9


def _fingertips_clear_floor(planned_file, cands, rows, margin):
    """Rows whose fingers (at the pre-grasp opening) stay ``margin`` above the bin's floor."""
    prisms, owner = picking.tool_prisms(cands, rows, np.zeros(len(rows)))
    centre, half = prisms.boxes()
    corners = centre[:, None, :] + half[:, None, :] * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                                                                   for sz in (-1, 1)])[None]
    low = np.full(len(rows), np.inf)
    scene = np.einsum("nij,nkj->nki", prisms.rotation, corners) + prisms.origin[:, None, :]
    np.minimum.at(low, np.searchsorted(rows, owner), scene[:, :, 2].min(axis=1))
    return rows[low >= FLOOR + margin]


def test_gripper_fingers_through_a_wall_are_refused_the_free_side_kept(planned, tmp_path):
    """From above, the gripper closes across the box's 60 mm width (y). With the box 1 mm off the
    bin's +y wall, the +y finger (8 mm thick, 5 mm out at the pre-grasp opening) would go through the
    wall: every such grasp is refused. With the box 1 mm off the +x wall instead, a grasp keeps its
    fingers and palm (22 mm wide along x) clear of the wall when their edge stays the clearance
    inside it: those toward the free side are kept, those at the wall refused."""
    scene = read_scene(write_scene(tmp_path, "wall", [bin_obstacle()]))
    options = picking.PickOptions(tools=("gripper 85",), **GEOMETRY)
    pose = pose_at(0, INNER[1] / 2 - BOX[1] / 2 - 1.0)
    cands, names, keys = grasp_table(planned["file"], pose)
    up, _, along_y = _gripper_up(cands, names)
    rows = _fingertips_clear_floor(planned["file"], cands, np.flatnonzero(up & along_y), 2.0 + SLACK)
    assert len(rows) >= 5
    assert not set(keys[rows]) & picked_keys(picking.pick(planned["file"], scene, pose, options))

    wall_x = INNER[0] / 2
    pose = pose_at(wall_x - BOX[0] / 2 - 1.0, 0)
    cands, names, keys = grasp_table(planned["file"], pose)
    up, _, along_y = _gripper_up(cands, names)
    rows = _fingertips_clear_floor(planned["file"], cands, np.flatnonzero(up & along_y), 2.0 + SLACK)
    room = wall_x - (cands.origin[rows, 0] + GRIPPER["finger_width_mm"] / 2)
    free, near = keys[rows][room > 2.0 + SLACK], keys[rows][room < 2.0 - SLACK]
    assert len(free) >= 5 and len(near) >= 1
    picked = picked_keys(picking.pick(planned["file"], scene, pose, options))
    assert not set(near) & picked and set(free) <= picked


def test_a_neighbour_against_the_box_refuses_grippers_closing_across_it(planned, tmp_path):
    """A 60 x 60 x 40 box lies against the middle of the box's +y face: a gripper closing along y
    whose +y finger (22 mm wide along x) would land inside it is refused; one closing beside it
    (the finger's edge the clearance and the mesh's sample cover clear of the neighbour's 30 mm
    half length) is kept. Moved 40 mm off (farther than a finger's 13 mm and the clearance), every
    such grasp is kept."""
    neighbour = shapes.write_step(shapes.centred_box(60, 60, 40), os.fspath(tmp_path / "neighbour.step"))
    pose = pose_at(0, 0)
    cands, names, keys = grasp_table(planned["file"], pose)
    up, _, along_y = _gripper_up(cands, names)
    rows = _fingertips_clear_floor(planned["file"], cands, np.flatnonzero(up & along_y), 2.0 + SLACK)
    options = picking.PickOptions(tools=("gripper 85",), **GEOMETRY)
    for gap in (0.0, 40.0):
        part = {"name": "neighbour", "file": os.path.basename(neighbour),
                "pose": {"position": [0, BOX[1] / 2 + 30 + gap, LYING_Z], "quaternion": [0, 0, 0, 1]}}
        scene = read_scene(write_scene(tmp_path, f"neighbour_{gap:g}", [bin_obstacle()], [part]))
        picked = picked_keys(picking.pick(planned["file"], scene, pose, options))
        if gap:
            assert set(keys[rows]) <= picked
            continue
        beside = np.abs(cands.origin[rows, 0]) - GRIPPER["finger_width_mm"] / 2 - 30.0
        across = keys[rows][beside < 2.0 - SLACK]
        clear = keys[rows][beside > 2.0 + 2 * scene.meshes[0].tree.cover_mm + SLACK]
        assert len(across) >= 5 and len(clear) >= 1
        assert not set(across) & picked and set(clear) <= picked


def test_a_tilted_retreat_that_sweeps_the_part_through_a_wall_is_refused(planned, tmp_path):
    """In a tray with 30 mm walls, the box 8 mm off the +x wall: a gripper grasp tilted 30 deg
    toward +x backs out 50 mm along its approach, moving the part 25 mm toward the wall while its
    lower edge rises only 43 mm: the edge enters the wall (after 8 mm, at 24 mm height). Backing
    out straight up, or from straight above, the part clears it."""
    scene = read_scene(write_scene(tmp_path, "tray", [bin_obstacle(height=30.0)]))
    pose = pose_at(INNER[0] / 2 - BOX[0] / 2 - 8.0, 0)
    cands, names, keys = grasp_table(planned["file"], pose)
    gripper = names == "gripper 85"
    tilted = np.flatnonzero(gripper & (np.abs(cands.approach[:, 0] - 0.5) < 1e-6)
                            & (np.abs(cands.approach[:, 2] - np.sqrt(0.75)) < 1e-6))
    # Of those, the grasps whose tool itself (at the grasp and on its way in) clears everything.
    prisms, owner = picking.tool_prisms(cands, tilted, np.full(len(tilted), 50.0))
    gaps = picking.tool_gaps(scene, prisms, np.searchsorted(tilted, owner), len(tilted), 2.0)
    free = set(keys[tilted[gaps >= 2.0 + SLACK]])
    assert len(free) >= 2
    answer = picking.pick(planned["file"], scene, pose, picking.PickOptions(tools=("gripper 85",), **GEOMETRY))
    assert not free & picked_keys(answer) and answer.refused["retreat"] >= len(free)
    up = picking.pick(planned["file"], scene, pose, picking.PickOptions(tools=("gripper 85",), retreat="up", **GEOMETRY))
    assert free <= picked_keys(up)


def test_in_an_empty_cell_the_picks_are_the_plans_reachable_grasps(tmp_path):
    """The example plate in aluminium with the catalogue's cups: in one of its poses a cup holds it
    pulled along its axis but not lying that way up (the load rule refuses it there)."""
    example = Path(__file__).resolve().parents[1] / "examples" / "mounting_plate.step"
    cups = Path(__file__).resolve().parents[1] / "src" / "cadgrasp" / "tools" / "catalogue" / "suction_cups.json"
    out = tmp_path / "plate_grasps.json"
    result = run_cli("plan", example, "--tools", cups, "--material", "aluminium", "-o", out, "--quiet")
    assert result.returncode == 0, result.stderr
    poses, load = same_as_resting_poses(os.fspath(out), os.fspath(example), tmp_path)
    assert poses >= 3 and load >= 1


@pytest.mark.slow
@pytest.mark.skipif(not real_parts(), reason="../shared/cad is absent")
def test_real_parts_in_an_empty_cell_pick_their_reachable_grasps(tmp_path):
    """The first two real parts that plan (an assembly is refused by plan with exit 2)."""
    checked = 0
    for part in real_parts():
        out = tmp_path / f"{part.stem}_grasps.json"
        result = run_cli("plan", part, "--material", "aluminium", "-o", out, "--quiet", timeout=900)
        if result.returncode == 2:
            continue
        assert result.returncode == 0, result.stderr
        checked += same_as_resting_poses(os.fspath(out), os.fspath(part), tmp_path)[0] > 0
        if checked == 2:
            break
    assert checked == 2


def test_targets_in_a_base_frame_turned_and_shifted_are_the_scene_targets_moved(planned, tmp_path):
    turned = {"position": [250.0, -600.0, 40.0], "quaternion": [0, 0, np.sqrt(0.5), np.sqrt(0.5)]}
    in_scene = read_scene(write_scene(tmp_path, "scene_frame", [bin_obstacle()]))
    in_base = read_scene(write_scene(tmp_path, "base_frame", [bin_obstacle()], base=turned))
    pose = pose_at(20, -10)
    a = picking.pick(planned["file"], in_scene, pose, picking.PickOptions(**GEOMETRY))
    b = picking.pick(planned["file"], in_base, pose, picking.PickOptions(**GEOMETRY))
    assert len(a.picks) == len(b.picks) > 0
    base = np.eye(4)
    base[:3, :3] = matrices_from_quaternions(turned["quaternion"])[0]
    base[:3, 3] = turned["position"]
    for pa, pb in zip(a.picks, b.picks):
        assert (pa.set.key, pa.index) == (pb.set.key, pb.index)
        for name in ("tcp", "pre_grasp", "retreat"):
            moved = getattr(pb.targets, name)[pb.row] @ base[:3, :3].T + base[:3, 3]
            assert np.abs(moved - getattr(pa.targets, name)[pa.row]).max() < 1e-9
        ra = matrices_from_quaternions(pa.targets.quaternions[pa.row])[0]
        rb = matrices_from_quaternions(pb.targets.quaternions[pb.row])[0]
        assert np.abs(base[:3, :3] @ rb - ra).max() < 1e-9


def test_the_command_writes_the_answer_and_the_robot_formats(planned, tmp_path):
    scene = write_scene(tmp_path, "cli", [bin_obstacle()])
    out = tmp_path / "answer.json"
    result = run_cli("pick", planned["small"], "--scene", scene, "--part-pose", f"0,0,{LYING_Z},0,0,0,1",
                     "--top", "3", "-o", out, "--export", "csv,ros2-yaml")
    assert result.returncode == 0, result.stderr
    answer = json.loads(out.read_text())
    n = len(answer["picks"])
    assert 1 <= n <= 3 and set(answer["refused"]) == set(picking.RULES)
    assert n + sum(answer["refused"].values()) == answer["considered"] or n == 3
    assert answer["picks"][0]["tool"] == "cup 35" and answer["picks"][0]["tilt_deg"] == 0
    assert [p["rank"] for p in answer["picks"]] == list(range(n))
    first = answer["picks"][0]
    assert {"tool", "point", "tcp", "pre_grasp", "retreat", "clearance_mm"} <= set(first)
    rows = (tmp_path / "answer.csv").read_text().splitlines()
    assert len(rows) == n + 1 and rows[1].split(",")[5] == "base"
    assert (tmp_path / "answer.yaml").exists()
    # The Python call gives the same picks.
    same = api.pick(planned["small"], scene, pose_at(0, 0), top=3)
    assert [f"{p.set.key}.{p.set.points[p.index]}" for p in same.picks] == [p["point"] for p in answer["picks"]]


def test_an_empty_answer_says_which_rule_refused_how_many(planned, tmp_path):
    """A lid 10 mm over the box: every cup grasp from above meets it, every other one is tilted too
    far. The answer is empty, exit 0, and its line counts both rules."""
    lid = {"type": "box", "name": "lid", "size_mm": [300, 200, 10],
           "pose": {"position": [0, 0, FLOOR + BOX[2] + 15], "quaternion": [0, 0, 0, 1]}}
    scene = write_scene(tmp_path, "lid", [bin_obstacle(), lid])
    out = tmp_path / "none.json"
    result = run_cli("pick", planned["small"], "--scene", scene, "--part-pose", f"0,0,{LYING_Z},0,0,0,1",
                     "--min-robustness", "0", "-o", out)
    assert result.returncode == 0, result.stderr
    answer = json.loads(out.read_text())
    counts = answer["refused"]
    assert answer["picks"] == [] and counts["tilt"] > 0 and counts["clearance"] > 0
    assert sum(counts.values()) == answer["considered"]
    line = result.stdout.splitlines()[0]
    assert line == (f"no pick among {answer['considered']} grasps: refused by tilt {counts['tilt']}, load 0, "
                    f"robustness 0, clearance {counts['clearance']}, retreat 0")


@pytest.mark.parametrize("case", ["missing key", "not rigid", "quaternion", "missing mesh"])
def test_bad_input_is_one_line_and_exit_2(planned, tmp_path, case):
    obstacles, pose = [bin_obstacle()], f"0,0,{LYING_Z},0,0,0,1"
    if case == "missing key":
        del obstacles[0]["wall_mm"]
    elif case == "not rigid":
        pose = "2,0,0,0, 0,2,0,0, 0,0,2,%g, 0,0,0,1" % LYING_Z
    elif case == "quaternion":
        obstacles[0]["pose"] = {"position": [0, 0, 0], "quaternion": [0, 0, 0, 0.5]}
    else:
        obstacles.append({"type": "mesh", "file": "nowhere.step", "pose": IDENTITY})
    scene = write_scene(tmp_path, "bad", obstacles)
    out = tmp_path / "bad_answer.json"
    result = run_cli("pick", planned["small"], "--scene", scene, "--part-pose", pose, "-o", out)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cadgrasp: error:"), result.stderr
    assert {"missing key": "'wall_mm' is a required property", "not rigid": "not orthonormal",
            "quaternion": "norm 0.5", "missing mesh": "nowhere.step: file not found"}[case] in lines[0]
    assert not out.exists()
