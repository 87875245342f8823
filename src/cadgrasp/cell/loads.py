"""The load check of a pick: does each grasp hold the part in the pose it lies in, gravity along the
scene's down and the lift along the scene's up?

It is the resting-pose load check (docs/holding.md, ``planning/reach.py`` rule 4): each family's
``Family.holding`` with ``core/statics.py`` (a lip's pull, shear and peel; a gripper's closing
share, pad friction and twist), under the pick's safety factor and acceleration (by default the
plan's), with the one gravity direction the part's pose gives. A family without a load model
(``holding`` returns None) holds in every pose.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.core.physics import NM_TO_GMM
from cadgrasp.families import family


@dataclass(frozen=True)
class LoadOptions:
    """What ``Family.holding`` reads of the options: the safety factor S and the lift's
    acceleration a, m/s^2."""

    safety_factor: float
    acceleration: float


def holds_in_pose(part, grasps, down: np.ndarray, options: LoadOptions):
    """(ok (K,) bool, holding): which of the K ``grasps`` (one tool's GraspSet) hold ``part``
    (``mass`` g, ``centre_of_mass`` (3,) mm) with gravity along ``down`` (3,) unit, part frame, and
    the family's ``core.statics.Holding`` (None without a load model)."""
    if len(grasps) == 0:
        return np.zeros(0, dtype=bool), None
    held = family(grasps.tool.family).holding(part, grasps, np.asarray(down, dtype=float).reshape(1, 3), options)
    if held is None:
        return np.ones(len(grasps), dtype=bool), None
    return held.ok[:, 0], held


def torque_from_file_nm(max_torque_gmm) -> np.ndarray:
    """(K,) N*m from the grasp file's ``max_torque`` (g*mm, gram-force times mm)."""
    return np.asarray(max_torque_gmm, dtype=float) / NM_TO_GMM
