"""Robot targets for every grasp: the TCP with the tool axis into the part, pre-grasp and retreat.

The grasp file's tool frame follows the thesis: +Z is the outward surface normal n (from the part
toward the tool), +X the foam pad's width or the gripper's closing axis. A robot controller (and ROS,
REP 103) wants the tool frame the other way round, its +Z pointing along the approach INTO the part.
The TCP frame is the grasp frame turned half a turn about its +X: +X unchanged, +Y = -Y, +Z = -n.

* ``tcp`` lies ``tool.tcp_press_mm()`` below the contact point along the approach (a foam pad or a
  cup lip is pressed that far so it seals; a gripper's TCP is the midpoint between its contacts);
* ``pre_grasp`` is the TCP backed off by the approach distance along -Z (out of the part);
* ``retreat`` is the TCP lifted by the retreat distance along world up when the part's resting pose
  is known (``up``, in the part frame), else backed off along the approach like the pre-grasp;
* ``flange`` poses (tools with ``tcp_offset_mm``) lie that far behind each TCP pose along -Z.

Every pose keeps the TCP's orientation: the tool moves straight in and out without turning.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.core.frames import matrices_from_quaternions, quaternions_from_matrices
from cadgrasp.core.numbers import DECIMALS, UNIT_DECIMALS, clean

#: Default distances (mm) of the pre-grasp and the retreat from the TCP.
APPROACH_MM = 50.0
RETREAT_MM = 50.0

#: Columns of a grasp-frame rotation times these give the TCP frame: a half turn about +X.
_HALF_TURN_X = np.array([1.0, -1.0, -1.0])


def tcp_rotations(grasp_rotations: np.ndarray) -> np.ndarray:
    """(n, 3, 3) TCP frames (columns x, y, z in the part frame) from (n, 3, 3) grasp frames."""
    return np.asarray(grasp_rotations, dtype=float) * _HALF_TURN_X


@dataclass
class RobotTargets:
    """Targets of n grasps of one tool, part frame. Positions (n, 3) mm; ``quaternions`` (n, 4)
    (x, y, z, w), w >= 0, rotate the TCP frame into the part frame and hold for every pose."""

    tcp: np.ndarray
    quaternions: np.ndarray
    pre_grasp: np.ndarray
    retreat: np.ndarray
    flange: dict | None = None                   # {"grasp", "pre_grasp", "retreat"}: (n, 3) mm each
    pre_grasp_opening_mm: np.ndarray | None = None
    grasp_opening_mm: np.ndarray | None = None

    @property
    def tool_z(self) -> np.ndarray:
        """(n, 3) unit approach axes, into the part."""
        return matrices_from_quaternions(self.quaternions)[:, :, 2] if len(self.tcp) else np.zeros((0, 3))


def robot_targets(tool, positions: np.ndarray, quaternions: np.ndarray, jaw_width_mm: np.ndarray | None = None,
                  approach_mm: float = APPROACH_MM, retreat_mm: float = RETREAT_MM,
                  up: np.ndarray | None = None) -> RobotTargets:
    """Targets for grasps at ``positions`` (n, 3) mm with grasp-frame ``quaternions`` (n, 4) (the
    grasp file's convention), for ``tool`` (a ToolSpec). ``jaw_width_mm`` (n,) for jawed tools;
    ``up`` (3,) world up in the part frame when the resting pose is known."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    rotation = tcp_rotations(matrices_from_quaternions(quaternions)) if len(positions) else np.zeros((0, 3, 3))
    z = rotation[:, :, 2]
    tcp = positions + tool.tcp_press_mm() * z
    pre_grasp = tcp - approach_mm * z
    retreat = retreat_positions(tcp, z, retreat_mm, up)
    targets = RobotTargets(tcp=tcp, quaternions=quaternions_from_matrices(rotation) if len(tcp) else
                           np.zeros((0, 4)), pre_grasp=pre_grasp, retreat=retreat)
    if tool.tcp_offset_mm is not None:
        back = tool.tcp_offset_mm * z
        targets.flange = {"grasp": tcp - back, "pre_grasp": pre_grasp - back, "retreat": retreat - back}
    if jaw_width_mm is not None:
        openings = tool.openings_mm(jaw_width_mm)
        if openings is not None:
            targets.pre_grasp_opening_mm, targets.grasp_opening_mm = openings
    return targets


def transformed(targets: RobotTargets, matrix: np.ndarray) -> RobotTargets:
    """The same targets in another frame: ``matrix`` (4, 4) rigid, their frame -> the new one."""
    rotation, shift = np.asarray(matrix, dtype=float)[:3, :3], np.asarray(matrix, dtype=float)[:3, 3]

    def move(points):
        return np.asarray(points, dtype=float).reshape(-1, 3) @ rotation.T + shift

    quaternions = targets.quaternions
    if len(targets.tcp):
        quaternions = quaternions_from_matrices(rotation @ matrices_from_quaternions(quaternions))
    flange = None if targets.flange is None else {name: move(p) for name, p in targets.flange.items()}
    return RobotTargets(tcp=move(targets.tcp), quaternions=quaternions, pre_grasp=move(targets.pre_grasp),
                        retreat=move(targets.retreat), flange=flange, pre_grasp_opening_mm=targets.pre_grasp_opening_mm,
                        grasp_opening_mm=targets.grasp_opening_mm)


def retreat_positions(tcp: np.ndarray, tool_z: np.ndarray, distance_mm, up: np.ndarray | None = None) -> np.ndarray:
    """(n, 3) mm: ``distance_mm`` (scalar or (n,)) from each TCP along ``up`` (3,) (normalised), or
    against the approach axis ``tool_z`` (n, 3) without one."""
    distance = np.asarray(distance_mm, dtype=float).reshape(-1, 1)
    if up is None:
        return tcp - distance * tool_z
    up = np.asarray(up, dtype=float)
    return tcp + distance * (up / np.linalg.norm(up))


def _floats(values, names: str, decimals: int = DECIMALS) -> dict:
    return {k: clean(v, decimals) for k, v in zip(names, values)}


def _pose(position, quaternion) -> dict:
    return {"position": _floats(position, "xyz"), "quaternion": _floats(quaternion, "xyzw", UNIT_DECIMALS)}


def point_fields(targets: RobotTargets, k: int) -> dict:
    """The grasp file's robot fields of grasp k (see docs/robot-formats.md and the schema)."""
    q = targets.quaternions[k]
    fields = {"tcp": _pose(targets.tcp[k], q), "pre_grasp": _pose(targets.pre_grasp[k], q),
              "retreat": _pose(targets.retreat[k], q)}
    if targets.grasp_opening_mm is not None:
        fields["pre_grasp_opening_mm"] = clean(targets.pre_grasp_opening_mm[k])
        fields["grasp_opening_mm"] = clean(targets.grasp_opening_mm[k])
    if targets.flange is not None:
        fields["flange"] = {name: _pose(p[k], q) for name, p in targets.flange.items()}
    return fields


def grasp_set_targets(grasp_set, approach_mm: float = APPROACH_MM, retreat_mm: float = RETREAT_MM) -> RobotTargets:
    """Targets of a planned GraspSet (part frame, retreat along the approach: no pose chosen)."""
    return robot_targets(grasp_set.tool, grasp_set.positions, grasp_set.quaternions,
                         grasp_set.extras.get("jaw_width"), approach_mm, retreat_mm)
