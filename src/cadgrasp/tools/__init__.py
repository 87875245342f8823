"""Tool specs: what every spec has, the thesis template reader, and the built-in catalogue. Each
family's own spec model lives in its folder under ``cadgrasp.families``."""
from cadgrasp.families.spec import ToolSpec
from cadgrasp.tools.loader import builtin_catalogue, load_tools, parse_tool
from cadgrasp.tools.registry import FAMILIES

__all__ = ["FAMILIES", "ToolSpec", "builtin_catalogue", "load_tools", "parse_tool"]
