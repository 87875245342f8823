"""The picks of a grasp file as arrays, per tool, in the frame the cell wants.

What every robot format (CSV, MoveIt Grasp YAML, ROS 2 bag) reads: each tool's grasps best first
with their TCP, pre-grasp and retreat poses (the grasp file's robot fields, see ``export/robot.py``),
openings, score and, when a resting pose is chosen, its reachability. With a pose the retreat goes
along the pose's world up instead of back along the approach; ``world=True`` expresses everything in
the pose's world frame (support plane at z = 0, +Z up) instead of the STEP frame.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, replace

import numpy as np

from cadgrasp.core.errors import InputError
from cadgrasp.core.frames import matrices_from_quaternions, quaternions_from_matrices
from cadgrasp.tools.registry import FAMILIES
from cadgrasp.export.views import select_tools, tool_grasps
from cadgrasp.export.robot import retreat_positions

_POSE_FIELDS = ("tcp", "pre_grasp", "retreat")


@dataclass
class ToolPicks:
    """Grasps of one tool, best first. Positions (n, 3) mm; ``quaternions`` (n, 4) (x, y, z, w), unit,
    rotate the TCP frame (+Z into the part) into the output frame; scalars (n,), NaN = not given."""

    key: str                      # tool_K in the grasp file
    name: str
    family: str
    topic: str                    # the tool's name made a ROS name token, unique in the file
    tool: object                  # the ToolSpec
    points: list                  # point_J of each grasp
    rank: np.ndarray
    score: np.ndarray
    force_safety_factor: np.ndarray
    tcp: np.ndarray
    quaternions: np.ndarray
    pre_grasp: np.ndarray
    retreat: np.ndarray
    flange: np.ndarray | None     # (n, 3) mm, tools with tcp_offset_mm
    jaw_width_mm: np.ndarray
    pre_grasp_opening_mm: np.ndarray
    reachable: np.ndarray | None  # (n,) bool when a pose is chosen
    pose_order: np.ndarray | None = None  # indices of the reachable grasps, best first in the pose

    def __len__(self) -> int:
        return len(self.points)

    @property
    def tool_z(self) -> np.ndarray:
        """(n, 3) unit approach axes (into the part), output frame."""
        return matrices_from_quaternions(self.quaternions)[:, :, 2] if len(self) else np.zeros((0, 3))

    @property
    def grasp_pose(self) -> np.ndarray:
        """(n, 3) mm: where the robot's end-effector parent link goes (the flange when the tool gives
        tcp_offset_mm, else the TCP itself)."""
        return self.tcp if self.flange is None else self.flange

    def take(self, index) -> "ToolPicks":
        index = np.asarray(index, dtype=np.int64)
        arrays = {name: getattr(self, name)[index] for name in
                  ("rank", "score", "force_safety_factor", "tcp", "quaternions", "pre_grasp", "retreat",
                   "jaw_width_mm", "pre_grasp_opening_mm")}
        return replace(self, points=[self.points[i] for i in index], **arrays,
                       flange=None if self.flange is None else self.flange[index],
                       reachable=None if self.reachable is None else self.reachable[index], pose_order=None)

    def reachable_only(self) -> "ToolPicks":
        """The grasps reachable in the chosen pose, in the pose's order (best first there)."""
        return self.take(self.pose_order)

    def pose_first(self) -> "ToolPicks":
        """Every grasp, those reachable in the chosen pose first in the pose's order (what the ROS
        outputs hold, in the same order), then the others best first; as they are without a pose."""
        if self.pose_order is None:
            return self
        rest = np.setdiff1d(np.arange(len(self)), self.pose_order)  # ascending: the file's rank order
        return self.take(np.concatenate([self.pose_order, rest]))


@dataclass
class Picks:
    source: str                   # the grasp file
    cad_file: str
    frame: str                    # frame_id written into every output
    frame_description: str        # what that frame is, for comments and metadata
    pose: dict | None             # the chosen resting pose as stored, or None
    tools: list                   # ToolPicks, in file order

    @property
    def pose_id(self) -> str | None:
        return None if self.pose is None else str(self.pose["id"])


def find_pose(document: dict, pose_id: str, source: str) -> dict:
    """The resting pose ``pose_id`` of the grasp file; InputError naming the ids it has."""
    poses = document.get("poses")
    if not isinstance(poses, list) or not poses:
        raise InputError(f"has no resting poses, so there is no pose {pose_id} (plan it with resting poses)",
                         subject=source)
    for pose in poses:
        if isinstance(pose, dict) and str(pose.get("id")) == str(pose_id):
            return pose
    known = ", ".join(str(p.get("id")) for p in poses if isinstance(p, dict))
    raise InputError(f"no pose {pose_id}; it has: {known}", subject=source)


def _pose_up(pose: dict) -> np.ndarray:
    """World up in the part frame: the pose's ``up``, else the third row of its rotation."""
    up = pose.get("up")
    if up is None:
        up = np.asarray(pose["transform"], dtype=float)[2, :3]
    up = np.asarray(up, dtype=float)
    return up / np.linalg.norm(up)


def topic_names(names: list[str]) -> list[str]:
    """ROS name tokens ([a-z0-9_], not starting with a digit) for tool names, made unique by an index."""
    out, seen = [], {}
    for name in names:
        token = re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_") or "tool"
        if token[0].isdigit():
            token = "tool_" + token
        count = seen.get(token, 0)
        seen[token] = count + 1
        out.append(token if count == 0 else f"{token}_{count + 1}")
    return out


def _vec(entry: dict) -> list[float]:
    return [entry[k] for k in "xyz"]


def tool_spec(entry, source: str):
    """The ToolSpec of a grasp document's tool entry (``views.ToolGrasps``); InputError when it is none."""
    family = FAMILIES.get(entry.family)
    try:
        if family is None:
            raise ValueError(f"unknown family {entry.family!r}")
        return family.model_validate(entry.spec)
    except ValueError as error:
        first = str(error).splitlines()[0]
        raise InputError(f"{entry.key}: its tool is not a cadgrasp tool spec ({first})", subject=source) from None


def _tool_picks(entry, topic: str, source: str) -> ToolPicks:
    tool = tool_spec(entry, source)
    rows = {name: [] for name in ("tcp", "q", "pre_grasp", "retreat", "flange", "jaw", "pre_open", "fsf")}
    for grasp in entry.grasps:
        raw = grasp.raw
        missing = [f for f in _POSE_FIELDS if f not in raw]
        if missing:
            raise InputError(f"{entry.key}.{grasp.key} has no robot poses ({', '.join(missing)}): it was "
                             "planned by an older cadgrasp; plan the part again", subject=source)
        rows["tcp"].append(_vec(raw["tcp"]["position"]))
        rows["q"].append([raw["tcp"]["quaternion"][k] for k in "xyzw"])
        rows["pre_grasp"].append(_vec(raw["pre_grasp"]["position"]))
        rows["retreat"].append(_vec(raw["retreat"]["position"]))
        if "flange" in raw:
            rows["flange"].append(_vec(raw["flange"]["grasp"]["position"]))
        rows["jaw"].append(raw.get("grasp_opening_mm", np.nan))
        rows["pre_open"].append(raw.get("pre_grasp_opening_mm", np.nan))
        fsf = (raw.get("score_parts") or {}).get("force_safety_factor")
        rows["fsf"].append(np.nan if fsf is None else fsf)
    n = len(entry.grasps)
    q = np.asarray(rows["q"], dtype=float).reshape(n, 4)
    if n:
        q = quaternions_from_matrices(matrices_from_quaternions(q))  # normalised, w >= 0
    flange = np.asarray(rows["flange"], dtype=float).reshape(-1, 3) if len(rows["flange"]) == n and n else None
    return ToolPicks(
        key=entry.key, name=entry.name, family=entry.family, topic=topic, tool=tool,
        points=[g.key for g in entry.grasps], rank=np.array([g.rank for g in entry.grasps], dtype=np.int64),
        score=np.array([g.score for g in entry.grasps], dtype=float),
        force_safety_factor=np.asarray(rows["fsf"], dtype=float),
        tcp=np.asarray(rows["tcp"], dtype=float).reshape(n, 3), quaternions=q,
        pre_grasp=np.asarray(rows["pre_grasp"], dtype=float).reshape(n, 3),
        retreat=np.asarray(rows["retreat"], dtype=float).reshape(n, 3), flange=flange,
        jaw_width_mm=np.asarray(rows["jaw"], dtype=float), pre_grasp_opening_mm=np.asarray(rows["pre_open"], dtype=float),
        reachable=None)


def _in_pose(picks: ToolPicks, pose: dict) -> ToolPicks:
    """Retreat along the pose's world up (as far as the file's retreat lies from its TCP) and mark
    the grasps the pose lists as reachable."""
    distance = np.linalg.norm(picks.retreat - picks.tcp, axis=1)
    retreat = retreat_positions(picks.tcp, picks.tool_z, distance, _pose_up(pose))
    index = {p: i for i, p in enumerate(picks.points)}
    order = np.array([index[p] for p in (pose.get("reachable") or {}).get(picks.key, []) if p in index],
                     dtype=np.int64)
    reachable = np.zeros(len(picks), dtype=bool)
    reachable[order] = True
    return replace(picks, retreat=retreat, reachable=reachable, pose_order=order)


def _to_world(picks: ToolPicks, transform: np.ndarray) -> ToolPicks:
    rotation, shift = transform[:3, :3], transform[:3, 3]

    def move(p):
        return None if p is None else p @ rotation.T + shift

    quaternions = picks.quaternions
    if len(picks):
        quaternions = quaternions_from_matrices(rotation @ matrices_from_quaternions(quaternions))
    return replace(picks, tcp=move(picks.tcp), pre_grasp=move(picks.pre_grasp), retreat=move(picks.retreat),
                   flange=move(picks.flange), quaternions=quaternions)


def read_picks(document: dict, source: str, pose_id: str | None = None, tools: list[str] | None = None,
               frame: str | None = None, world: bool = False) -> Picks:
    """The picks of a checked grasp document (``source`` names it in errors and outputs).

    ``pose_id``: a resting pose's id (retreat along its up, reachability); ``tools``: names or
    tool_K keys to keep (``--tool``); ``frame``: the frame_id to write (default ``part``, or
    ``world`` with ``world=True``, which needs a pose)."""
    pose = None if pose_id is None else find_pose(document, pose_id, source)
    if world and pose is None:
        raise InputError("--world needs --pose K: the world frame is that of a resting pose")
    cad = str(document.get("cad_file_path", ""))
    if world:
        transform = np.asarray(pose["transform"], dtype=float)
        if transform.shape != (4, 4) or not np.all(np.isfinite(transform)):
            raise InputError(f"pose {pose_id}: transform is not a 4 x 4 matrix", subject=source)
        description = f"world frame of resting pose {pose_id} of {cad}: support plane z = 0, +Z up"
    else:
        description = f"STEP file frame of {cad}"
    sets = tool_grasps(document)
    topics = dict(zip((s.key for s in sets), topic_names([s.name for s in sets])))
    out = []
    for entry in select_tools(sets, tools):
        picks = _tool_picks(entry, topics[entry.key], source)
        if pose is not None:
            picks = _in_pose(picks, pose)
        if world:
            picks = _to_world(picks, transform)
        out.append(picks)
    return Picks(source=source, cad_file=cad, frame=frame or ("world" if world else "part"),
                 frame_description=description, pose=pose, tools=out)
