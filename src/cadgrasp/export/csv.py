"""One CSV row per grasp, for cell software and robot programs (docs/robot-formats.md documents every column).

Lengths stay in mm (what teach pendants show); the orientation is given twice, as a quaternion and
as a rotation vector in rad (axis times angle, what UR controllers take as ``p[x, y, z, rx, ry, rz]``).
"""
from __future__ import annotations

import csv
import io

import numpy as np

from cadgrasp.core.numbers import DECIMALS, UNIT_DECIMALS, clean
from cadgrasp.io.atomic import write_text_atomic
from cadgrasp.export.picks import Picks

COLUMNS = [
    "tool", "tool_key", "family", "rank", "point", "frame", "pose", "reachable",
    "tcp_x_mm", "tcp_y_mm", "tcp_z_mm", "qx", "qy", "qz", "qw", "rx_rad", "ry_rad", "rz_rad",
    "pre_grasp_x_mm", "pre_grasp_y_mm", "pre_grasp_z_mm", "retreat_x_mm", "retreat_y_mm", "retreat_z_mm",
    "flange_x_mm", "flange_y_mm", "flange_z_mm",
    "score", "force_safety_factor", "jaw_width_mm", "pre_grasp_opening_mm",
]


def rotation_vectors(quaternions: np.ndarray) -> np.ndarray:
    """(n, 3) rotation vectors, rad (unit axis x angle, angle in [0, pi]) of (n, 4) unit quaternions
    (x, y, z, w) with w >= 0."""
    q = np.asarray(quaternions, dtype=float).reshape(-1, 4)
    v, w = q[:, :3], q[:, 3]
    s = np.linalg.norm(v, axis=1)
    angle = 2.0 * np.arctan2(s, w)
    # angle / sin(angle / 2) -> 2 as the angle goes to 0: the small-angle limit, no division by zero.
    factor = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0)
    return v * factor[:, None]


def _fmt(value, decimals: int = DECIMALS) -> str:
    """A number rounded as ``core.numbers`` says, written positionally with the digits it needs
    (``8``, ``0.05``, ``-12.345678``); empty when not given."""
    value = clean(value, decimals)
    return "" if value is None else np.format_float_positional(value, trim="-")


def to_csv(picks: Picks) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)
    for tool in (t.pose_first() for t in picks.tools):  # with a pose, in the pose's order, as the ROS outputs
        rotvec = rotation_vectors(tool.quaternions)
        for i in range(len(tool)):
            reachable = "" if tool.reachable is None else ("yes" if tool.reachable[i] else "no")
            flange = tool.flange[i] if tool.flange is not None else (None, None, None)
            writer.writerow([
                tool.name, tool.key, tool.family, int(tool.rank[i]), tool.points[i], picks.frame,
                picks.pose_id or "", reachable,
                *map(_fmt, tool.tcp[i]), *(_fmt(v, UNIT_DECIMALS) for v in tool.quaternions[i]),
                *(_fmt(v, UNIT_DECIMALS) for v in rotvec[i]),
                *map(_fmt, tool.pre_grasp[i]), *map(_fmt, tool.retreat[i]), *map(_fmt, flange),
                _fmt(tool.score[i]), _fmt(tool.force_safety_factor[i]), _fmt(tool.jaw_width_mm[i]),
                _fmt(tool.pre_grasp_opening_mm[i]),
            ])
    return buffer.getvalue()


def write_csv(picks: Picks, path: str) -> str:
    return write_text_atomic(path, to_csv(picks), suffix=".csv")
