"""``cadgrasp view PART.step GRASPS.json -o OUT.html``: an interactive page to inspect the grasps.

The page is one file with no network access (mesh, grasps and viewer embedded), so it can be mailed
or opened on a cell's PC as it is.
"""
from __future__ import annotations

import os

from cadgrasp.cli.common import add_part_options
from cadgrasp.cli.render import add_view_options, default_path, load_inputs


def register(subparsers) -> None:
    parser = subparsers.add_parser("view", help="write a self-contained interactive HTML view of the grasps")
    add_view_options(parser, "output HTML (default: beside the grasp file, <stem>.html)")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors and warnings")
    add_part_options(parser, planned=True)
    parser.set_defaults(run=run)


def run(args) -> int:
    from cadgrasp.batch.isolated import run_isolated

    # In a child process: a part that crashes the reader ends the child, and this process reports it.
    return run_isolated(draw, args, subject=args.part)


def draw(args) -> int:
    from cadgrasp.viewer.html import write_view

    output = args.output or default_path(args.grasps, ".html")
    part, document, sets, warnings, _ = load_inputs(args, posed=False)  # the page moves the part itself
    # Every tool is in the page (it can be toggled); the chosen ones start switched on, and without
    # --tool only the recommended one: all of them at once hide each other.
    on = [s.key for s in sets] if args.tool else _recommended(document, sets)
    data = write_view(part, document, output, tools=on, top=args.top or None,
                      grasp_file=args.grasps, warnings=warnings, pose=args.pose)
    if not args.quiet:
        size = os.path.getsize(output) / 1e6
        print(f"wrote {output} ({size:.1f} MB, {data['mesh']['n_triangles']} triangles, "
              f"{sum(len(s.grasps) for s in sets)} grasps)")
    return 0


def _recommended(document: dict, sets) -> list[str]:
    name = (document.get("tool_selection") or {}).get("recommended")
    keys = [s.key for s in sets if s.name == name and s.grasps]
    return keys or [s.key for s in sets if s.grasps][:1]
