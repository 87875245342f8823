"""The load check of a pick: does each grasp hold the part in the pose it lies in (gravity along the
scene's down, the lift along the scene's up)?

One function, ``holds_in_pose``, answers it for the pick. It applies the plan's own load checks
(``families/loads.py``: the holding force against m (g + a) S, the peel torque against the tool's
rating, the payload), which model the pull along the tool axis and so do not depend on the pose,
from the figures the grasp file keeps for every grasp, scaled to the pick's safety factor and
acceleration:

* force: ``force_safety_factor x (g + a_plan) / (g + a) >= S`` (a tool without a force rating passes);
* torque: ``max_torque x (g + a) / (g + a_plan) <= rated_torque_nm`` (a tool without one passes);
* payload: the part's mass at most the tool's ``max_payload_kg``.

With the plan's S and a every planned grasp passes. The statics of a part as it lies (shear across
a lip, a gripper's pads along their faces and in twist: ``core/statics.py`` with each family's
capacities) replace these checks here once the families give them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.core.physics import G, NM_TO_GMM


@dataclass(frozen=True)
class LoadOptions:
    """The pick's safety factor S and lift acceleration a (m/s^2), and the plan's acceleration."""

    safety_factor: float
    acceleration: float
    plan_acceleration: float


def holds_in_pose(tool, part, grasps, down: np.ndarray, options: LoadOptions) -> np.ndarray:
    """(K,) bool: which of the K ``grasps`` (a GraspSet of ``tool`` read from the grasp file, with
    ``score_parts["force_safety_factor"]`` and ``torque_nm``) hold ``part`` (mass g) with gravity
    along ``down`` (3,), unit, part frame (module doc)."""
    n = len(grasps)
    scale = (G + options.acceleration) / (G + options.plan_acceleration)   # load now / load planned
    factor = np.asarray(grasps.score_parts.get("force_safety_factor", np.full(n, np.nan)), dtype=float)
    force_ok = ~np.isfinite(factor) | (factor / scale >= options.safety_factor * (1.0 - 1e-9))
    rated = getattr(tool, "rated_torque_nm", None)
    torque_ok = np.ones(n, dtype=bool) if rated is None else np.asarray(grasps.torque_nm) * scale <= rated * (1 + 1e-9)
    payload = getattr(tool, "max_payload_kg", None)
    payload_ok = payload is None or part.mass / 1000.0 <= payload
    return force_ok & torque_ok & payload_ok


def torque_from_file_nm(max_torque_gmm) -> np.ndarray:
    """(K,) N*m from the grasp file's ``max_torque`` (g*mm, gram-force times mm)."""
    return np.asarray(max_torque_gmm, dtype=float) / NM_TO_GMM
