"""Tool families by their ``type`` name. A new family registers its spec class here and nowhere else."""
from __future__ import annotations

from .base import ToolSpec
from .gripper import ParallelGripper
from .sponge import FoamPad
from .suction import SuctionCup

FAMILIES: dict[str, type[ToolSpec]] = {
    "suction": SuctionCup,
    "gripper": ParallelGripper,
    "sponge": FoamPad,
}


def register(spec_class: type[ToolSpec]) -> None:
    FAMILIES[spec_class.family] = spec_class
