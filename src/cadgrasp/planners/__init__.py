"""Planners by family: ``plan(ctx, tools) -> [GraspSet]`` (candidates, before clustering) and how
the pipeline thins each family's candidates ("dbscan" or "thin"). A new family adds one line here."""
from __future__ import annotations

from . import gripper, sponge, suction

PLANNERS = {
    "suction": (suction.plan, "dbscan"),
    "gripper": (gripper.plan, "thin"),
    "sponge": (sponge.plan, "dbscan"),
}


def register(family: str, plan, clustering: str = "dbscan") -> None:
    PLANNERS[family] = (plan, clustering)
