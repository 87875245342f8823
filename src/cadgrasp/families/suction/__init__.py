"""Suction cups: a round cup that seals where its whole disk lies within d_p of a plane."""
from __future__ import annotations

import numpy as np

from cadgrasp.families import drawing
from cadgrasp.families.base import DBSCAN, Family, mm_text
from cadgrasp.families.suction.spec import SuctionCup


class SuctionFamily(Family):
    name = "suction"
    planner = "cadgrasp.families.suction.planner"
    spec = SuctionCup
    thinning = DBSCAN
    verifies = True  # the height map can step over a slit narrower than a cell; verify re-tests finer

    def most_force_n(self, tool) -> float | None:
        return tool.holding_force_n()

    def outgrows(self, tool, part, options) -> str | None:
        # A cup seals where its whole disk lies within d_p of a plane on the part, so the part spans
        # the diameter along every direction of that plane. Every plane holds a direction in the
        # plane of the box's two shortest sides, along which the box (and the part) is at most
        # their hypotenuse long.
        shortest = np.sort(part.extent)[:2]
        return "no_flat_area" if tool.diameter_mm > float(np.hypot(*shortest)) else None

    def no_geometry_reason(self, tool, part) -> str:
        return (f"no flat area for a {mm_text(tool.diameter_mm)} mm cup "
                f"(within {mm_text(tool.penetration_mm)} mm over its whole disk)")

    def holding(self, part, grasps, downs, options):
        """The cup's lip (``families.loads.lip_holding``): its whole disk seals, its nearest edge is
        the rim, and it twists on the friction radius of a disk, 2 r / 3."""
        from cadgrasp.families import loads

        tool = grasps.tool
        hold = loads.vacuum_hold_n(tool.rated_force_n, tool.vacuum_kpa, tool.area_mm2)
        return loads.lip_holding(part, grasps, downs, options, hold, tool.radius_mm, 2.0 * tool.radius_mm / 3.0)

    def caption(self, tool) -> str:
        return f"suction cup \u00d8{mm_text(tool.diameter_mm)} mm"

    def drawing(self, tool) -> dict:
        return drawing.disk(tool.radius_mm)

    def simulation(self, tool):
        from cadgrasp.sim.vacuum import VacuumSimulation, VacuumTool

        return VacuumSimulation(VacuumTool(name=tool.name, shape="disk", radius_mm=tool.radius_mm,
                                           penetration_mm=tool.penetration_mm, rated_force_n=tool.rated_force_n,
                                           rated_torque_nm=tool.rated_torque_nm, vacuum_kpa=tool.vacuum_kpa,
                                           friction=tool.friction_coefficient))


FAMILY = SuctionFamily()
