"""Two-finger parallel grippers: antipodal contact pairs the fingers reach and hold by friction."""
from __future__ import annotations

from ...tools.gripper import ParallelGripper
from .. import drawing
from ..base import FOOTPRINT, Family


def _mm(value: float) -> str:
    return f"{value:g}"


class GripperFamily(Family):
    name = "gripper"
    spec = ParallelGripper
    thinning = FOOTPRINT

    def plan(self, ctx, tools):
        from ...planners import gripper

        return gripper.plan(ctx, tools)

    def caption(self, tool) -> str:
        return (f"gripper, stroke {_mm(tool.min_opening_mm)}\u2013{_mm(tool.max_opening_mm)} mm, "
                f"fingers {_mm(tool.finger_width_mm)} mm")

    def drawing(self, tool) -> dict:
        return drawing.two_fingers(tool.finger_width_mm, tool.tip_past_contact_mm, tool.palm_behind_contact_mm,
                                   tool.pad_mm)

    def simulation(self):
        from ...sim.adapters import GRIPPER

        return GRIPPER


FAMILY = GripperFamily()
