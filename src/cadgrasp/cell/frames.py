"""Rigid transforms of the cell: poses from a scene file, a camera or a resting pose, as 4 x 4 matrices.

A pose maps a local frame into the scene frame (mm): ``scene = R local + t``. A quaternion is
(x, y, z, w); files round their numbers, so one whose norm is within ``QUATERNION_TOLERANCE`` of 1
is normalised, and any other is refused (it is no rotation). A 4 x 4 matrix must be rigid: its
rotation orthonormal within ``ROTATION_TOLERANCE`` with determinant +1 (no mirror, no scale), its
last row 0, 0, 0, 1.
"""
from __future__ import annotations

import json
import math
import os

import numpy as np

from cadgrasp.core.frames import matrices_from_quaternions, quaternions_from_matrices

QUATERNION_TOLERANCE = 1e-3
ROTATION_TOLERANCE = 1e-6


def rigid_from_pose(position, quaternion) -> np.ndarray:
    """(4, 4) from a position [x, y, z] mm and a unit quaternion [x, y, z, w]; ValueError otherwise."""
    p = np.asarray(position, dtype=float).reshape(-1)
    q = np.asarray(quaternion, dtype=float).reshape(-1)
    if p.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise ValueError("a pose needs a finite position [x, y, z] and quaternion [x, y, z, w]")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise ValueError(f"quaternion {q.tolist()} has norm {norm:.6g}, not 1: it is not a rotation")
    matrix = np.eye(4)
    matrix[:3, :3] = matrices_from_quaternions(q / norm)[0]
    matrix[:3, 3] = p
    return matrix


def check_rigid(matrix) -> np.ndarray:
    """``matrix`` as a (4, 4) float array; ValueError naming what makes it no rigid transform."""
    m = np.asarray(matrix, dtype=float)
    if m.shape != (4, 4):
        raise ValueError(f"a pose matrix is 4 x 4, got shape {' x '.join(map(str, m.shape))}")
    if not np.all(np.isfinite(m)):
        raise ValueError("the pose matrix holds a non-finite number")
    if np.abs(m[3] - (0.0, 0.0, 0.0, 1.0)).max() > ROTATION_TOLERANCE:
        raise ValueError(f"the pose matrix's last row is {m[3].tolist()}, not [0, 0, 0, 1]")
    rotation = m[:3, :3]
    error = float(np.abs(rotation.T @ rotation - np.eye(3)).max())
    if error > ROTATION_TOLERANCE:
        raise ValueError(f"the pose matrix's rotation is not orthonormal (R^T R differs from I by {error:.3g}): "
                         "not a rigid transform")
    if np.linalg.det(rotation) < 0:
        raise ValueError("the pose matrix's rotation is a mirror (determinant -1): not a rigid transform")
    return m


def inverse(matrix: np.ndarray) -> np.ndarray:
    """The inverse of a rigid (4, 4) transform."""
    out = np.eye(4)
    out[:3, :3] = matrix[:3, :3].T
    out[:3, 3] = -matrix[:3, :3].T @ matrix[:3, 3]
    return out


def placed_on(at_text: str, transform: np.ndarray) -> np.ndarray:
    """A resting pose's ``transform`` (part -> support frame, support at z = 0) turned by ``yaw``
    deg about +Z and moved to x, y, z mm (``at_text`` "x,y,z,yaw")."""
    values = _numbers(at_text)
    if len(values) != 4:
        raise ValueError(f"--at expects x,y,z,yaw (mm, mm, mm, deg), got {at_text!r}")
    x, y, z, yaw = values
    c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    place = np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, z], [0.0, 0.0, 0.0, 1.0]])
    return place @ check_rigid(transform)


def _numbers(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise ValueError(f"expected numbers, got {text!r}") from None
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"expected finite numbers, got {text!r}")
    return values


def _pose_json(value) -> np.ndarray:
    if isinstance(value, dict) and "position" in value and "quaternion" in value:
        q = value["quaternion"]
        if isinstance(q, dict):
            q = [q.get(k) for k in "xyzw"]
        p = value["position"]
        if isinstance(p, dict):
            p = [p.get(k) for k in "xyz"]
        return rigid_from_pose(p, q)
    return check_rigid(value)


def parse_part_pose(text: str, resting: dict | None = None, at: str | None = None) -> tuple[np.ndarray, str]:
    """(4, 4) part -> scene, and how it was given, from ``--part-pose``: 16 numbers (a 4 x 4 matrix,
    row by row), 7 numbers x,y,z,qx,qy,qz,qw, a JSON file holding either (a nested 4 x 4 list or
    {"position", "quaternion"}), or a resting pose id of the grasp file (``resting``: id -> 4 x 4
    transform) placed with ``at`` "x,y,z,yaw". ValueError for anything else."""
    text = str(text).strip()
    if resting is not None and text in resting:
        if at is None:
            raise ValueError(f"--part-pose {text} is a resting pose of the grasp file: give --at x,y,z,yaw "
                             "(where its support point goes and its turn about +Z)")
        return placed_on(at, np.asarray(resting[text], dtype=float)), f"resting pose {text} at {at}"
    if at is not None:
        raise ValueError("--at places a resting pose: give --part-pose a resting pose id of the grasp file")
    if os.path.isfile(text):
        try:
            with open(text, encoding="utf-8") as handle:
                return _pose_json(json.load(handle)), f"from {text}"
        except json.JSONDecodeError as error:
            raise ValueError(f"{text}: is not valid JSON ({error})") from None
    if not any(ch.isdigit() for ch in text):
        known = ", ".join(resting) if resting else "none"
        raise ValueError(f"--part-pose {text!r} is neither numbers, a file nor a resting pose id (the grasp "
                         f"file's: {known})")
    values = _numbers(text)
    if len(values) == 16:
        return check_rigid(np.reshape(values, (4, 4))), "4 x 4 matrix"
    if len(values) == 7:
        return rigid_from_pose(values[:3], values[3:]), "x,y,z,qx,qy,qz,qw"
    raise ValueError(f"--part-pose expects 16 numbers (4 x 4, row by row) or 7 (x,y,z,qx,qy,qz,qw), got "
                     f"{len(values)}")


def pose_fields(position, rotation) -> dict:
    """The grasp file's pose layout: {"position": {x, y, z}, "quaternion": {x, y, z, w}}, w >= 0."""
    q = quaternions_from_matrices(np.asarray(rotation, dtype=float).reshape(1, 3, 3))[0]
    return {"position": {k: float(v) + 0.0 for k, v in zip("xyz", position)},
            "quaternion": {k: float(v) + 0.0 for k, v in zip("xyzw", q)}}
