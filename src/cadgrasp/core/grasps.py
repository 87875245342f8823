"""GraspSet: the grasps of one tool on one part, as parallel numpy arrays."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the spec type names the field; core imports no layer above it
    from cadgrasp.families.spec import ToolSpec


@dataclass
class GraspSet:
    """Grasps of one tool. Row k of every array belongs to grasp k.

    positions mm; approach axes are unit vectors along the tool's +Z, pointing from the part toward
    the tool; quaternions (x, y, z, w) rotate the tool frame into the part frame; torque N*m.
    ``score_parts`` and ``extras`` hold further per-grasp arrays (their names and units are in
    docs/output.md); ``rejected`` counts samples each filter removed, for the tool-selection verdict.
    """

    tool: ToolSpec
    positions: np.ndarray
    approach: np.ndarray
    quaternions: np.ndarray
    torque_nm: np.ndarray
    score: np.ndarray
    face: np.ndarray
    score_parts: dict = field(default_factory=dict)
    extras: dict = field(default_factory=dict)
    rejected: dict = field(default_factory=dict)
    n_samples: int = 0

    def __len__(self) -> int:
        return len(self.positions)

    def take(self, index) -> "GraspSet":
        index = np.asarray(index)
        return GraspSet(
            tool=self.tool, positions=self.positions[index], approach=self.approach[index],
            quaternions=self.quaternions[index], torque_nm=self.torque_nm[index], score=self.score[index],
            face=self.face[index], score_parts={k: v[index] for k, v in self.score_parts.items()},
            extras={k: v[index] for k, v in self.extras.items()}, rejected=dict(self.rejected),
            n_samples=self.n_samples)

    @classmethod
    def empty(cls, tool: ToolSpec, rejected: dict | None = None, n_samples: int = 0) -> "GraspSet":
        z3, z = np.zeros((0, 3)), np.zeros(0)
        return cls(tool=tool, positions=z3, approach=z3, quaternions=np.zeros((0, 4)), torque_nm=z, score=z,
                   face=np.zeros(0, dtype=np.int64), rejected=dict(rejected or {}), n_samples=n_samples)
