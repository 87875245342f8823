"""Tool families by their ``type`` name. A new family registers its spec class here and nowhere else."""
from __future__ import annotations

from .base import ToolSpec
from .suction import SuctionCup

FAMILIES: dict[str, type[ToolSpec]] = {
    "suction": SuctionCup,
}


def register(spec_class: type[ToolSpec]) -> None:
    FAMILIES[spec_class.family] = spec_class
