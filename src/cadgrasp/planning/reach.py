"""Reachability: which planned grasps a robot can make from above while the part lies in a pose.

A grasp is reachable in a pose (``poses.RestingPose``) when, after the pose's part-to-world transform,

1. its approach (tool +Z, from the part toward the tool) is within ``max_tilt_deg`` of world up;
2. no contact is on the support: every contact point is more than ``SUPPORT_CLEARANCE_MM`` above
   world z = 0 (a grasp on a face lying on the support, or at its foot on a curved face);
3. the tool clears the support: every point of the tool's swept volume (``ToolSpec.swept_points``,
   each family's own: cup or pad swept back its body length; fingers at the pre-grasp opening and
   the palm) is at least ``SUPPORT_CLEARANCE_MM`` above it.

Inside a pose grasps are ranked by score, ties by the smaller tilt. Each unreachable grasp is counted
under the first rule it breaks, for the per-pose tool-selection verdict.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from cadgrasp.geometry import poses as resting

#: Tool and contacts keep this far (mm) above the support plane.
SUPPORT_CLEARANCE_MM = 1.0
REACHABLE, TILTED, ON_SUPPORT, TOUCHES_SUPPORT = 0, 1, 2, 3


@dataclass
class PoseReach:
    """One pose and, per tool (in the order of the plan's grasp sets): ``order`` the reachable grasp
    indices best first, ``tilt_deg`` (K,) every grasp's approach angle from world up (deg) and
    ``why`` (K,) int the first rule each grasp breaks (``REACHABLE`` when none)."""

    pose: resting.RestingPose
    order: list = field(default_factory=list)
    tilt_deg: list = field(default_factory=list)
    why: list = field(default_factory=list)


def resting_poses(part, options) -> list:
    """The poses a plan is evaluated in: the stable ones, the one ``options.up`` gives, or none."""
    if options.up is not None:
        return [resting.pose_from_up(part, options.up)]
    if options.poses == "none":
        return []
    return resting.stable_poses(part)


def classify(grasps, pose, max_tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(why (K,) int, tilt (K,) deg) of every grasp of one GraspSet in one pose (module doc)."""
    n = len(grasps)
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    up_z = np.asarray(grasps.approach, dtype=float) @ pose.up
    tilt = np.degrees(np.arccos(np.clip(up_z, -1.0, 1.0)))
    contact_z = pose.to_world(grasps.tool.contact_points(grasps))[..., 2].min(axis=1)
    tool_z = pose.to_world(grasps.tool.swept_points(grasps))[..., 2].min(axis=1)
    why = np.full(n, REACHABLE)
    why[tool_z < SUPPORT_CLEARANCE_MM] = TOUCHES_SUPPORT
    why[contact_z <= SUPPORT_CLEARANCE_MM] = ON_SUPPORT
    why[tilt > max_tilt_deg + 1e-9] = TILTED
    return why, tilt


def reach(part, grasp_sets, options) -> list[PoseReach]:
    """Every pose of the plan with its reachable grasps per tool."""
    out = []
    for pose in resting_poses(part, options):
        entry = PoseReach(pose=pose)
        for grasps in grasp_sets:
            why, tilt = classify(grasps, pose, options.max_tilt_deg)
            ok = np.flatnonzero(why == REACHABLE)
            entry.order.append(ok[np.lexsort((ok, np.round(tilt[ok], 9), -np.round(grasps.score[ok], 9)))])
            entry.tilt_deg.append(tilt)
            entry.why.append(why)
        out.append(entry)
    return out


def _unreachable_reason(why: np.ndarray, max_tilt_deg: float) -> str:
    counts = np.bincount(why, minlength=4)
    words = [(TILTED, f"approach more than {max_tilt_deg:g} deg from up"),
             (ON_SUPPORT, "contact on the support"),
             (TOUCHES_SUPPORT, f"tool within {SUPPORT_CLEARANCE_MM:g} mm of the support")]
    detail = ", ".join(f"{counts[code]} {text}" for code, text in words if counts[code])
    return f"none of its {len(why)} holding grasps is reachable from above as the part lies ({detail})"


def select_in_pose(result, selection: dict, entry: PoseReach) -> dict:
    """The tool selection (``selection.select_tools``) over the grasps reachable in one pose.

    ``best_grasp`` indexes the tool's full point set. A tool rejected for the part whatever its pose
    keeps the part's reason; one that qualifies but has no holding grasp within reach says why not."""
    from cadgrasp.planning.selection import qualifying_mask, select_tools

    subsets = [grasps.take(order) for grasps, order in zip(result.grasp_sets, entry.order)]
    chosen = select_tools(SimpleNamespace(part=result.part, options=result.options, grasp_sets=subsets))
    overall = {row["tool_index"]: row for row in selection["tools"]}
    for row in chosen["tools"]:
        i = row["tool_index"]
        if "best_grasp" in row:
            row["best_grasp"] = int(entry.order[i][row["best_grasp"]])
        if row["reason"] is None:
            continue
        if overall[i]["reason"] is not None:
            row["reason"] = overall[i]["reason"]
        else:
            holding = qualifying_mask(result.grasp_sets[i], result.options.safety_factor)
            row["reason"] = _unreachable_reason(entry.why[i][holding], result.options.max_tilt_deg)
    qualifying = [row for row in chosen["tools"] if row["rank"] is not None]
    if qualifying:
        chosen["summary"] = (f"{qualifying[0]['tool']} is the best of {len(chosen['tools'])} tools for the part "
                             f"as it lies ({len(qualifying)} qualify)")
    else:
        chosen["summary"] = "No tool in the set can pick the part as it lies: " + "; ".join(
            f"{row['tool']}: {row['reason']}" for row in chosen["tools"])
    chosen["criteria"]["max_tilt_deg"] = result.options.max_tilt_deg
    return chosen
