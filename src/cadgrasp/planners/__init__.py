"""Planners by family: ``plan(ctx, tools) -> [GraspSet]`` (candidates, before clustering) and how
the pipeline thins each family's candidates ("dbscan" or "thin"). A new family adds one line here.

``VERIFIERS``: families whose planner approximates somewhere may give ``verify(ctx, grasps) -> mask``,
an exact re-test that the pipeline runs on the grasps that survive clustering."""
from __future__ import annotations

from . import gripper, sponge, suction

PLANNERS = {
    "suction": (suction.plan, "dbscan"),
    "gripper": (gripper.plan, "thin"),
    "sponge": (sponge.plan, "dbscan"),
}


VERIFIERS = {
    "sponge": sponge.verify,
}


def register(family: str, plan, clustering: str = "dbscan", verify=None) -> None:
    PLANNERS[family] = (plan, clustering)
    if verify is not None:
        VERIFIERS[family] = verify
