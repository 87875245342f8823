"""The grasp score: one number in [0, 1] from the grasp's torque ratio, margin and force safety.

    score = 0.5 * (1 - min(torque_ratio, 1))        torque_ratio = peel torque / rated torque
          + 0.3 * min(margin_mm / margin_cap_mm, 1)  how far the tool can slide before a filter fails
          + 0.2 * clip(force_sf / S - 1, 0, 1)       force_sf = holding force / (m (g + a))

A tool with no torque rating uses lever / part radius as its torque ratio; one with no force rating
gets no force credit (a family may mix in terms of its own: a gripper's pad overlap). Then the
grasp's robustness (``planning.robust``: the share of perturbed placements that still pass) enters:

    score = (1 - W_ROBUSTNESS) * score + W_ROBUSTNESS * robustness      W_ROBUSTNESS = 0.2

so that of two grasps equal otherwise the one a robot's placement error does not break ranks first,
while the torque, margin and force terms keep most of the weight. Every exported grasp carries its
parts, so any consumer can re-rank.
"""
from __future__ import annotations

import numpy as np

W_TORQUE, W_MARGIN, W_FORCE = 0.5, 0.3, 0.2
W_ROBUSTNESS = 0.2


def combine(torque_ratio: np.ndarray, margin_mm: np.ndarray, force_sf: np.ndarray, margin_cap_mm: float,
            safety_factor: float) -> np.ndarray:
    torque_term = 1.0 - np.clip(torque_ratio, 0.0, 1.0)
    margin_term = np.clip(margin_mm / margin_cap_mm, 0.0, 1.0)
    force = np.nan_to_num(np.asarray(force_sf, dtype=float), nan=safety_factor, posinf=2 * safety_factor)
    force_term = np.clip(force / safety_factor - 1.0, 0.0, 1.0)
    return W_TORQUE * torque_term + W_MARGIN * margin_term + W_FORCE * force_term


def with_robustness(score: np.ndarray, robustness: np.ndarray) -> np.ndarray:
    """The score with the grasp's robustness (0..1) mixed in at ``W_ROBUSTNESS``."""
    return (1.0 - W_ROBUSTNESS) * np.asarray(score, dtype=float) + W_ROBUSTNESS * np.asarray(robustness, dtype=float)
