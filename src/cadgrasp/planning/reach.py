"""Reachability: which planned grasps a robot can make from above while the part lies in a pose.

A grasp is reachable in a pose (``poses.RestingPose``) when, after the pose's part-to-world transform,

1. its approach (tool +Z, from the part toward the tool) is within ``max_tilt_deg`` of world up;
2. no contact is on the support: every contact point is more than ``SUPPORT_CLEARANCE_MM`` above
   world z = 0 (a grasp on a face lying on the support, or at its foot on a curved face);
3. the tool clears the support: every point of the tool's swept volume (``ToolSpec.swept_points``,
   each family's own: cup or pad swept back its body length; fingers at the pre-grasp opening and
   the palm) is at least ``SUPPORT_CLEARANCE_MM`` above it;
4. it holds the part as it lies: lifted along world up with gravity along the pose's down, the
   family's load model (``Family.holding``, the statics of ``core.statics``: pull, shear and peel
   on a lip; closing-axis share, friction and twist on a gripper's pads) with the plan's safety
   factor and acceleration passes;
5. it is robust: at least ``min_robustness`` of its perturbed placements pass (``planning.robust``;
   a family without the score part ``robustness`` is not held to it).

Inside a pose grasps are ranked by score, ties by the smaller tilt. Each unreachable grasp is counted
under the first rule it breaks, for the per-pose tool-selection verdict (its ``unreachable`` counts,
and ``load_reason``: the load check's words for the grasp that comes nearest to holding).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from cadgrasp.core import statics
from cadgrasp.families import family
from cadgrasp.geometry import poses as resting

#: Tool and contacts keep this far (mm) above the support plane.
SUPPORT_CLEARANCE_MM = 1.0
REACHABLE, TILTED, ON_SUPPORT, TOUCHES_SUPPORT, LOAD, FRAGILE = 0, 1, 2, 3, 4, 5
#: Names of the rules in the per-pose tool selection's ``unreachable`` counts, by code.
RULE_NAMES = {TILTED: "tilted", ON_SUPPORT: "on_support", TOUCHES_SUPPORT: "touches_support", LOAD: "load",
              FRAGILE: "robustness"}


@dataclass
class PoseReach:
    """One pose and, per tool (in the order of the plan's grasp sets): ``order`` the reachable grasp
    indices best first, ``tilt_deg`` (K,) every grasp's approach angle from world up (deg), ``why``
    (K,) int the first rule each grasp breaks (``REACHABLE`` when none) and ``holding`` the load
    check in this pose (a ``core.statics.Holding`` of (K,) arrays, or None: the family has none)."""

    pose: resting.RestingPose
    order: list = field(default_factory=list)
    tilt_deg: list = field(default_factory=list)
    why: list = field(default_factory=list)
    holding: list = field(default_factory=list)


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


def pose_holding(part, grasps, poses: list, options) -> list:
    """Per pose, the load check of every grasp of one GraspSet (``Family.holding``, all poses in one
    call): a list of ``core.statics.Holding`` with (K,) arrays, or of None for a family without one."""
    if not poses or len(grasps) == 0:
        return [None] * len(poses)
    downs = -np.array([pose.up for pose in poses], dtype=float)
    held = family(grasps.tool.family).holding(part, grasps, downs, options)
    if held is None:
        return [None] * len(poses)
    return [statics.Holding(*(getattr(held, name)[:, p] for name in statics.Holding.__dataclass_fields__))
            for p in range(len(poses))]


def reach(part, grasp_sets, options, poses: list | None = None) -> list[PoseReach]:
    """Every pose of the plan with its reachable grasps per tool. ``poses``: the part's
    ``resting_poses`` when made already, None makes them here."""
    poses = resting_poses(part, options) if poses is None else poses
    holdings = [pose_holding(part, grasps, poses, options) for grasps in grasp_sets]
    out = []
    for p, pose in enumerate(poses):
        entry = PoseReach(pose=pose)
        for grasps, holding in zip(grasp_sets, holdings):
            why, tilt = classify(grasps, pose, options.max_tilt_deg)
            if holding[p] is not None:
                why[(why == REACHABLE) & ~holding[p].ok] = LOAD
            if "robustness" in grasps.score_parts:
                fragile = np.asarray(grasps.score_parts["robustness"]) < options.min_robustness - 1e-9
                why[(why == REACHABLE) & fragile] = FRAGILE
            ok = np.flatnonzero(why == REACHABLE)
            entry.order.append(ok[np.lexsort((ok, np.round(tilt[ok], 9), -np.round(grasps.score[ok], 9)))])
            entry.tilt_deg.append(tilt)
            entry.why.append(why)
            entry.holding.append(holding[p])
        out.append(entry)
    return out


def unreachable_counts(why: np.ndarray) -> dict:
    """{rule name: grasps it removes} over one tool's grasps in one pose (every rule, 0 included)."""
    counts = np.bincount(np.asarray(why, dtype=np.int64), minlength=max(RULE_NAMES) + 1)
    return {name: int(counts[code]) for code, name in RULE_NAMES.items()}


def load_reason(grasps, holding, mask: np.ndarray) -> str | None:
    """``load as it lies: needs 23 N across the lip, holds 9 N`` for the grasp of ``mask`` (K,) bool
    that comes nearest to holding (least utilised), or None when ``mask`` holds none that fails it."""
    failing = np.flatnonzero(mask & ~holding.ok) if holding is not None else np.zeros(0, dtype=np.int64)
    if len(failing) == 0:
        return None
    k = failing[np.argmin(np.round(holding.utilisation[failing], 9))]
    words = family(grasps.tool.family).load_words()
    return "load as it lies: " + statics.describe(holding.limit[k], holding.need[k], holding.have[k], words)


def _unreachable_reason(why: np.ndarray, options, load_text: str | None = None) -> str:
    counts = np.bincount(why, minlength=max(RULE_NAMES) + 1)
    words = [(TILTED, f"approach more than {options.max_tilt_deg:g} deg from up"),
             (ON_SUPPORT, "contact on the support"),
             (TOUCHES_SUPPORT, f"tool within {SUPPORT_CLEARANCE_MM:g} mm of the support"),
             (LOAD, load_text or "load as it lies"),
             (FRAGILE, f"robustness under {options.min_robustness:g} (placement error {options.noise_mm:g} mm, "
                       f"{options.noise_deg:g} deg)")]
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
        grasps = result.grasp_sets[i]
        holding = qualifying_mask(grasps, result.options.safety_factor)
        row["unreachable"] = unreachable_counts(entry.why[i][holding])
        row["load_reason"] = load_reason(grasps, entry.holding[i], holding & (entry.why[i] == LOAD))
        if "best_grasp" in row:
            row["best_grasp"] = int(entry.order[i][row["best_grasp"]])
        if row["reason"] is None:
            continue
        if overall[i]["reason"] is not None:
            row["reason"] = overall[i]["reason"]
        else:
            row["reason"] = _unreachable_reason(entry.why[i][holding], result.options, row["load_reason"])
    qualifying = [row for row in chosen["tools"] if row["rank"] is not None]
    if qualifying:
        chosen["summary"] = (f"{qualifying[0]['tool']} is the best of {len(chosen['tools'])} tools for the part "
                             f"as it lies ({len(qualifying)} {'qualifies' if len(qualifying) == 1 else 'qualify'})")
    else:
        chosen["summary"] = "No tool in the set can pick the part as it lies: " + "; ".join(
            f"{row['tool']}: {row['reason']}" for row in chosen["tools"])
    chosen["criteria"]["max_tilt_deg"] = result.options.max_tilt_deg
    return chosen
