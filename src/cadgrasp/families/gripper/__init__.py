"""Two-finger parallel grippers: antipodal contact pairs the fingers reach and hold by friction."""
from __future__ import annotations

from cadgrasp.families import drawing
from cadgrasp.families.base import FOOTPRINT, Family, mm_text
from cadgrasp.families.gripper.spec import ParallelGripper


class GripperFamily(Family):
    name = "gripper"
    planner = "cadgrasp.families.gripper.planner"
    spec = ParallelGripper
    thinning = FOOTPRINT
    planning_weight = 4.0  # jaw poses per sample, each with its column and pad ray casts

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
