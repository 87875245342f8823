"""Robot outputs: TCP, pre-grasp and retreat on a box whose answers are known, and the CSV, MoveIt
YAML and ROS 2 bag read back with independent tools (scipy, yaml, rosbags)."""
import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from cadgrasp.cad import shapes
from cadgrasp.export.picks import topic_names
from cadgrasp.export.ros2 import OWN_TYPES, plain, typestore

CUP = {"name": "cup 20", "type": "suction", "diameter_mm": 20, "penetration_mm": 0.5, "rated_torque_nm": 0.5,
       "tcp_offset_mm": 120, "source": "https://example.com/cup-20", "part_number": "C20-NBR"}
FOAM = {"name": "foam 30 x 20", "type": "sponge", "width_mm": 30, "height_mm": 20, "penetration_mm": 10,
        "min_coverage": 0.5, "vacuum_kpa": 60}
GRIPPER = {"name": "gripper 85", "type": "gripper", "max_opening_mm": 85, "finger_width_mm": 20,
           "finger_depth_mm": 40, "grip_force_n": 100}
TOP_Z = 20.0  # the 100 x 60 x 40 box is centred on the origin


@pytest.fixture(scope="module")
def planned(tmp_path_factory, cli):
    """The box planned once for a cup, a foam pad and a gripper, with every robot format exported."""
    folder = tmp_path_factory.mktemp("export")
    part = shapes.write_step(shapes.centred_box(100, 60, 40), str(folder / "box.step"), "MM")
    tools = folder / "tools.json"
    tools.write_text(json.dumps([CUP, FOAM, GRIPPER]))
    grasps = folder / "box_grasps.json"
    # Resting poses are written by hand below (_box_poses), so the planned file has none of its own.
    result = cli("plan", part, "--tools", tools, "-o", grasps, "--density", "1.0", "--spacing", "5", "--quiet",
                 "--poses", "none", "--export", "csv,ros2-yaml,ros2-bag")
    assert result.returncode == 0, result.stderr
    document = json.loads(grasps.read_text())
    return folder, grasps, document


def _points(document, name):
    (entry,) = [s for s in document["point_sets"].values() if s["tool_name"] == name]
    return [entry["points"][f"point_{j}"] for j in range(len(entry["points"]))]


def _v(d):
    return np.array([d[k] for k in "xyz"], dtype=float)


def _q(d):
    return np.array([d[k] for k in "xyzw"], dtype=float)


def _top(points):
    (top,) = [p for p in points if p["normal"]["z"] > 0.999]
    return top


def test_top_face_cup_tcp_points_down_with_pre_grasp_and_retreat_50_mm_above(planned):
    _, _, document = planned
    top = _top(_points(document, CUP["name"]))
    tcp = top["tcp"]
    rotation = Rotation.from_quat(_q(tcp["quaternion"]))
    assert np.allclose(rotation.apply([0, 0, 1]), [0, 0, -1], atol=1e-9)      # tool +Z into the part
    grasp_frame = Rotation.from_quat(_q(top["quaternion"]))
    assert np.allclose(rotation.apply([1, 0, 0]), grasp_frame.apply([1, 0, 0]), atol=1e-9)  # +X kept
    assert np.isclose(np.linalg.norm(_q(tcp["quaternion"])), 1.0)
    # the cup lip is pressed by its compression, penetration_mm
    assert np.allclose(_v(tcp["position"]), _v(top["position"]) - [0, 0, CUP["penetration_mm"]], atol=1e-6)
    assert np.allclose(_v(top["pre_grasp"]["position"]), _v(tcp["position"]) + [0, 0, 50], atol=1e-6)
    assert np.allclose(_v(top["retreat"]["position"]), _v(tcp["position"]) + [0, 0, 50], atol=1e-6)
    for pose in ("pre_grasp", "retreat"):
        assert np.allclose(_q(top[pose]["quaternion"]), _q(tcp["quaternion"]))
    # tcp_offset_mm given: the flange stands that far above every TCP pose
    for name, base in (("grasp", "tcp"), ("pre_grasp", "pre_grasp"), ("retreat", "retreat")):
        assert np.allclose(_v(top["flange"][name]["position"]), _v(top[base]["position"]) + [0, 0, 120], atol=1e-6)
    assert document["meta"]["run"]["pre_grasp_distance"] == 50 and document["meta"]["run"]["retreat_distance"] == 50


def test_the_native_tool_block_keeps_the_tools_free_text(planned):
    folder, grasps, document = planned
    blocks = {s["tool_name"]: s["tool"] for s in document["point_sets"].values()}
    assert (blocks["cup 20"]["source"], blocks["cup 20"]["part_number"]) == ("https://example.com/cup-20", "C20-NBR")
    assert "source" not in blocks["gripper 85"] and "notes" not in blocks["cup 20"]


def test_side_grasp_retreats_back_along_its_approach_without_a_pose(planned):
    _, _, document = planned
    (side,) = [p for p in _points(document, CUP["name"]) if p["normal"]["x"] < -0.999]
    tcp = _v(side["tcp"]["position"])
    assert np.isclose(tcp[0], -50 + CUP["penetration_mm"])
    assert np.allclose(_v(side["retreat"]["position"]), tcp + [-50, 0, 0], atol=1e-6)


def test_foam_tcp_is_pressed_to_the_depth_the_foam_seals_over(planned):
    # 10 mm compressible foam, taken as 15 mm thick: it seals over 10 - 0.15 x 15 = 7.75 mm, and is
    # pressed that far, not its whole compressible depth.
    _, _, document = planned
    top = _top(_points(document, FOAM["name"]))
    assert np.isclose(top["position"]["z"], TOP_Z, atol=1e-6)
    assert np.isclose(top["tcp"]["position"]["z"], TOP_Z - 7.75, atol=1e-6)
    assert "flange" not in top  # no tcp_offset_mm in its spec


def test_gripper_openings_and_tcp_between_the_contacts(planned):
    _, _, document = planned
    points = _points(document, GRIPPER["name"])
    assert points
    for p in points:
        jaw = p["jaw_width"]
        assert p["grasp_opening_mm"] == pytest.approx(jaw)
        assert p["pre_grasp_opening_mm"] == pytest.approx(min(jaw + 10.0, GRIPPER["max_opening_mm"]))
        # no press for rigid fingers: the TCP is the midpoint of the contacts
        assert np.allclose(_v(p["tcp"]["position"]), (_v(p["contact_a"]) + _v(p["contact_b"])) / 2, atol=1e-4)
        tool_z = Rotation.from_quat(_q(p["tcp"]["quaternion"])).apply([0, 0, 1])
        assert np.allclose(tool_z, -_v(p["normal"]), atol=1e-6)
    assert any(p["pre_grasp_opening_mm"] == GRIPPER["max_opening_mm"] for p in points) or \
        all(p["jaw_width"] + 10 <= GRIPPER["max_opening_mm"] for p in points)


def _csv_rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_csv_rotation_vector_and_quaternion_are_the_same_rotation(planned):
    folder, _, document = planned
    rows = _csv_rows(folder / "box_grasps.csv")
    assert len(rows) == sum(len(s["points"]) for s in document["point_sets"].values())
    for row in rows:
        q = np.array([float(row[k]) for k in ("qx", "qy", "qz", "qw")])
        rotvec = np.array([float(row[k]) for k in ("rx_rad", "ry_rad", "rz_rad")])
        angle = (Rotation.from_rotvec(rotvec).inv() * Rotation.from_quat(q)).magnitude()
        assert angle < 1e-6, row
        assert np.linalg.norm(rotvec) <= np.pi + 1e-9
        point = document["point_sets"][row["tool_key"]]["points"][row["point"]]
        tcp = np.array([float(row[f"tcp_{k}_mm"]) for k in "xyz"])
        assert np.allclose(tcp, _v(point["tcp"]["position"]), atol=1e-4)
        assert row["frame"] == "part" and row["pose"] == "" and row["reachable"] == ""
        if row["family"] == "gripper":
            assert float(row["jaw_width_mm"]) == pytest.approx(point["jaw_width"], abs=1e-4)
        else:
            assert row["jaw_width_mm"] == ""


def test_export_command_writes_what_plan_export_wrote(planned, tmp_path, cli):
    folder, grasps, _ = planned
    out = tmp_path / "again.csv"
    result = cli("export", grasps, "-f", "csv", "-o", out)
    assert result.returncode == 0, result.stderr
    assert out.read_text() == (folder / "box_grasps.csv").read_text()


def _check_fields(value, typename, store, where):
    """``value`` (from yaml.safe_load) has exactly the fields of ``typename``'s definition, each of
    the definition's type."""
    _, fields = store.fielddefs[typename]
    assert isinstance(value, dict) and list(value) == [name for name, _ in fields], where
    for name, (kind, desc) in fields:
        _check_value(value[name], kind.name, desc, store, f"{where}.{name}")


def _check_value(value, kind, desc, store, where):
    python = {"string": str, "float64": float, "float32": float, "int32": int, "uint32": int, "bool": bool}
    if kind == "BASE":
        expected = python[desc[0]]
        assert isinstance(value, expected) and not (expected is int and isinstance(value, bool)), where
    elif kind == "NAME":
        _check_fields(value, desc, store, where)
    else:  # SEQUENCE / ARRAY
        (inner_kind, inner_desc), _ = desc
        assert isinstance(value, list), where
        for i, item in enumerate(value):
            _check_value(item, inner_kind.name, inner_desc, store, f"{where}[{i}]")


def test_message_definitions_are_moveits():
    """The .msg files give the public spec's fields, in its order and types."""
    store = typestore()
    grasp = [(n, d[1] if d[0].name != "SEQUENCE" else ("seq", d[1][0][1])) for n, d in
             store.fielddefs["moveit_msgs/msg/Grasp"][1]]
    assert grasp == [("id", ("string", 0)), ("pre_grasp_posture", "trajectory_msgs/msg/JointTrajectory"),
                     ("grasp_posture", "trajectory_msgs/msg/JointTrajectory"),
                     ("grasp_pose", "geometry_msgs/msg/PoseStamped"), ("grasp_quality", ("float64", 0)),
                     ("pre_grasp_approach", "moveit_msgs/msg/GripperTranslation"),
                     ("post_grasp_retreat", "moveit_msgs/msg/GripperTranslation"),
                     ("post_place_retreat", "moveit_msgs/msg/GripperTranslation"),
                     ("max_contact_force", ("float32", 0)), ("allowed_touch_objects", ("seq", ("string", 0)))]
    translation = [(n, d[1]) for n, d in store.fielddefs["moveit_msgs/msg/GripperTranslation"][1]]
    assert translation == [("direction", "geometry_msgs/msg/Vector3Stamped"), ("desired_distance", ("float32", 0)),
                           ("min_distance", ("float32", 0))]
    assert set(OWN_TYPES) <= set(store.fielddefs)


def test_yaml_loads_and_matches_the_grasp_message_definition(planned):
    folder, _, document = planned
    text = (folder / "box_grasps.yaml").read_text()
    assert "frame_id part" in text.splitlines()[1]
    grasps = yaml.safe_load(text)
    assert isinstance(grasps, list)
    assert len(grasps) == sum(len(s["points"]) for s in document["point_sets"].values())
    store = typestore()
    for i, grasp in enumerate(grasps):
        _check_fields(grasp, "moveit_msgs/msg/Grasp", store, f"[{i}]")
    by_id = {g["id"]: g for g in grasps}
    for key, entry in document["point_sets"].items():
        for point_key, point in entry["points"].items():
            g = by_id[f"{key}.{point_key}"]
            assert g["grasp_pose"]["header"]["frame_id"] == "part"
            pose = point.get("flange", {}).get("grasp") or point["tcp"]  # the end-effector's parent link
            p = g["grasp_pose"]["pose"]["position"]
            assert np.allclose([p[k] for k in "xyz"], _v(pose["position"]) / 1000, atol=1e-12)
            o = g["grasp_pose"]["pose"]["orientation"]
            assert np.isclose(np.linalg.norm([o[k] for k in "xyzw"]), 1.0)
            assert g["grasp_quality"] == pytest.approx(point["score"])
            approach = g["pre_grasp_approach"]
            assert approach["desired_distance"] == pytest.approx(0.05, rel=1e-6)
            direction = np.array([approach["direction"]["vector"][k] for k in "xyz"])
            assert np.allclose(direction, -_v(point["normal"]), atol=1e-6)
            if entry["family"] == "gripper":
                (opening,) = g["grasp_posture"]["points"][0]["positions"]
                assert opening == pytest.approx(point["grasp_opening_mm"] / 1000)
                assert g["grasp_posture"]["points"][0]["effort"] == [GRIPPER["grip_force_n"]]
                assert g["max_contact_force"] == GRIPPER["grip_force_n"]
            else:
                assert g["grasp_posture"]["points"] == [] and g["max_contact_force"] == 0


def test_bag_reads_back_with_rosbags(planned):
    from rosbags.highlevel import AnyReader

    folder, _, document = planned
    grasps_yaml = {g["id"]: g for g in yaml.safe_load((folder / "box_grasps.yaml").read_text())}
    store = typestore()
    arrays, messages = {}, {}
    with AnyReader([folder / "box_grasps_bag"], default_typestore=store) as reader:
        for connection, _, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            if connection.msgtype == "geometry_msgs/msg/PoseArray":
                assert connection.topic not in arrays  # one PoseArray per tool
                assert message.header.frame_id == "part"
                arrays[connection.topic] = message
            else:
                assert connection.msgtype == "moveit_msgs/msg/Grasp"
                messages.setdefault(connection.topic, []).append(message)
    names = topic_names([s["tool_name"] for s in document["point_sets"].values()])
    assert sorted(arrays) == sorted(f"/cadgrasp/{n}/poses" for n in names)
    for name, entry in zip(names, document["point_sets"].values()):
        points = [entry["points"][f"point_{j}"] for j in range(len(entry["points"]))]
        poses = arrays[f"/cadgrasp/{name}/poses"].poses
        assert len(poses) == len(points)
        for pose, point in zip(poses, points):
            assert np.allclose([pose.position.x, pose.position.y, pose.position.z],
                               _v(point["tcp"]["position"]) / 1000, atol=1e-12)
            q = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])
            assert np.isclose(np.linalg.norm(q), 1.0, atol=1e-12)
            assert np.allclose(q, _q(point["tcp"]["quaternion"]), atol=1e-12)
        bag_grasps = messages.get(f"/cadgrasp/{name}/grasps", [])
        assert len(bag_grasps) == len(points)
        for message in bag_grasps:
            assert _float32_read(plain(message)) == grasps_yaml[message.id]  # the same fields, to the bit


#: The float32 fields of moveit_msgs/Grasp and GripperTranslation.
_FLOAT32 = {"desired_distance", "min_distance", "max_contact_force"}


def _float32_read(value, key=None):
    """A plain message with its float32 fields as the YAML writes them: the shortest decimal that
    reads back as the same float32 (the bag holds 0.05 as 0.05000000074505806 in float64)."""
    if isinstance(value, dict):
        return {k: _float32_read(v, k) for k, v in value.items()}
    if isinstance(value, list):
        return [_float32_read(v) for v in value]
    if key in _FLOAT32:
        return float(str(np.float32(value)))
    return value


def test_topic_names_are_ros_tokens_and_unique():
    assert topic_names(["Piab piGRIP S-15", "piab pigrip s 15", "2F-85", "---"]) == \
        ["piab_pigrip_s_15", "piab_pigrip_s_15_2", "tool_2f_85", "tool"]


def _box_poses(document):
    """Two resting poses written by hand: on the bottom face (up = +Z), and on the -X face
    (up = +X: world = a quarter turn about -Y, lifted so the support is at z = 0)."""
    flat = np.eye(4)
    flat[2, 3] = TOP_Z
    rotation = Rotation.from_rotvec([0, -np.pi / 2, 0]).as_matrix()  # part +X -> world +Z
    on_side = np.eye(4)
    on_side[:3, :3] = rotation
    on_side[2, 3] = 50.0
    reach_flat = {k: [p for p, v in s["points"].items() if v["normal"]["z"] > 0.999]
                  for k, s in document["point_sets"].items()}
    reach_side = {k: [p for p, v in s["points"].items() if v["normal"]["x"] > 0.999][::-1]  # not rank order
                  for k, s in document["point_sets"].items()}
    return [{"id": 0, "probability": 0.6, "up": [0, 0, 1], "transform": flat.tolist(), "support_face_ids": [],
             "reachable": reach_flat},
            {"id": 1, "probability": 0.4, "up": [1, 0, 0], "transform": on_side.tolist(), "support_face_ids": [],
             "reachable": reach_side}]


@pytest.fixture
def with_poses(planned, tmp_path):
    _, grasps, document = planned
    document = json.loads(grasps.read_text())
    document["poses"] = _box_poses(document)
    path = tmp_path / "posed_grasps.json"
    path.write_text(json.dumps(document))
    return path, document


def test_pose_retreat_goes_along_world_up_and_marks_reachable(with_poses, tmp_path, cli):
    path, document = with_poses
    out = tmp_path / "side.csv"
    result = cli.inline("export", path, "-f", "csv", "--pose", "1", "-o", out, "--tool", CUP["name"])
    assert result.returncode == 0, result.stderr
    rows = _csv_rows(out)
    assert {r["tool"] for r in rows} == {CUP["name"]}
    for row in rows:
        point = document["point_sets"][row["tool_key"]]["points"][row["point"]]
        tcp = np.array([float(row[f"tcp_{k}_mm"]) for k in "xyz"])
        retreat = np.array([float(row[f"retreat_{k}_mm"]) for k in "xyz"])
        assert np.allclose(retreat - tcp, [50, 0, 0], atol=1e-3)  # part frame: up of pose 1 is +X
        assert row["pose"] == "1" and row["reachable"] == ("yes" if point["normal"]["x"] > 0.999 else "no")


def test_every_format_lists_a_poses_grasps_in_the_poses_order(with_poses, tmp_path, cli):
    """With --pose the CSV's rows and the MoveIt YAML agree on the order: the pose's (the fixture's
    pose 1 lists its grasps against the rank order)."""
    path, document = with_poses
    assert cli.inline("export", path, "-f", "csv", "--pose", "1", "-o", tmp_path / "p.csv").returncode == 0
    assert cli.inline("export", path, "-f", "ros2-yaml", "--pose", "1", "-o", tmp_path / "p.yaml").returncode == 0
    rows = _csv_rows(tmp_path / "p.csv")
    ids = [g["id"] for g in yaml.safe_load((tmp_path / "p.yaml").read_text())]
    reachable = [f"{r['tool_key']}.{r['point']}" for r in rows if r["reachable"] == "yes"]
    assert reachable == ids and len(ids) >= 2
    wanted = [f"{k}.{p}" for k in document["point_sets"] for p in document["poses"][1]["reachable"][k]]
    assert ids == wanted
    for key in document["point_sets"]:  # per tool: the reachable rows first, then the rest by rank
        flags = [r["reachable"] for r in rows if r["tool_key"] == key]
        assert flags == sorted(flags, reverse=True)
        rest = [int(r["rank"]) for r in rows if r["tool_key"] == key and r["reachable"] == "no"]
        assert rest == sorted(rest)


def test_world_frame_puts_the_top_grasp_above_the_support_pointing_down(with_poses, tmp_path, cli):
    path, document = with_poses
    out = tmp_path / "world.yaml"
    result = cli.inline("export", path, "-f", "ros2-yaml", "--pose", "1", "--world", "-o", out)
    assert result.returncode == 0, result.stderr
    grasps = yaml.safe_load(out.read_text())
    # only the grasps reachable in pose 1, in the pose's order: those on the +X face, now on top at world z = 100 mm
    assert grasps and all(g["grasp_pose"]["header"]["frame_id"] == "world" for g in grasps)
    pose = document["poses"][1]
    assert [g["id"] for g in grasps] == [f"{k}.{p}" for k in sorted(pose["reachable"]) for p in pose["reachable"][k]]
    for g in grasps:
        key, point_key = g["id"].split(".")
        point = document["point_sets"][key]["points"][point_key]
        assert point["normal"]["x"] > 0.999
        o = g["grasp_pose"]["pose"]["orientation"]
        tool_z = Rotation.from_quat([o[k] for k in "xyzw"]).apply([0, 0, 1])
        assert np.allclose(tool_z, [0, 0, -1], atol=1e-6)
        retreat = g["post_grasp_retreat"]["direction"]["vector"]
        assert np.allclose([retreat[k] for k in "xyz"], [0, 0, 1], atol=1e-6)
        # world z of the parent link = its part x + 50 (the -X face rests on the support)
        part_pose = point.get("flange", {}).get("grasp") or point["tcp"]
        z_mm = g["grasp_pose"]["pose"]["position"]["z"] * 1000
        assert z_mm == pytest.approx(part_pose["position"]["x"] + 50.0, abs=1e-6)
        assert z_mm > 0


@pytest.fixture(scope="module")
def planned_with_poses(planned, cli):
    """The same box and tools planned with its stable resting poses (plan's default)."""
    folder, _, _ = planned
    grasps = folder / "box_posed_grasps.json"
    result = cli("plan", folder / "box.step", "--tools", folder / "tools.json", "-o", grasps, "--density", "1.0",
                 "--spacing", "5", "--quiet")
    assert result.returncode == 0, result.stderr
    return grasps, json.loads(grasps.read_text())


def check_world_rows(rows, document, pose, max_tilt_deg=60.0):
    """CSV rows exported with --pose and --world: reachability as the pose lists it; each reachable
    TCP points down within the tilt limit; every retreat goes straight up; positions are the pose
    transform of the grasp file's."""
    transform = np.array(pose["transform"])
    reachable = {(k, p) for k, points in pose["reachable"].items() for p in points}
    distance = document["meta"]["run"]["retreat_distance"]
    for row in rows:
        point = document["point_sets"][row["tool_key"]]["points"][row["point"]]
        assert row["frame"] == "world" and row["pose"] == str(pose["id"])
        assert row["reachable"] == ("yes" if (row["tool_key"], row["point"]) in reachable else "no")
        tcp = np.array([float(row[f"tcp_{k}_mm"]) for k in "xyz"])
        expected = transform[:3, :3] @ _v(point["tcp"]["position"]) + transform[:3, 3]
        assert np.allclose(tcp, expected, atol=1e-3)
        retreat = np.array([float(row[f"retreat_{k}_mm"]) for k in "xyz"])
        assert np.allclose(retreat - tcp, [0, 0, distance], atol=2e-4)
        if row["reachable"] == "yes":
            q = [float(row[k]) for k in ("qx", "qy", "qz", "qw")]
            tool_z = Rotation.from_quat(q).apply([0, 0, 1])
            assert tool_z[2] <= -np.cos(np.radians(max_tilt_deg)) + 1e-6, row


def test_stable_poses_export_in_world_frame(planned_with_poses, tmp_path, cli):
    grasps, document = planned_with_poses
    assert len(document["poses"]) >= 2
    for pose in document["poses"][:2]:
        out = tmp_path / f"pose_{pose['id']}.csv"
        result = cli.inline("export", grasps, "-f", "csv", "--pose", pose["id"], "--world", "-o", out)
        assert result.returncode == 0, result.stderr
        rows = _csv_rows(out)
        assert len(rows) == sum(len(s["points"]) for s in document["point_sets"].values())
        assert any(r["reachable"] == "yes" for r in rows)
        check_world_rows(rows, document, pose)


def test_bag_with_a_pose_holds_only_its_reachable_grasps(planned_with_poses, tmp_path, cli):
    from rosbags.highlevel import AnyReader

    grasps, document = planned_with_poses
    pose = document["poses"][0]
    out = tmp_path / "pose_bag"
    result = cli.inline("export", grasps, "-f", "ros2-bag", "--pose", pose["id"], "-o", out)
    assert result.returncode == 0, result.stderr
    names = dict(zip(document["point_sets"], topic_names([s["tool_name"] for s in document["point_sets"].values()])))
    with AnyReader([out], default_typestore=typestore()) as reader:
        for connection, _, raw in reader.messages():
            message = reader.deserialize(raw, connection.msgtype)
            if connection.msgtype == "geometry_msgs/msg/PoseArray":
                key = next(k for k, n in names.items() if connection.topic == f"/cadgrasp/{n}/poses")
                wanted = pose["reachable"].get(key, [])
                assert len(message.poses) == len(wanted)
                for got, point_key in zip(message.poses, wanted):  # in the pose's order
                    tcp = _v(document["point_sets"][key]["points"][point_key]["tcp"]["position"]) / 1000
                    assert np.allclose([got.position.x, got.position.y, got.position.z], tcp, atol=1e-12)
            else:
                up = message.post_grasp_retreat.direction.vector
                assert np.allclose([up.x, up.y, up.z], pose["up"], atol=1e-9)  # part frame: world up


def _listing(folder):
    return sorted(str(p.relative_to(folder)) for p in Path(folder).rglob("*"))


@pytest.mark.parametrize("case", ["not_ours", "breaks_schema", "unknown_format", "no_poses", "unknown_pose",
                                  "world_without_pose", "folder_in_the_way", "unknown_tool"])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(case, planned, with_poses, tmp_path, cli):
    _, grasps, document = planned
    posed, _ = with_poses
    source, extra, out = grasps, [], tmp_path / "out.csv"
    fmt = "csv"
    if case == "not_ours":
        source = tmp_path / "other.json"
        source.write_text(json.dumps({"robots": ["ur5"]}))
    elif case == "breaks_schema":
        broken = json.loads(grasps.read_text())
        next(iter(next(iter(broken["point_sets"].values()))["points"].values()))["rank"] = -1
        source = tmp_path / "broken.json"
        source.write_text(json.dumps(broken))
    elif case == "unknown_format":
        fmt = "xml"
    elif case == "no_poses":
        extra = ["--pose", "0"]
    elif case == "unknown_pose":
        source, extra = posed, ["--pose", "7"]
    elif case == "world_without_pose":
        extra = ["--world"]
    elif case == "folder_in_the_way":
        fmt, out = "ros2-bag", tmp_path / "not_a_bag"
        out.mkdir()
        (out / "keep.txt").write_text("mine")
    elif case == "unknown_tool":
        extra = ["--tool", "no such tool"]
    before = _listing(tmp_path)
    result = cli.inline("export", source, "-f", fmt, "-o", out, *extra)
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "Traceback" not in result.stderr
    assert _listing(tmp_path) == before


def test_plan_with_an_unknown_export_format_writes_nothing(tmp_path, cli):
    part = shapes.write_step(shapes.centred_box(30, 20, 10), str(tmp_path / "small.step"), "MM")
    before = _listing(tmp_path)
    result = cli("plan", part, "--export", "csv,pdf", "--quiet")
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert "pdf" in result.stderr
    assert _listing(tmp_path) == before


def test_a_bag_replaces_an_older_bag(planned, tmp_path, cli):
    _, grasps, _ = planned
    out = tmp_path / "cell_bag"
    for tools in ([], ["--tool", CUP["name"]]):
        result = cli.inline("export", grasps, "-f", "ros2-bag", "-o", out, *tools)
        assert result.returncode == 0, result.stderr
    from rosbags.highlevel import AnyReader

    with AnyReader([out], default_typestore=typestore()) as reader:
        assert {c.topic.split("/")[2] for c in reader.connections} == {"cup_20"}
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".cadgrasp")] == []
    assert os.path.isfile(out / "metadata.yaml")


def test_openings_stop_at_the_stroke_and_flange_sits_behind_the_tcp():
    from cadgrasp.export.robot import robot_targets
    from cadgrasp.families.gripper.spec import ParallelGripper

    gripper = ParallelGripper(**{k: v for k, v in GRIPPER.items() if k != "type"}, tcp_offset_mm=150)
    # a grasp on a face whose normal is -Y: the grasp frame turns +Z onto -Y (a quarter turn about +X)
    q = Rotation.from_rotvec([np.pi / 2, 0, 0]).as_quat()
    targets = robot_targets(gripper, [[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]], [q, q], jaw_width_mm=np.array([40.0, 80.0]),
                            approach_mm=30, retreat_mm=20)
    assert np.allclose(targets.pre_grasp_opening_mm, [50.0, 85.0]) and np.allclose(targets.grasp_opening_mm, [40, 80])
    assert np.allclose(targets.tcp, [[1, 2, 3]] * 2)                       # rigid fingers: no press
    assert np.allclose(targets.tool_z, [[0, 1, 0]] * 2, atol=1e-12)          # into the part: +Y
    assert np.allclose(targets.pre_grasp, [[1, -28, 3]] * 2)
    assert np.allclose(targets.retreat, [[1, -18, 3]] * 2)
    assert np.allclose(targets.flange["grasp"], [[1, -148, 3]] * 2)
    up = robot_targets(gripper, [[1.0, 2.0, 3.0]], [q], jaw_width_mm=np.array([40.0]), retreat_mm=20,
                       up=np.array([0.0, 0.0, 2.0]))
    assert np.allclose(up.retreat, [[1, 2, 23]])


def test_the_frames_figure_script_draws_from_the_code(tmp_path):
    import runpy

    script = Path(__file__).resolve().parents[1] / "docs" / "figures" / "robot_frames.py"
    out = runpy.run_path(str(script))["main"](str(tmp_path / "frames.png"))
    assert os.path.getsize(out) > 10_000


def test_schema_has_no_key_twice():
    """json.load keeps the last of two equal keys silently: a merge that defines a $defs entry twice
    would drop one definition without a word."""
    from importlib import resources

    def unique(pairs):
        keys = [k for k, _ in pairs]
        assert len(keys) == len(set(keys)), sorted(k for k in keys if keys.count(k) > 1)
        return dict(pairs)

    json.loads((resources.files("cadgrasp.io") / "grasps.schema.json").read_text(), object_pairs_hook=unique)


def _smallest_real_parts(k):
    from conftest import real_parts

    return sorted(real_parts(), key=lambda p: (p.stat().st_size, p.name))[:k]


@pytest.mark.skipif(not _smallest_real_parts(1), reason="../shared/cad is absent")
@pytest.mark.parametrize("path", _smallest_real_parts(2), ids=lambda p: p.name)
def test_real_part_robot_targets_and_outputs(path, tmp_path):
    """Every grasp of every catalogue tool on a real part: the TCP frame is the grasp frame turned
    about +X, pressed in by the tool's press depth, pre-grasp and retreat 50 mm out; all three
    formats read back with one row, Grasp and pose per grasp."""
    from rosbags.highlevel import AnyReader

    from cadgrasp.cli.export import write_exports
    from cadgrasp.planning.pipeline import plan_document
    from cadgrasp.tools import builtin_catalogue
    from cadgrasp.io.grasp_file import read_grasp_file

    tools = builtin_catalogue()
    _, _, document = plan_document(str(path), tools, material="abs", allow_assembly=True)
    grasps = tmp_path / "part_grasps.json"
    grasps.write_text(json.dumps(document))
    document = read_grasp_file(str(grasps))  # the schema holds
    n = 0
    for tool, entry in zip(tools, document["point_sets"].values()):
        for point in entry["points"].values():
            n += 1
            grasp = Rotation.from_quat(_q(point["quaternion"]))
            tcp = Rotation.from_quat(_q(point["tcp"]["quaternion"]))
            assert (grasp.inv() * tcp).magnitude() == pytest.approx(np.pi)                  # a half turn ...
            assert np.allclose((grasp.inv() * tcp).apply([1, 0, 0]), [1, 0, 0], atol=1e-6)  # ... about +X
            z = tcp.apply([0, 0, 1])
            assert np.allclose(z, -_v(point["normal"]), atol=1e-6)
            assert np.allclose(_v(point["tcp"]["position"]), _v(point["position"]) + tool.tcp_press_mm() * z,
                               atol=1e-6)
            for name in ("pre_grasp", "retreat"):
                assert np.allclose(_v(point[name]["position"]), _v(point["tcp"]["position"]) - 50 * z, atol=1e-6)
    assert n > 0
    outputs = {"csv": tmp_path / "g.csv", "ros2-yaml": tmp_path / "g.yaml", "ros2-bag": tmp_path / "g_bag"}
    write_exports(document, str(grasps), {k: str(v) for k, v in outputs.items()}, argparse_namespace())
    assert len(_csv_rows(outputs["csv"])) == n
    assert len(yaml.safe_load(outputs["ros2-yaml"].read_text()) or []) == n
    with AnyReader([outputs["ros2-bag"]], default_typestore=typestore()) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        poses = sum(len(reader.deserialize(raw, c.msgtype).poses) for c, _, raw in reader.messages()
                    if c.msgtype == "geometry_msgs/msg/PoseArray")
    assert poses == n and sum(v for k, v in counts.items() if k.endswith("/grasps")) == n
    if document.get("poses"):  # the part as it lies in its most probable resting pose
        pose = document["poses"][0]
        out = tmp_path / "world.csv"
        write_exports(document, str(grasps), {"csv": str(out)}, argparse_namespace(pose=str(pose["id"]), world=True))
        check_world_rows(_csv_rows(out), document, pose, document["meta"]["run"]["max_tilt"])


def argparse_namespace(**options):
    import argparse

    return argparse.Namespace(**options)


def test_every_output_is_rounded_without_negative_zeros(planned):
    """Values carry no round-off of the work (``2.1e-17`` for a zero, ``0.05000000074505806`` for
    50 mm in m, ``-0.0``): lengths to 1e-6 mm, unit quantities to 1e-9 (core/numbers.py)."""
    import re

    folder, grasps, document = planned
    texts = {path.name: path.read_text() for path in (grasps, folder / "box_grasps.csv", folder / "box_grasps.yaml")}
    for name, text in texts.items():
        assert not re.search(r"(?<![\w.])-0(\.0*)?(?![\d.])", text), name      # no negative zero
        assert not re.search(r"\d\.\d{10,}", text), name                       # nothing finer than 1e-9
        assert not re.search(r"\de-1\d", text), name                           # no round-off residue
    assert "desired_distance: 0.05," in texts["box_grasps.yaml"] or "desired_distance: 0.05\n" in texts[
        "box_grasps.yaml"]
    top = _top(_points(document, "cup 20"))
    assert top["max_torque"] == 0 and top["normal"] == {"x": 0.0, "y": 0.0, "z": 1.0}
    assert document["meta"]["descriptions"]["precision"].startswith("lengths 1e-6 mm")


def test_numbers_are_cleaned_to_their_precision():
    from cadgrasp.core.numbers import clean, clean_list, clean_tree

    assert str(clean(-1e-12)) == "0.0" and clean(0.1 + 0.2) == 0.3 and clean(7.999999713897705) == 8.0
    assert clean(float("nan")) is None and clean(None) is None and clean(0.1234567891234, 9) == 0.123456789
    assert clean_list([[-0.0, 1.00000000001]]) == [[0.0, 1.0]]
    assert clean_tree({"a": [np.float64(-2e-17), 3, True, "x"]}) == {"a": [0.0, 3, True, "x"]}


LINKAGE = {"names": ["finger_joint"], "openings_mm": [0, 40, 85], "positions": [[0.8], [0.45], [0.0]]}
TWO_SLIDES = {"names": ["left_finger", "right_finger"], "openings_mm": [0, 85], "positions": [[0, 0], [0.0425, 0.0425]]}


@pytest.mark.parametrize("joints", [LINKAGE, TWO_SLIDES], ids=["linkage table", "two linear slides"])
def test_gripper_postures_name_the_real_joints_squeeze_and_take_their_time(planned, tmp_path, cli, joints):
    """A gripper spec with finger joints: the MoveIt postures name them, at positions interpolated
    from the spec's table at the pre-grasp opening and at the jaw width less the squeeze."""
    _, grasps, _ = planned
    document = json.loads(grasps.read_text())
    (key,) = [k for k, s in document["point_sets"].items() if s["family"] == "gripper"]
    document["point_sets"][key]["tool"].update(finger_joints=joints, squeeze_mm=2.0, posture_s=1.25)
    path = tmp_path / "joints_grasps.json"
    path.write_text(json.dumps(document))
    assert cli.inline("export", path, "-f", "ros2-yaml", "-o", tmp_path / "j.yaml").returncode == 0
    by_id = {g["id"]: g for g in yaml.safe_load((tmp_path / "j.yaml").read_text())}
    table = np.array(joints["positions"], dtype=float)
    for point_key, point in document["point_sets"][key]["points"].items():
        message = by_id[f"{key}.{point_key}"]
        for posture, opening in ((message["pre_grasp_posture"], point["pre_grasp_opening_mm"]),
                                 (message["grasp_posture"], point["grasp_opening_mm"] - 2.0)):
            assert posture["joint_names"] == joints["names"]
            (at,) = posture["points"]
            wanted = [np.interp(opening, joints["openings_mm"], table[:, j]) for j in range(len(joints["names"]))]
            assert at["positions"] == pytest.approx(wanted, abs=1e-9)
            assert at["time_from_start"] == {"sec": 1, "nanosec": 250_000_000}
        assert message["grasp_posture"]["points"][0]["effort"] == [GRIPPER["grip_force_n"]] * len(joints["names"])
        assert message["pre_grasp_posture"]["points"][0]["effort"] == []


def test_finger_joint_tables_are_checked():
    from cadgrasp.tools import parse_tool

    base = {**GRIPPER, "min_opening_mm": 0}
    with pytest.raises(ValueError, match="must span the stroke"):
        parse_tool({**base, "finger_joints": {**LINKAGE, "openings_mm": [10, 40, 85]}})
    with pytest.raises(ValueError, match="one row per opening"):
        parse_tool({**base, "finger_joints": {**LINKAGE, "positions": [[0.8], [0.0]]}})
    with pytest.raises(ValueError, match="must increase"):
        parse_tool({**base, "finger_joints": {**LINKAGE, "openings_mm": [0, 85, 40]}})
    plain_jaws = parse_tool(base).joint_posture(30.0, grasp=True)
    assert (plain_jaws.names, plain_jaws.positions, plain_jaws.seconds) == (["jaw_opening"], [0.03], 0.0)
