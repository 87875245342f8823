"""Resting poses and reachability from above, on parts whose answers are known.

Probabilities are checked against the closed-form solid angle of a box face, against an independent
Monte Carlo computation (random drop directions from the centre of mass, exit plane of the hull,
toppling written out with shapely) and, when networkx is installed, against trimesh's own
``compute_stable_poses``. Every reachable grasp is re-checked here from the tool's dimensions alone.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from scipy.spatial.transform import Rotation

import cadgrasp
from cadgrasp.cad import shapes
from cadgrasp.cli.main import main
from cadgrasp.export import load_schema
from cadgrasp.planning.pipeline import plan_document
from cadgrasp.families.planning import PlanOptions
from cadgrasp.geometry.poses import pose_from_up, rotation_to_up, stable_poses
from cadgrasp.planning.reach import SUPPORT_CLEARANCE_MM, reach
from cadgrasp.families.suction.spec import SuctionCup
from cadgrasp.families.gripper.spec import PRE_GRASP_CLEARANCE_MM, ParallelGripper
from cadgrasp.families.sponge.spec import FoamPad

L_OUTLINE = [(0, 0), (80, 0), (80, 10), (10, 10), (10, 50), (0, 50)]
CUP = SuctionCup(name="cup 10", diameter_mm=10, penetration_mm=0.5, body_length_mm=80)
PAD = FoamPad(name="pad 20", width_mm=20, height_mm=20, penetration_mm=3, min_coverage=0.5)
GRIPPER = ParallelGripper(name="gripper 85", max_opening_mm=85, finger_width_mm=22, finger_depth_mm=40,
                          finger_thickness_mm=8, grip_force_n=235)


def box_face_probability(a: float, b: float, h: float) -> float:
    """Solid angle of an a x b rectangle seen from h above its centre, over 4 pi (closed form)."""
    x, y = a / 2, b / 2
    return 4 * np.arctan(x * y / (h * np.sqrt(x * x + y * y + h * h))) / (4 * np.pi)


def monte_carlo_poses(mesh, com, n=400_000, seed=7):
    """Independent quasi-static poses: {rounded up: probability}. Directions drawn uniformly; each
    lands on the hull plane its ray from the centre of mass leaves through; a facet whose polygon
    does not hold the centre of mass's projection rolls over its nearest edge to the facet across."""
    hull = mesh.convex_hull
    keys = np.round(hull.face_normals, 6)
    normals, group = np.unique(keys, axis=0, return_inverse=True)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = np.array([hull.vertices[hull.faces[group == g][0, 0]] @ normals[g] for g in range(len(normals))])
    vertex_sets = [set(hull.faces[group == g].ravel()) for g in range(len(normals))]

    def rest(g):
        basis_u = np.cross(normals[g], [1.0, 0, 0] if abs(normals[g][0]) < 0.9 else [0, 1.0, 0])
        basis_u /= np.linalg.norm(basis_u)
        basis_v = np.cross(normals[g], basis_u)
        ids = sorted(vertex_sets[g])
        flat = [(hull.vertices[i] @ basis_u, hull.vertices[i] @ basis_v) for i in ids]
        polygon = shapely.MultiPoint(flat).convex_hull
        p = shapely.Point(com @ basis_u, com @ basis_v)
        if polygon.buffer(1e-9).contains(p):
            return g
        ring = list(polygon.exterior.coords)
        distances = [shapely.LineString([ring[k], ring[k + 1]]).distance(p) for k in range(len(ring) - 1)]
        k = int(np.argmin(distances))
        ends = {ids[int(np.argmin([np.hypot(fx - c[0], fy - c[1]) for fx, fy in flat]))] for c in ring[k:k + 2]}
        across = [h for h in range(len(normals)) if h != g and ends <= vertex_sets[h]]
        return rest(across[0])

    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    along = d @ normals.T
    t = np.where(along > 1e-12, (offsets - normals @ com)[None, :] / np.where(along > 1e-12, along, 1), np.inf)
    landed = np.bincount(np.argmin(t, axis=1), minlength=len(normals))
    out = {}
    for g in range(len(normals)):
        if landed[g]:
            key = tuple(np.round(-normals[rest(g)], 3))
            out[key] = out.get(key, 0.0) + landed[g] / n
    return out


@pytest.fixture
def box_part(write_part):
    return cadgrasp.load_part(write_part(shapes.box(100, 60, 40), "box"), density=0.5)


def test_box_three_pose_pairs_with_the_closed_form_probabilities(box_part):
    poses = stable_poses(box_part)
    assert len(poses) == 6
    assert sum(p.probability for p in poses) == pytest.approx(1.0, abs=1e-6)
    ups = np.array([p.up for p in poses])
    for k in range(0, 6, 2):  # opposite faces: same probability, opposite up
        assert poses[k].probability == pytest.approx(poses[k + 1].probability, abs=1e-9)
        assert ups[k] @ ups[k + 1] == pytest.approx(-1.0)
    assert abs(ups[0][2]) == pytest.approx(1.0)  # most probable: on a 100 x 60 face
    expected = [box_face_probability(100, 60, 20), box_face_probability(60, 40, 50), box_face_probability(100, 40, 30)]
    assert [poses[0].probability, poses[2].probability, poses[4].probability] == \
        pytest.approx(sorted(expected, reverse=True), abs=1e-9)
    assert [round(poses[k].probability, 3) for k in (0, 2, 4)] == [0.281, 0.158, 0.061]  # docs/poses.md
    for pose in poses:
        world = pose.to_world(box_part.mesh.vertices)
        assert world[:, 2].min() == pytest.approx(0.0, abs=1e-9)
        assert pose.to_world(box_part.centre_of_mass)[:2] == pytest.approx([0, 0], abs=1e-9)
        assert len(pose.support_face_ids) == 1


def test_l_bracket_matches_independent_computations(write_part):
    part = cadgrasp.load_part(write_part(shapes.prism(L_OUTLINE, 30), "lbracket"))
    poses = stable_poses(part)
    independent = monte_carlo_poses(part.mesh, part.centre_of_mass)
    assert len(poses) == len(independent) == 5
    for pose in poses:
        assert pose.probability == pytest.approx(independent[tuple(np.round(pose.up, 3))], abs=0.02)
    # The diagonal hull face rests on two edges only: stable, with no B-rep face on the support.
    diagonal = [p for p in poses if abs(p.up[0]) > 0.1 and abs(p.up[1]) > 0.1]
    assert len(diagonal) == 1 and diagonal[0].support_face_ids == ()


@pytest.mark.parametrize("shape", [shapes.box(100, 60, 40), shapes.prism(L_OUTLINE, 30)], ids=["box", "lbracket"])
def test_agrees_with_trimesh_compute_stable_poses(write_part, shape):
    pytest.importorskip("networkx")  # trimesh's toppling graph needs it
    from trimesh.poses import compute_stable_poses

    part = cadgrasp.load_part(write_part(shape))
    transforms, probabilities = compute_stable_poses(part.mesh, center_mass=part.centre_of_mass)
    theirs = {tuple(np.round(t[2, :3], 3) + 0.0): p for t, p in zip(transforms, probabilities)}
    ours = {tuple(np.round(p.up, 3) + 0.0): p.probability for p in stable_poses(part)}
    assert ours.keys() == theirs.keys()
    for key, value in ours.items():
        assert value == pytest.approx(theirs[key], abs=1e-6)


def test_cylinder_on_its_side_is_one_pose_family(write_part):
    part = cadgrasp.load_part(write_part(shapes.cylinder(15, 120, axis=(1, 0, 0)), "roller"))
    poses = stable_poses(part)
    lying = [p for p in poses if abs(p.up[0]) < 0.1]
    standing = [p for p in poses if abs(p.up[0]) > 0.99]
    assert len(lying) == 1 and len(standing) == 2 and len(poses) == 3
    assert lying[0].probability > 0.9 and poses[0] is lying[0]
    assert lying[0].com_height_mm == pytest.approx(15.0, abs=0.06)  # within the tessellation's chord


def test_rotation_to_up_is_proper():
    for up in ([0, 0, 1], [0, 0, -1], [1, 0, 0], [0.3, -0.4, 0.866]):
        r = rotation_to_up(np.array(up, float))
        assert r @ (np.array(up) / np.linalg.norm(up)) == pytest.approx([0, 0, 1])
        assert np.linalg.det(r) == pytest.approx(1.0)
        assert r @ r.T == pytest.approx(np.eye(3))


# --------------------------------------------------------------------------- reachability

def independent_lowest_z(tool, pose, position, quaternion, extras):
    """Lowest world z of the tool's volume, from its dimensions alone: dense outline points."""
    r = Rotation.from_quat(quaternion).as_matrix()
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    if isinstance(tool, SuctionCup):
        a = np.linspace(0, 2 * np.pi, 720, endpoint=False)
        ring = tool.diameter_mm / 2 * (np.cos(a)[:, None] * x + np.sin(a)[:, None] * y)
        pts = np.vstack([position + ring, position + ring + tool.body_length_mm * z])
    elif isinstance(tool, FoamPad):
        s, t = np.meshgrid([-1, 1], [-1, 1])
        corners = (s.ravel()[:, None] * tool.width_mm / 2 * x + t.ravel()[:, None] * tool.height_mm / 2 * y)
        pts = np.vstack([position + corners, position + corners + tool.body_length_mm * z])
    else:
        opening = min(extras["jaw_width"] + 2 * PRE_GRASP_CLEARANCE_MM, tool.max_opening_mm)
        pad = tool.pad_length_mm or min(tool.finger_width_mm, tool.finger_depth_mm)
        tip, palm = -pad / 2, tool.finger_depth_mm - pad / 2
        pts = []
        for u in (-1, 1):
            for across in (opening / 2, opening / 2 + tool.finger_thickness_mm):
                for v in (-1, 1):
                    for h in (tip, palm):
                        pts.append(position + u * across * x + v * tool.finger_width_mm / 2 * y + h * z)
        span = tool.max_opening_mm / 2 + tool.finger_thickness_mm
        for u in (-1, 1):
            for v in (-1, 1):
                for h in (palm, palm + tool.body_length_mm):
                    pts.append(position + u * span * x + v * tool.finger_width_mm / 2 * y + h * z)
        pts = np.array(pts)
    return float(pose.to_world(pts)[:, 2].min())


def check_every_reachable_grasp(result, max_tilt):
    """Approach within the tilt and the swept tool above the support, recomputed here."""
    checked = 0
    for entry in result.poses:
        pose = entry.pose
        for grasps, order in zip(result.grasp_sets, entry.order):
            for k in order:
                approach = pose.rotation @ grasps.approach[k]
                assert np.degrees(np.arccos(np.clip(approach[2], -1, 1))) <= max_tilt + 1e-6
                extras = {name: values[k] for name, values in grasps.extras.items()}
                lowest = independent_lowest_z(grasps.tool, pose, grasps.positions[k], grasps.quaternions[k], extras)
                assert lowest >= SUPPORT_CLEARANCE_MM - 1e-6, (grasps.tool.name, k, lowest)
                checked += 1
            scores = grasps.score[order]
            assert np.all(np.diff(-np.round(scores, 9)) >= 0)  # best first
    return checked


def _on_face(grasps, normal, coordinate, value):
    """Grasps whose approach is ``normal`` and whose position has ``coordinate`` == value."""
    return np.flatnonzero((grasps.approach @ np.asarray(normal, float) > 0.999)
                          & np.isclose(grasps.positions[:, coordinate], value, atol=1e-6))


@pytest.mark.parametrize("max_tilt", [45.0, 60.0, 90.0])
def test_box_resting_on_its_large_face(box_part, max_tilt):
    result = cadgrasp.plan_part(box_part, [CUP, PAD, GRIPPER], options=PlanOptions(max_tilt_deg=max_tilt))
    entry = next(e for e in result.poses if e.pose.up @ [0, 0, 1] > 0.999)  # on the z = 0 face
    cup, pad = result.grasp_sets[0], result.grasp_sets[1]
    for grasps, order in ((cup, entry.order[0]), (pad, entry.order[1])):
        top, bottom = _on_face(grasps, [0, 0, 1], 2, 40.0), _on_face(grasps, [0, 0, -1], 2, 0.0)
        assert len(top) and len(bottom)
        assert set(top) <= set(order) and not set(bottom) & set(order)
    sides = np.flatnonzero(np.abs(cup.approach[:, 2]) < 1e-6)
    assert len(sides)
    reachable_sides = set(sides) & set(entry.order[0])
    if max_tilt < 90:
        assert not reachable_sides
    else:
        # A 10 mm cup on a 40 mm high side clears the table wherever its centre is over 6 mm up.
        clear = sides[cup.positions[sides, 2] >= CUP.diameter_mm / 2 + SUPPORT_CLEARANCE_MM + 0.05]
        assert len(clear) and set(clear) <= reachable_sides
        low = sides[cup.positions[sides, 2] < CUP.diameter_mm / 2 + SUPPORT_CLEARANCE_MM - 0.05]
        assert not set(low) & reachable_sides
        # The 20 x 20 pad reaches the sides too (at least 11 mm up), a long body does not matter sideways.
        assert set(np.flatnonzero(np.abs(pad.approach[:, 2]) < 1e-6)) & set(entry.order[1])
    assert check_every_reachable_grasp(result, max_tilt) > 0


@pytest.fixture
def plate_part(write_part):
    return cadgrasp.load_part(write_part(shapes.box(200, 150, 2), "plate"), material="aluminium")


def test_plate_flat_no_gripper_top_vacuum(plate_part):
    result = cadgrasp.plan_part(plate_part, [CUP, GRIPPER], spacing=5.0)
    cup, gripper = result.grasp_sets
    assert len(gripper) > 0  # grippers can hold the plate in the air ...
    for entry in result.poses[:2]:  # ... but not as it lies flat, up or down
        assert abs(entry.pose.up[2]) == pytest.approx(1.0)
        assert len(entry.order[1]) == 0
        top_z = 2.0 if entry.pose.up[2] > 0 else 0.0
        top = _on_face(cup, entry.pose.up, 2, top_z)
        assert len(top) and set(entry.order[0]) == set(top)
    assert check_every_reachable_grasp(result, 60.0) > 0


def test_plate_on_its_long_edge_grippers_across_the_thickness(plate_part):
    options = PlanOptions(up=(0.0, 1.0, 0.0))  # stands on the 200 x 2 face at y = 0
    result = cadgrasp.plan_part(plate_part, [CUP, GRIPPER], spacing=5.0, options=options)
    (entry,) = result.poses
    assert entry.pose.probability is None
    gripper = result.grasp_sets[1]
    reachable = entry.order[1]
    assert len(reachable) > 0
    assert np.allclose(gripper.extras["jaw_width"][reachable], 2.0, atol=0.01)  # across the thickness
    assert check_every_reachable_grasp(result, 60.0) > 0


def test_up_pose_rests_on_the_lowest_point(box_part):
    pose = pose_from_up(box_part, [0, 0, -2])
    assert pose.up == pytest.approx([0, 0, -1])
    world = pose.to_world(box_part.mesh.vertices)
    assert world[:, 2].min() == pytest.approx(0.0, abs=1e-9)
    assert len(pose.support_face_ids) == 1


@pytest.mark.parametrize("bad", [dict(poses="lying"), dict(up=(0, 0, 0)), dict(up=(0, 0, 1), poses="none"),
                                 dict(max_tilt_deg=200)])
def test_pose_options_are_checked(bad):
    with pytest.raises(ValueError):
        PlanOptions(**bad).validate()


# --------------------------------------------------------------------------- the grasp file

def test_document_poses_section(box_part, write_part, tmp_path):
    path = write_part(shapes.box(100, 60, 40), "box")
    _, selection, document = plan_document(path, [CUP, GRIPPER], options=PlanOptions(), density=0.5)
    import jsonschema

    jsonschema.validate(document, load_schema())
    poses = document["poses"]
    assert [p["id"] for p in poses] == list(range(6))
    first = poses[0]
    assert set(first) == {"id", "probability", "up", "transform", "support_face_ids", "reachable", "tool_selection"}
    assert set(first["reachable"]) == set(document["point_sets"])
    t = np.array(first["transform"])
    assert t[3] == pytest.approx([0, 0, 0, 1]) and t[:3, :3] @ first["up"] == pytest.approx([0, 0, 1])
    for key, names in first["reachable"].items():
        points = document["point_sets"][key]["points"]
        # Within the 60 deg tilt limit: cos 60 deg = 0.5 (written to 1e-9).
        assert all(points[n]["normal"]["z"] * np.sign(first["up"][2]) >= 0.5 - 1e-9 for n in names)
    rows = {r["tool"]: r for r in first["tool_selection"]["tools"]}
    assert rows["gripper 85"]["verdict"] == "qualifies"
    best = rows["gripper 85"]["best_grasp"]
    assert f"point_{best}" in first["reachable"]["tool_1"]
    # The top-level sections stay as they are without poses.
    _, _, plain = plan_document(path, [CUP, GRIPPER], options=PlanOptions(poses="none"), density=0.5)
    assert "poses" not in plain
    from cadgrasp.core.numbers import clean_tree

    assert plain["point_sets"] == document["point_sets"] and plain["tool_selection"] == clean_tree(selection)


def test_pose_verdict_names_why_a_tool_is_out_of_reach(plate_part):
    from cadgrasp.planning.reach import select_in_pose
    from cadgrasp.planning.selection import select_tools

    result = cadgrasp.plan_part(plate_part, [CUP, GRIPPER], spacing=5.0)
    selection = select_tools(result)
    pose = select_in_pose(result, selection, result.poses[0])
    row = next(r for r in pose["tools"] if r["tool"] == "gripper 85")
    assert row["verdict"] == "rejected"
    assert "reachable from above" in row["reason"] and "deg from up" in row["reason"]


def test_cli_pose_options(write_part, tmp_path, capsys):
    path = write_part(shapes.box(200, 150, 2), "plate")
    tools = tmp_path / "tools.json"
    tools.write_text(json.dumps([CUP.model_dump(), GRIPPER.model_dump()]))
    out = tmp_path / "plate.json"
    assert main(["plan", path, "--tools", str(tools), "-o", str(out), "--material", "aluminium"]) == 0
    text = capsys.readouterr().out
    assert "as it lies" in text and "gripper 85 qualifies in none of the" in text
    assert len(json.loads(out.read_text())["poses"]) >= 2
    assert main(["plan", path, "--tools", str(tools), "-o", str(out), "--up", "0,1,0", "--quiet"]) == 0
    (pose,) = json.loads(out.read_text())["poses"]
    assert pose["probability"] is None and pose["up"] == pytest.approx([0, 1, 0])
    assert main(["plan", path, "--tools", str(tools), "-o", str(out), "--poses", "none", "--quiet"]) == 0
    assert "poses" not in json.loads(out.read_text())
    assert main(["plan", path, "-o", str(out), "--up", "0,0"]) == 2
    assert "X,Y,Z" in capsys.readouterr().err


# --------------------------------------------------------------------------- drawn as it lies

def test_render_and_view_draw_the_part_as_it_lies(write_part, tmp_path, capsys):
    from cadgrasp.io.grasp_file import read_grasp_file
    from cadgrasp.export.views import tool_grasps
    from cadgrasp.viewer.data import as_it_lies
    from cadgrasp.viewer.html import read_page_data

    path = write_part(shapes.box(100, 60, 40), "box")
    tools = tmp_path / "tools.json"
    tools.write_text(json.dumps([CUP.model_dump(), GRIPPER.model_dump()]))
    grasps = tmp_path / "box.json"
    assert main(["plan", path, "--tools", str(tools), "-o", str(grasps), "--density", "0.5", "--quiet"]) == 0
    document = read_grasp_file(str(grasps))
    pose = document["poses"][2]  # on a 100 x 40 side face
    part, sets = as_it_lies(cadgrasp.load_part(path, density=0.5), tool_grasps(document), pose)
    assert part.mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-9)
    assert part.centre_of_mass == pytest.approx([0, 0, 30.0])
    for tool in sets:
        assert {g.key for g in tool.grasps if g.reachable} == set(pose["reachable"][tool.key])
        for g in tool.grasps:  # drawn reachable: approach within the tilt limit, in the world frame
            assert not g.reachable or g.approach[2] >= np.cos(np.radians(60)) - 1e-9
    png = tmp_path / "side.png"
    assert main(["render", path, str(grasps), "--pose", "2", "-o", str(png), "--quiet"]) == 0
    assert png.stat().st_size > 10_000
    page = tmp_path / "side.html"
    assert main(["view", path, str(grasps), "--pose", "2", "-o", str(page), "--quiet"]) == 0
    data = read_page_data(page.read_text())
    assert data["pose"] == "2" and len(data["grasps"]["poses"]) == 6
    capsys.readouterr()
    assert main(["render", path, str(grasps), "--pose", "9", "-o", str(tmp_path / "x.png")]) == 2
    assert "no pose 9" in capsys.readouterr().err and not (tmp_path / "x.png").exists()


def test_simulate_as_it_lies_runs_only_the_reachable_grasps(write_part, tmp_path):
    path = write_part(shapes.box(100, 60, 40), "box")
    tools = tmp_path / "tools.json"
    cup = SuctionCup(name="cup 20", diameter_mm=20, penetration_mm=0.5, rated_force_n=40, rated_torque_nm=2)
    tools.write_text(json.dumps([cup.model_dump()]))
    grasps = tmp_path / "box.json"
    assert main(["plan", path, "--tools", str(tools), "-o", str(grasps), "--density", "0.5", "--quiet"]) == 0
    document = json.loads(grasps.read_text())
    reachable = document["poses"][0]["reachable"]["tool_0"]
    assert 0 < len(reachable) < document["point_sets"]["tool_0"]["n_points"]
    out = tmp_path / "sim"
    assert main(["simulate", path, str(grasps), "--pose", "0", "--max-grasps", "2", "--no-noise", "-o", str(out),
                 "--quiet"]) == 0
    report = json.loads((tmp_path / "sim.json").read_text())
    (row,) = report["summary"]
    assert report["pose"] == "0" and row["n_random"] == 0 and row["n_ours"] == min(2, len(reachable))
    assert row["ours_lift_pct"] == 100.0
    trials = (tmp_path / "sim_trials.csv").read_text().splitlines()
    assert len(trials) == 1 + row["n_ours"] and all(",ours," in line for line in trials[1:])
    assert main(["simulate", path, str(grasps), "--pose", "9", "-o", str(out), "--quiet"]) == 2
