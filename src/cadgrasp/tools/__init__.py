"""Tool specs: one model per family, the thesis template reader, and the built-in catalogue."""
from .base import ToolSpec
from .loader import builtin_catalogue, load_tools, parse_tool
from .registry import FAMILIES
from .suction import SuctionCup

__all__ = ["FAMILIES", "SuctionCup", "ToolSpec", "builtin_catalogue", "load_tools", "parse_tool"]
