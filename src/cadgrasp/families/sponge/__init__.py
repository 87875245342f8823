"""Foam (sponge) pads: a rectangular pad that holds where enough of it touches within d_p."""
from __future__ import annotations

import numpy as np

from cadgrasp.core.physics import vacuum_force_n
from cadgrasp.families import drawing
from cadgrasp.families.base import DBSCAN, Family, mm_text
from cadgrasp.families.sponge.spec import FoamPad


class SpongeFamily(Family):
    name = "sponge"
    planner = "cadgrasp.families.sponge.planner"
    spec = FoamPad
    thinning = DBSCAN
    verifies = True  # curved faces are planned on a coarser lattice; verify re-tests at full resolution
    planning_weight = 8.0  # every pad rotation resamples the plane lattices

    def most_force_n(self, tool) -> float | None:
        # Vacuum holds in proportion to the covered area, at most the whole pad's.
        if tool.rated_force_n is not None or tool.vacuum_kpa is None:
            return tool.rated_force_n
        return float(vacuum_force_n(tool.vacuum_kpa, tool.area_mm2))

    def outgrows(self, tool, part, options) -> str | None:
        from cadgrasp.families.sponge.planner import outgrown

        return "low_coverage" if outgrown(tool, part.extent, options.resolution_mm) else None

    def no_geometry_reason(self, tool, part) -> str:
        dims = sorted(part.extent)[-2:]
        need = tool.min_coverage * tool.area_mm2
        pad = f"{mm_text(tool.width_mm)} x {mm_text(tool.height_mm)} mm pad"
        if dims[0] * dims[1] < need:
            return (f"part too small for the {pad}: its largest side ({dims[1]:.0f} x {dims[0]:.0f} mm) "
                    f"is under {tool.min_coverage:.0%} of the pad")
        return f"no area gives the {pad} {tool.min_coverage:.0%} coverage within {mm_text(round(tool.planned_depth_mm, 2))} mm"

    def holding(self, part, grasps, downs, options):
        """The pad's lip (``families.loads.lip_holding``): vacuum over the area it covers, its
        nearest edge half its shorter side away, twisting on 2 / 3 of that (as the simulation)."""
        from cadgrasp.families import loads

        tool = grasps.tool
        covered = np.asarray(grasps.extras.get("coverage", np.ones(len(grasps))), dtype=float) * tool.area_mm2
        hold = loads.vacuum_hold_n(tool.rated_force_n, tool.vacuum_kpa, covered)
        inner = 0.5 * min(tool.width_mm, tool.height_mm)
        return loads.lip_holding(part, grasps, downs, options, hold, inner, 2.0 * inner / 3.0)

    def caption(self, tool) -> str:
        return f"foam pad {mm_text(tool.width_mm)} x {mm_text(tool.height_mm)} mm"

    def drawing(self, tool) -> dict:
        return drawing.rectangle(tool.width_mm, tool.height_mm)

    def simulation(self, tool):
        from cadgrasp.sim.vacuum import VacuumSimulation, VacuumTool

        return VacuumSimulation(VacuumTool(name=tool.name, shape="rect", width_mm=tool.width_mm,
                                           height_mm=tool.height_mm, penetration_mm=tool.usable_depth_mm,
                                           min_coverage=tool.min_coverage, rated_force_n=tool.rated_force_n,
                                           rated_torque_nm=tool.rated_torque_nm, vacuum_kpa=tool.vacuum_kpa,
                                           friction=tool.friction_coefficient))


FAMILY = SpongeFamily()
