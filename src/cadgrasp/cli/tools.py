"""``cadgrasp tools``: list the built-in catalogue, or check and list a tool file."""
from __future__ import annotations

import json


def register(subparsers) -> None:
    parser = subparsers.add_parser("tools", help="list the built-in tool catalogue (or validate --file)")
    parser.add_argument("--file", help="a tool file or folder to validate and list instead")
    parser.add_argument("--json", action="store_true", help="print the tools as native-format JSON")
    parser.set_defaults(run=run)


def run(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from cadgrasp.tools import load_tools

    tools = load_tools(args.file)
    if args.json:
        print(json.dumps([t.model_dump(mode="json", exclude_none=True) for t in tools], indent=1))
        return 0
    table = Table("name", "type", "parameters")
    for tool in tools:
        params = ", ".join(f"{k} {v}" for k, v in tool.listing().items())
        table.add_row(tool.name, tool.type, params)
    Console(highlight=False).print(table)
    return 0
