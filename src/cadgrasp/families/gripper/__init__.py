"""Two-finger parallel grippers: antipodal contact pairs the fingers reach and hold by friction."""
from __future__ import annotations

import numpy as np

from cadgrasp.core.physics import friction_grip_n
from cadgrasp.families import drawing
from cadgrasp.families.base import FOOTPRINT, Family, mm_text
from cadgrasp.families.gripper.spec import ParallelGripper


class GripperFamily(Family):
    name = "gripper"
    planner = "cadgrasp.families.gripper.planner"
    spec = ParallelGripper
    thinning = FOOTPRINT
    planning_weight = 4.0  # jaw poses per sample, each with its column and pad ray casts

    def holding(self, part, grasps, downs, options):
        """Friction of both pads (``families.loads.grip_holding``); twist about the contact line
        on the pads' mean radius times their patches' twist share (the planner's twist limit; a
        file without ``pad_twist`` gives the touching share, the older, lower rule)."""
        from cadgrasp.families import loads

        tool = grasps.tool
        share = grasps.extras.get("pad_twist", grasps.extras.get("pad_overlap", np.ones(len(grasps))))
        share = np.asarray(share, dtype=float)
        return loads.grip_holding(part, grasps, downs, options, tool.pad_mean_radius_mm() * np.maximum(share, 1e-9))

    def load_words(self) -> dict:
        from cadgrasp.core import statics

        return {statics.SHEAR: ("along the pads", "N"), statics.TWIST: ("of twist about the contact line", "N*m")}

    def most_force_n(self, tool) -> float | None:
        # Friction holds the part along the pads: 2 mu F_grip, wherever the fingers close.
        return friction_grip_n(tool.friction_coefficient, tool.grip_force_n)

    def caption(self, tool) -> str:
        return (f"gripper, stroke {mm_text(tool.min_opening_mm)}\u2013{mm_text(tool.max_opening_mm)} mm, "
                f"fingers {mm_text(tool.finger_width_mm)} mm")

    def drawing(self, tool) -> dict:
        return drawing.two_fingers(tool.finger_width_mm, tool.tip_past_contact_mm, tool.palm_behind_contact_mm,
                                   tool.pad_mm)

    def simulation(self, tool):
        from cadgrasp.families.gripper.simulation import GripperSimulation, GripperTool

        return GripperSimulation(GripperTool.of(tool))


FAMILY = GripperFamily()
