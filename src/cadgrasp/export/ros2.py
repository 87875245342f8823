"""ROS 2 outputs without a ROS install: MoveIt ``Grasp`` messages as YAML, and a ROS 2 bag.

Both are built from the same ``rosbags`` message objects, so the YAML a node loads and the bag it
plays hold the same fields. ``moveit_msgs/msg/Grasp`` and what it uses beyond the standard
interfaces are registered from the ``.msg`` definitions in ``ros2_msgs/`` (written from the public
message specification). REP 103: metres, right-handed frames, unit quaternions; every message
names its frame in ``header.frame_id``.

Per grasp:

* ``grasp_pose``: the end-effector's parent link at the grasp (MoveIt's convention): the flange
  when the tool gives ``tcp_offset_mm``, else the TCP (the link is then the TCP frame);
* ``pre_grasp_approach``: along the tool's +Z (into the part), the pre-grasp distance;
* ``post_grasp_retreat``: from the TCP to the retreat pose (along the approach backwards, or world up
  of the chosen resting pose), its distance;
* ``post_place_retreat``: back out along -Z after releasing, the pre-grasp distance;
* ``min_distance`` of each move: half its desired distance (MoveIt then still tries a grasp whose
  straight move is cut short by a nearby obstacle);
* grippers: the postures are the spec's ``joint_posture`` at the pre-grasp opening before and at
  the jaw width (less the spec's squeeze; effort = grip force, N) at the grasp: its finger joints
  and their positions, or one prismatic joint ``jaw_opening`` = the opening in m; reached in the
  spec's ``posture_s``; vacuum tools leave both postures empty; ``max_contact_force`` = the tool's
  ``max_contact_force_n()`` (0 = no limit);
* ``grasp_quality`` = the score (0..1).

The bag has, per tool, one ``geometry_msgs/msg/PoseArray`` of its TCP poses on
``/cadgrasp/<tool>/poses`` and its Grasp messages on ``/cadgrasp/<tool>/grasps``, best first.
Messages carry a zero stamp (the grasps are not tied to a time; ``tf`` reads that as "latest") and
bag times 0, 1, 2 ... ns in writing order, so the same grasp file gives the same bag.
"""
from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
from functools import cache
from importlib import resources

import numpy as np

from cadgrasp import __version__
from cadgrasp.io.atomic import replace_tree_atomic, write_text_atomic
from cadgrasp.core.errors import InputError
from cadgrasp.core.numbers import DECIMALS, UNIT_DECIMALS, clean
from cadgrasp.export.picks import Picks, ToolPicks

#: Message types defined in ``ros2_msgs/`` (dependencies first).
OWN_TYPES = ("trajectory_msgs/msg/JointTrajectoryPoint", "trajectory_msgs/msg/JointTrajectory",
             "moveit_msgs/msg/GripperTranslation", "moveit_msgs/msg/Grasp")
GRASP = "moveit_msgs/msg/Grasp"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"
#: min_distance of each straight move, as a share of its desired distance.
MIN_DISTANCE_SHARE = 0.5
STORAGES = ("mcap", "sqlite3")
MM = 1e-3  # m per mm


def message_definition(typename: str) -> str:
    package, _, name = typename.split("/")
    return (resources.files("cadgrasp.export") / "ros2_msgs" / package / "msg" / f"{name}.msg").read_text(
        encoding="utf-8")


@cache
def typestore():
    """A ROS 2 Humble type store with the messages of ``OWN_TYPES`` registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = {}
    for typename in OWN_TYPES:
        types.update(get_types_from_msg(message_definition(typename), typename))
    store.register(types)
    return store


def _f32(value: float, decimals: int = DECIMALS) -> float:
    """A float32 field's value: rounded (``core.numbers``), then the shortest decimal that reads
    back as the float32 the bag holds, so the YAML says 0.05 (not 0.05000000074505806) and a
    reader of either gets the same bits."""
    return float(str(np.float32(clean(value, decimals))))


def _m(value_mm: float) -> float:
    """mm -> m, rounded to 1e-9 m (the grasp file's 1e-6 mm)."""
    return clean(float(value_mm) * MM, DECIMALS + 3)


class _Builder:
    def __init__(self, frame: str):
        self.t = typestore().types
        self.frame = frame

    def header(self):
        return self.t["std_msgs/msg/Header"](stamp=self.t["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                             frame_id=self.frame)

    def pose(self, position_mm, quaternion):
        t = self.t
        x, y, z = map(_m, position_mm)
        qx, qy, qz, qw = (clean(v, UNIT_DECIMALS) for v in quaternion)
        return t["geometry_msgs/msg/Pose"](position=t["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                                           orientation=t["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))

    def pose_array(self, tool: ToolPicks):
        return self.t[POSE_ARRAY](header=self.header(),
                                  poses=[self.pose(p, q) for p, q in zip(tool.tcp, tool.quaternions)])

    def translation(self, direction, distance_mm: float):
        t = self.t
        direction = np.asarray(direction, dtype=float)
        x, y, z = (clean(c, UNIT_DECIMALS) for c in direction)
        vector = t["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)
        return t["moveit_msgs/msg/GripperTranslation"](
            direction=t["geometry_msgs/msg/Vector3Stamped"](header=self.header(), vector=vector),
            desired_distance=_f32(_m(distance_mm), DECIMALS + 3),
            min_distance=_f32(_m(MIN_DISTANCE_SHARE * distance_mm), DECIMALS + 3))

    def posture(self, spec, opening_mm: float | None, grasp: bool):
        """A JointTrajectory of one point: the tool's ``joint_posture`` at ``opening_mm`` (None, or
        a tool without jaws: no joints, no points)."""
        t = self.t
        posture = None if opening_mm is None else spec.joint_posture(opening_mm, grasp)
        if posture is None:
            return t["trajectory_msgs/msg/JointTrajectory"](header=self.header(), joint_names=[], points=[])
        seconds = clean(posture.seconds)
        sec = int(seconds // 1)
        point = t["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=np.array([clean(v, UNIT_DECIMALS) for v in posture.positions], dtype=float),
            velocities=np.array([], dtype=float), accelerations=np.array([], dtype=float),
            effort=np.array([clean(v) for v in posture.effort], dtype=float),
            time_from_start=t["builtin_interfaces/msg/Duration"](sec=sec, nanosec=int(round((seconds - sec) * 1e9))))
        return t["trajectory_msgs/msg/JointTrajectory"](header=self.header(), joint_names=list(posture.names),
                                                        points=[point])

    def grasps(self, tool: ToolPicks) -> list:
        out = []
        z = tool.tool_z
        jawed = np.isfinite(tool.jaw_width_mm)
        force = tool.tool.max_contact_force_n()
        for i in range(len(tool)):
            approach_mm = float(np.linalg.norm(tool.tcp[i] - tool.pre_grasp[i]))
            lift = tool.retreat[i] - tool.tcp[i]
            retreat_mm = float(np.linalg.norm(lift))
            retreat_dir = lift / retreat_mm if retreat_mm > 0 else -z[i]
            out.append(self.t[GRASP](
                id=f"{tool.key}.{tool.points[i]}",
                pre_grasp_posture=self.posture(tool.tool, tool.pre_grasp_opening_mm[i] if jawed[i] else None, False),
                grasp_posture=self.posture(tool.tool, tool.jaw_width_mm[i] if jawed[i] else None, True),
                grasp_pose=self.t["geometry_msgs/msg/PoseStamped"](
                    header=self.header(), pose=self.pose(tool.grasp_pose[i], tool.quaternions[i])),
                grasp_quality=clean(tool.score[i]),
                pre_grasp_approach=self.translation(z[i], approach_mm),
                post_grasp_retreat=self.translation(retreat_dir, retreat_mm),
                post_place_retreat=self.translation(-z[i], approach_mm),
                max_contact_force=_f32(force),
                allowed_touch_objects=[]))
        return out


def _ros_tools(picks: Picks) -> list[ToolPicks]:
    """With a resting pose, only the grasps reachable in it (best first in that pose): a robot must
    not be sent to the others."""
    if picks.pose is None:
        return picks.tools
    return [t.reachable_only() for t in picks.tools]


def grasp_messages(picks: Picks) -> list:
    builder = _Builder(picks.frame)
    return [m for tool in _ros_tools(picks) for m in builder.grasps(tool)]


def plain(message):
    """A message as plain YAML/JSON types: dicts by field name, lists, floats, ints, strings."""
    if dataclasses.is_dataclass(message):
        return {f.name: plain(getattr(message, f.name)) for f in dataclasses.fields(message)
                if not f.name.startswith("__")}
    if isinstance(message, np.ndarray):
        return [v.item() for v in message]
    if isinstance(message, (list, tuple)):
        return [plain(v) for v in message]
    return message


def _comment(picks: Picks, what: str) -> str:
    pose = "" if picks.pose is None else f"; resting pose {picks.pose_id}: only its reachable grasps"
    return (f"# {what}, written by cadgrasp {__version__} from {os.path.basename(picks.source)}\n"
            f"# frame_id {picks.frame}: {picks.frame_description}{pose}\n"
            "# REP 103: metres, right-handed, quaternions (x, y, z, w) normalised; tool +Z into the part\n")


def to_yaml(picks: Picks) -> str:
    import yaml

    # libyaml's emitter when PyYAML has it: the same text, three times faster than the Python one.
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    body = yaml.dump([plain(m) for m in grasp_messages(picks)], Dumper=dumper, sort_keys=False, allow_unicode=True,
                     default_flow_style=None, width=120)
    return _comment(picks, "moveit_msgs/msg/Grasp list") + body


def write_yaml(picks: Picks, path: str) -> str:
    return write_text_atomic(path, to_yaml(picks), suffix=".yaml")


def check_bag_target(path: str) -> None:
    """A bag replaces only a bag (a folder with metadata.yaml), never another folder or a file."""
    if os.path.lexists(path) and not os.path.isfile(os.path.join(path, "metadata.yaml")):
        raise InputError("exists and is not a ROS 2 bag; not replacing it", subject=path)


def write_bag(picks: Picks, path: str, storage: str = "mcap") -> str:
    """Write the ROS 2 bag folder ``path`` (replacing an older bag there only once the new one is
    complete)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    if storage not in STORAGES:
        raise InputError(f"unknown bag storage {storage!r}; use one of: {', '.join(STORAGES)}")
    check_bag_target(path)
    store = typestore()
    builder = _Builder(picks.frame)
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise FileNotFoundError(f"output folder does not exist: {parent}")
    scratch = tempfile.mkdtemp(prefix=".cadgrasp-", dir=parent)
    try:
        bag = os.path.join(scratch, os.path.basename(os.path.abspath(path)))  # names the storage file
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        stamp = 0
        with Writer(bag, version=9, storage_plugin=plugin) as writer:
            writer.set_custom_data("cadgrasp.source", os.path.basename(picks.source))
            writer.set_custom_data("cadgrasp.frame", f"{picks.frame}: {picks.frame_description}")
            writer.set_custom_data("cadgrasp.units", "REP 103: m, unit quaternions (x, y, z, w)")
            for tool in _ros_tools(picks):
                poses = writer.add_connection(f"/cadgrasp/{tool.topic}/poses", POSE_ARRAY, typestore=store)
                grasps = writer.add_connection(f"/cadgrasp/{tool.topic}/grasps", GRASP, typestore=store)
                writer.write(poses, stamp, store.serialize_cdr(builder.pose_array(tool), POSE_ARRAY))
                stamp += 1
                for message in builder.grasps(tool):
                    writer.write(grasps, stamp, store.serialize_cdr(message, GRASP))
                    stamp += 1
        replace_tree_atomic(bag, path)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return path
