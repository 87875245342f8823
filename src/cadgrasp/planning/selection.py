"""Automated tool selection: which of the given tools should pick this part, and why not the others.

A tool qualifies when at least one of its grasps holds the part: force safety factor >= S (or the
tool has no force rating), peel torque within the rating, and a positional margin > 0 mm (a grasp
that fits only exactly fails as soon as the robot misses by a fraction of a mm). Qualifying tools
are ranked by their best qualifying grasp's score, then by how many distinct approach directions
(approach normals clustered at ``angle_deg``) they can pick from, then by name. Every other tool
gets a plain reason, derived from the counts of samples each filter removed (GraspSet.rejected).

The result is a JSON-ready dict (no NaN: unknown numbers are None); ``to_document(selection=...)``
writes it as the grasp file's ``tool_selection`` section.
"""
from __future__ import annotations

import math

import numpy as np

from cadgrasp.planning.cluster import dbscan_labels
from cadgrasp.families import family
from cadgrasp.core.physics import required_force_n

QUALIFIES, REJECTED = "qualifies", "rejected"


def _finite(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def count_directions(approach: np.ndarray, angle_deg: float) -> int:
    """Number of clusters of approach directions (DBSCAN on unit vectors, angle threshold)."""
    if len(approach) == 0:
        return 0
    unique = np.unique(np.round(approach, 9), axis=0)
    chord = 2.0 * np.sin(np.radians(angle_deg) / 2.0)
    return int(len(np.unique(dbscan_labels(unique, chord))))


def qualifying_mask(grasp_set, safety_factor: float) -> np.ndarray:
    """Grasps that meet force (or have no force rating) and torque, with margin > 0."""
    n = len(grasp_set)
    parts = grasp_set.score_parts
    sf = np.asarray(parts.get("force_safety_factor", np.full(n, np.nan)), dtype=float)
    force_ok = np.isnan(sf) | (sf >= safety_factor - 1e-9)
    torque_ok = np.ones(n, dtype=bool)
    if getattr(grasp_set.tool, "rated_torque_nm", None) is not None and "torque_ratio" in parts:
        torque_ok = np.asarray(parts["torque_ratio"]) <= 1.0 + 1e-9
    if "margin_mm" not in parts:  # a family that measures no margin is not held to one
        return force_ok & torque_ok
    return force_ok & torque_ok & (np.asarray(parts["margin_mm"], dtype=float) > 0)


def _reason(grasp_set, part, options) -> str:
    """Why a tool does not qualify, in plain words, from the filter counts."""
    tool, rejected = grasp_set.tool, grasp_set.rejected
    n = grasp_set.n_samples
    if n == 0:
        return "the part has no surface samples"
    if len(grasp_set):
        return "no grasp with positional margin > 0 mm: each fails if the tool lands slightly off"
    if rejected.get("payload", 0):
        return f"too heavy: part {part.mass_kg:.2f} kg > max payload {getattr(tool, 'max_payload_kg', 0):g} kg"
    geometry = sum(v for k, v in rejected.items() if k not in ("torque", "force", "payload"))
    if geometry >= n:
        return family(tool.family).no_geometry_reason(tool, part)
    rated = getattr(tool, "rated_force_n", None)
    required = required_force_n(part.mass, options.acceleration, options.safety_factor)
    force_text = (f"force: holds {rated:g} N, needs {required:.1f} N (m (g + a) S, S = {options.safety_factor:g})"
                  if rated is not None else f"force: the vacuum force falls short of {required:.1f} N")
    if rated is not None and rated < required:  # a fixed rating fails everywhere: nothing else matters
        return force_text
    torque = getattr(tool, "rated_torque_nm", None)
    torque_text = f"peel torque over the rated {torque:g} N*m" if torque is not None else "peel torque too high"
    reasons = []
    if rejected.get("force", 0) and rejected.get("torque", 0):
        reasons.append(f"wherever it fits, {torque_text} or {force_text}")
    elif rejected.get("force", 0):
        reasons.append(force_text + " wherever it fits")
    elif rejected.get("torque", 0):
        reasons.append(torque_text + " wherever it fits")
    return "; ".join(reasons) or "no grasp passed every filter"


def select_tools(result, angle_deg: float | None = None) -> dict:
    """Rank the tools of a PlanResult for its part (see the module doc). JSON-ready."""
    part, options = result.part, result.options
    angle = options.normal_angle_deg if angle_deg is None else angle_deg
    rows = []
    for index, grasp_set in enumerate(result.grasp_sets):
        tool = grasp_set.tool
        ok = qualifying_mask(grasp_set, options.safety_factor)
        pool = np.flatnonzero(ok) if ok.any() else np.arange(len(grasp_set))
        parts = grasp_set.score_parts
        row = {"tool": tool.name, "family": tool.family, "tool_index": index, "grasps": len(grasp_set),
               "qualifying_grasps": int(ok.sum()), "verdict": QUALIFIES if ok.any() else REJECTED,
               "rank": None, "best_score": None, "best_force_safety_factor": None, "best_torque_ratio": None,
               "best_margin_mm": None, "directions": count_directions(grasp_set.approach[ok], angle),
               "reason": None}
        if len(pool):
            best = pool[np.argmax(np.round(grasp_set.score[pool], 9))]
            row["best_score"] = _finite(grasp_set.score[best])
            row["best_grasp"] = int(best)
            for key, name, pick in (("best_force_safety_factor", "force_safety_factor", np.nanmax),
                                    ("best_torque_ratio", "torque_ratio", np.nanmin),
                                    ("best_margin_mm", "margin_mm", np.nanmax)):
                if name not in parts:  # a family that does not measure it
                    continue
                values = np.asarray(parts[name], dtype=float)[pool]
                row[key] = _finite(pick(values)) if len(values) and not np.isnan(values).all() else None
        if not ok.any():
            row["reason"] = _reason(grasp_set, part, options)
        rows.append(row)
    qualifying = sorted((r for r in rows if r["verdict"] == QUALIFIES),
                        key=lambda r: (-round(r["best_score"], 9), -r["directions"], r["tool"]))
    for rank, row in enumerate(qualifying, start=1):
        row["rank"] = rank
    ordered = qualifying + [r for r in rows if r["verdict"] != QUALIFIES]
    if qualifying:
        top = qualifying[0]
        summary = (f"{top['tool']} is the best of {len(rows)} tools for this part "
                   f"({len(qualifying)} {'qualifies' if len(qualifying) == 1 else 'qualify'})"
                   if len(rows) > 1 else f"{top['tool']} qualifies for this part")
    else:
        summary = f"No tool in the set can hold this part ({part.mass_kg:.2f} kg): " + "; ".join(
            f"{r['tool']}: {r['reason']}" for r in rows)
    return {
        "recommended": qualifying[0]["tool"] if qualifying else None,
        "summary": summary,
        "criteria": {"safety_factor": options.safety_factor, "acceleration": options.acceleration,
                     "required_force": required_force_n(part.mass, options.acceleration, options.safety_factor),
                     "part_mass_kg": part.mass_kg, "direction_angle_deg": angle,
                     "rule": "qualifies: >= 1 grasp with force safety factor >= S (or no force rating), "
                             "peel torque <= rated torque, margin > 0 mm; ranked by best qualifying score, "
                             "then distinct approach directions"},
        "tools": ordered,
    }
