"""A pick's answer as the JSON document ``cadgrasp pick`` writes, and as the ``export.picks.Picks``
the CSV and ROS 2 writers read (docs/pick.md lists every field)."""
from __future__ import annotations

import os

import numpy as np

from cadgrasp import __version__
from cadgrasp.cell.frames import inverse, pose_fields
from cadgrasp.cell.picking import CLEARANCE_CAP_MM, RULES, PickAnswer

ANSWER_VERSION = "1.0"


def _frame_description(answer: PickAnswer) -> str:
    return (f"robot base frame of {os.path.basename(answer.scene_file)} (the scene's 'base' pose); mm, "
            "tool +Z into the part")


def pick_fields(answer: PickAnswer, rank: int) -> dict:
    """One pick of the answer as the document lists it."""
    from cadgrasp.export.robot import point_fields

    p = answer.picks[rank]
    return {"rank": rank, "tool": p.set.name, "tool_key": p.set.key, "family": p.set.family,
            "point": f"{p.set.key}.{p.set.points[p.index]}", "score": p.score, "tilt_deg": p.tilt_deg,
            "clearance_mm": p.clearance_mm, **point_fields(p.targets, p.row)}


def to_document(answer: PickAnswer) -> dict:
    """The answer as JSON-ready data (docs/pick.md)."""
    base_from_part = inverse(answer.base) @ answer.part_pose
    options = answer.options
    return {
        "schema_version": ANSWER_VERSION, "generator": f"cadgrasp {__version__}",
        "grasp_file": answer.grasp_file, "scene_file": answer.scene_file, "part_file": answer.part_file,
        "frame": options.frame, "frame_description": _frame_description(answer),
        "part_pose": {"scene": pose_fields(answer.part_pose[:3, 3], answer.part_pose[:3, :3]),
                      "base": pose_fields(base_from_part[:3, 3], base_from_part[:3, :3])},
        "options": {"max_tilt_deg": options.max_tilt_deg, "clearance_mm": options.clearance_mm,
                    "retreat": options.retreat, "tools": list(options.tools) if options.tools else None,
                    "top": options.top, "safety_factor": options.safety_factor, "acceleration": options.acceleration,
                    "min_robustness": options.min_robustness,
                    "clearance_cap_mm": CLEARANCE_CAP_MM},
        "considered": answer.considered,
        "picks": [pick_fields(answer, k) for k in range(len(answer.picks))],
        "refused": {rule: answer.refused[rule] for rule in RULES},
        "summary": answer.summary(),
        "warnings": list(answer.warnings),
        "timings_s": {k: round(v, 6) for k, v in answer.timings_s.items()},
    }


def to_picks(answer: PickAnswer):
    """The answer as ``export.picks.Picks`` (one ToolPicks per tool with picks, in the order of their
    best pick; ``rank`` is the pick's rank in the whole answer), for ``export.csv`` and ``export.ros2``."""
    from cadgrasp.export.picks import Picks, ToolPicks

    by_tool: dict = {}
    for rank, p in enumerate(answer.picks):
        by_tool.setdefault(p.set.key, []).append((rank, p))
    tools = []
    for rows in by_tool.values():
        entry = rows[0][1].set
        targets, at = rows[0][1].targets, np.array([p.row for _, p in rows], dtype=np.int64)
        fsf = entry.grasps.score_parts["force_safety_factor"]
        nan = np.full(len(rows), np.nan)
        tools.append(ToolPicks(
            key=entry.key, name=entry.name, family=entry.family, topic=entry.topic, tool=entry.tool,
            points=[entry.points[p.index] for _, p in rows], rank=np.array([r for r, _ in rows], dtype=np.int64),
            score=np.array([p.score for _, p in rows]), force_safety_factor=np.array([fsf[p.index] for _, p in rows]),
            tcp=targets.tcp[at], quaternions=targets.quaternions[at], pre_grasp=targets.pre_grasp[at],
            retreat=targets.retreat[at], flange=None if targets.flange is None else targets.flange["grasp"][at],
            jaw_width_mm=nan if targets.grasp_opening_mm is None else targets.grasp_opening_mm[at],
            pre_grasp_opening_mm=nan if targets.pre_grasp_opening_mm is None else targets.pre_grasp_opening_mm[at],
            reachable=None))
    return Picks(source=answer.grasp_file, cad_file=answer.part_file, frame=answer.options.frame,
                 frame_description=_frame_description(answer), pose=None, tools=tools)
