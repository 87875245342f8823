"""Stage 5, rank: order every tool's grasps best first, deterministically."""
from __future__ import annotations

import numpy as np

from cadgrasp.core.grasps import GraspSet


def rank(grasps: GraspSet) -> GraspSet:
    """Best first: highest score, then lowest torque, then position (x, y, z) as the last tie-break.

    Scores and torques are rounded (1e-9) before comparing so that float noise cannot swap grasps.
    """
    if len(grasps) == 0:
        return grasps
    p = np.round(grasps.positions, 6)
    order = np.lexsort((p[:, 2], p[:, 1], p[:, 0], np.round(grasps.torque_nm, 9), -np.round(grasps.score, 9)))
    return grasps.take(order)
