"""Suction cups: a round cup that seals where its whole disk lies within d_p of a plane."""
from __future__ import annotations

from ...tools.suction import SuctionCup
from .. import drawing
from ..base import DBSCAN, Family


def _mm(value: float) -> str:
    return f"{value:g}"


class SuctionFamily(Family):
    name = "suction"
    spec = SuctionCup
    thinning = DBSCAN

    def plan(self, ctx, tools):
        from ...planners import suction

        return suction.plan(ctx, tools)

    def no_geometry_reason(self, tool, part) -> str:
        return (f"no flat area for a {_mm(tool.diameter_mm)} mm cup "
                f"(within {_mm(tool.penetration_mm)} mm over its whole disk)")

    def caption(self, tool) -> str:
        return f"suction cup \u00d8{_mm(tool.diameter_mm)} mm"

    def drawing(self, tool) -> dict:
        return drawing.disk(tool.radius_mm)

    def simulation(self):
        from ...sim.adapters import VACUUM

        return VACUUM


FAMILY = SuctionFamily()
