"""``cadgrasp.pick``: the pick in Python, with the scene and the grasp file read once.

    import cadgrasp
    answer = cadgrasp.pick("part_grasps.json", "cell.json", part_pose)   # 4 x 4, part -> scene
    for p in answer.picks:
        print(p.set.name, p.score, p.targets.tcp[0])

A scene or grasp file given by path is read on first use and kept (keyed by its path, size and
modification time, at most ``CACHE_SIZE`` of each), so a cell program calling ``pick`` for every
camera frame pays for reading only once; ``load_scene`` and ``load_grasps`` return the read
objects for callers that keep them themselves.
"""
from __future__ import annotations

import os
from collections import OrderedDict

import numpy as np

from cadgrasp.cell.frames import check_rigid, parse_part_pose, rigid_from_pose
from cadgrasp.cell.grasps import GraspFile, read_grasps
from cadgrasp.cell.picking import PickAnswer, PickOptions
from cadgrasp.cell.picking import pick as _pick
from cadgrasp.cell.scene import Scene, read_scene
from cadgrasp.core.errors import InputError

CACHE_SIZE = 8
_scenes: OrderedDict = OrderedDict()
_grasp_files: OrderedDict = OrderedDict()


def _cached(cache: OrderedDict, key: tuple, make):
    try:
        stat = os.stat(key[0])
        stamp = (stat.st_size, stat.st_mtime_ns)
    except OSError:
        return make()  # the reader names the missing file
    full = key + stamp
    if full in cache:
        cache.move_to_end(full)
        return cache[full]
    value = make()
    cache[full] = value
    while len(cache) > CACHE_SIZE:
        cache.popitem(last=False)
    return value


def load_scene(path: str | os.PathLike) -> Scene:
    """The read scene of ``path`` (kept for the next call with the same unchanged file)."""
    path = os.fspath(path)
    return _cached(_scenes, (os.path.abspath(path),), lambda: read_scene(path))


def load_grasps(path: str | os.PathLike, part: str | None = None) -> GraspFile:
    """The read grasp file of ``path`` with its part (``part``: the STEP file, when not the one the
    grasp file names), kept like scenes."""
    path = os.fspath(path)
    return _cached(_grasp_files, (os.path.abspath(path), part), lambda: read_grasps(path, part))


def part_pose_matrix(part_pose, grasps: GraspFile, at: str | None = None) -> np.ndarray:
    """(4, 4) part -> scene from a 4 x 4 array, 7 numbers (x, y, z, qx, qy, qz, qw), the text
    ``--part-pose`` takes, or a resting pose id of the grasp file with ``at`` "x,y,z,yaw"."""
    try:
        if isinstance(part_pose, (str, int)) and not isinstance(part_pose, bool):
            return parse_part_pose(str(part_pose), grasps.resting, at)[0]
        values = np.asarray(part_pose, dtype=float)
        if values.shape == (7,):
            return rigid_from_pose(values[:3], values[3:])
        return check_rigid(values)
    except ValueError as error:
        raise InputError(f"part pose: {error}") from None


def pick(grasps, scene, part_pose, *, at: str | None = None, tools=None, top: int | None = None,
         max_tilt_deg: float = 60.0, clearance_mm: float = 2.0, retreat: str = "approach",
         safety_factor: float | None = None, acceleration: float | None = None, part: str | None = None,
         frame: str = "base", min_robustness: float | None = None) -> PickAnswer:
    """The ranked picks of a grasp file's grasps (``grasps``: a path or a ``load_grasps`` result) in
    a cell (``scene``: a path or a ``load_scene`` result) with the part at ``part_pose`` (see
    ``part_pose_matrix``), targets in the robot base frame (docs/pick.md). ``tools``: names or
    tool_K keys to choose among (None: all); the other options as ``cadgrasp pick`` takes them."""
    if not isinstance(grasps, GraspFile):
        grasps = load_grasps(grasps, part)
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    options = PickOptions(max_tilt_deg=float(max_tilt_deg), clearance_mm=float(clearance_mm), retreat=retreat,
                          tools=tuple(tools) if tools else None, top=top, safety_factor=safety_factor,
                          acceleration=acceleration, frame=frame, min_robustness=min_robustness)
    return _pick(grasps, scene, part_pose_matrix(part_pose, grasps, at), options)
