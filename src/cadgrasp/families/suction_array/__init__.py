"""Suction arrays: several cups on one rigid frame, each sealing or not, holding together."""
from __future__ import annotations

import numpy as np

from cadgrasp.families import drawing
from cadgrasp.families.base import DBSCAN, Family, mm_text
from cadgrasp.families.suction_array.spec import SHARED, SuctionArray


class SuctionArrayFamily(Family):
    name = "suction_array"
    planner = "cadgrasp.families.suction_array.planner"
    spec = SuctionArray
    thinning = DBSCAN
    verifies = True  # the frame's clearance over the part is re-tested on the representatives
    planning_weight = 4.0  # every turn of the frame tests every cup

    def most_force_n(self, tool) -> float | None:
        hold = tool.hold_n()
        return None if np.isnan(hold).any() else float(hold.sum())

    def outgrows(self, tool, part, options) -> str | None:
        # Each sealed cup's whole disk lies on the part, so the part spans at least the smallest
        # cup's diameter across a plane (a single cup's bound: the hypotenuse of the box's two
        # shortest sides), and two sealed cups span their distance apart plus a radius each.
        shortest = float(np.hypot(*np.sort(part.extent)[:2]))
        radii = tool.radii_mm
        if 2 * radii.min() > shortest:
            return "no_flat_area"
        if tool.needed >= 2:
            offsets = tool.offsets_mm
            gaps = np.hypot(*(offsets[:, None] - offsets[None]).transpose(2, 0, 1)) + radii[:, None] + radii[None]
            if gaps[~np.eye(len(offsets), dtype=bool)].min() > float(np.linalg.norm(part.extent)):
                return "no_flat_area"
        return None

    def holding(self, part, grasps, downs, options):
        """Each sealed cup as a lip of its own, under its share of the load (``statics.frame_holding``)."""
        from cadgrasp.families.suction_array.statics import frame_holding

        return frame_holding(part, grasps, downs, options)

    def verify(self, ctx, grasps):
        from cadgrasp.families.suction_array import clearance

        return clearance.verify(ctx, grasps)

    def perturbed_pass(self, ctx, grasps, positions, axes, x_axes):
        """The frame moved and tilted as one, every cup re-tested with it (``perturbed``)."""
        from cadgrasp.families.suction_array.perturbed import perturbed_pass

        return perturbed_pass(ctx, grasps, positions, axes, x_axes)

    def no_geometry_reason(self, tool, part) -> str:
        cups = _cups_text(tool)
        if tool.circuit == SHARED or tool.needed == tool.n_cups:
            where = f"all {tool.n_cups} of its {cups} seal"
        else:
            where = f"{tool.needed} of its {tool.n_cups} {cups} seal"
        return (f"no placement where {where} (plunger stroke {mm_text(tool.stroke_mm)} mm) "
                f"and the frame clears the part")

    def caption(self, tool) -> str:
        layout = tool.layout
        shape = f"{layout.rows} x {layout.cols}" if layout.rows is not None else f"{tool.n_cups} cups"
        return f"suction array {shape}, {_cups_text(tool)}"

    def drawing(self, tool) -> dict:
        return drawing.frame_of_cups(tool.outline(), tool.offsets_mm, tool.radii_mm, "cups")

    def simulation(self, tool):
        from cadgrasp.families.suction_array.simulation import ArraySimulation, ArrayTool

        return ArraySimulation(ArrayTool.of(tool))


def _cups_text(tool) -> str:
    diameters = sorted({2 * r for r in tool.radii_mm})
    return "cups " + "/".join(f"\u00d8{mm_text(d)}" for d in diameters) + " mm"


FAMILY = SuctionArrayFamily()
