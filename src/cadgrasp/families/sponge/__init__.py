"""Foam (sponge) pads: a rectangular pad that holds where enough of it touches within d_p."""
from __future__ import annotations

from ...tools.sponge import FoamPad
from .. import drawing
from ..base import DBSCAN, Family


def _mm(value: float) -> str:
    return f"{value:g}"


class SpongeFamily(Family):
    name = "sponge"
    spec = FoamPad
    thinning = DBSCAN
    verifies = True  # the planner's coverage is read off a shared plane lattice; verify re-tests it

    def plan(self, ctx, tools):
        from ...planners import sponge

        return sponge.plan(ctx, tools)

    def verify(self, ctx, grasps):
        from ...planners import sponge

        return sponge.verify(ctx, grasps)

    def no_geometry_reason(self, tool, part) -> str:
        dims = sorted(part.extent)[-2:]
        need = tool.min_coverage * tool.area_mm2
        pad = f"{_mm(tool.width_mm)} x {_mm(tool.height_mm)} mm pad"
        if dims[0] * dims[1] < need:
            return (f"part too small for the {pad}: its largest side ({dims[1]:.0f} x {dims[0]:.0f} mm) "
                    f"is under {tool.min_coverage:.0%} of the pad")
        return f"no area gives the {pad} {tool.min_coverage:.0%} coverage within {_mm(tool.penetration_mm)} mm"

    def caption(self, tool) -> str:
        return f"foam pad {_mm(tool.width_mm)} x {_mm(tool.height_mm)} mm"

    def drawing(self, tool) -> dict:
        return drawing.rectangle(tool.width_mm, tool.height_mm)

    def simulation(self):
        from ...sim.adapters import VACUUM

        return VACUUM


FAMILY = SpongeFamily()
