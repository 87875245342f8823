"""``cadgrasp render PART.step GRASPS.json -o OUT.png``: a picture of each tool's best grasps."""
from __future__ import annotations

import sys

from cadgrasp.cli.common import add_part_options


def register(subparsers) -> None:
    parser = subparsers.add_parser("render", help="draw a part's planned grasps into a PNG, one panel per tool")
    add_view_options(parser, "output PNG (default: beside the grasp file, <stem>_<view>.png)")
    parser.add_argument("--view", choices=("iso", "top", "front", "side"), default="iso",
                        help="fixed orthographic view (default iso: from front-right-top)")
    parser.add_argument("--size", type=parse_size, help="image size in pixels, WxH (default 640 x 560 per panel)")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors and warnings")
    add_part_options(parser, planned=True)
    parser.set_defaults(run=run)


def add_view_options(parser, output_help: str) -> None:
    """The inputs and selection options that ``render`` and ``view`` share."""
    parser.add_argument("part", help="STEP file the grasps were planned for")
    parser.add_argument("grasps", help="grasp JSON written by `cadgrasp plan`")
    parser.add_argument("-o", "--output", help=output_help)
    parser.add_argument("--tool", action="append", metavar="NAME",
                        help="draw only this tool (name or tool_K; repeat for several; default: every tool "
                             "with grasps)")
    parser.add_argument("--top", type=int, default=10, help="best grasps shown per tool (default 10; 0 = all)")
    parser.add_argument("--pose", metavar="K", help="draw the part as it lies in resting pose K of the grasp "
                                                   "file (on a support plane; grasps out of reach faded)")


def parse_size(text: str) -> tuple[int, int]:
    import argparse

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, e.g. 1280x1000, got {text!r}") from None
    if not (200 <= w <= 10000 and 200 <= h <= 10000):
        raise argparse.ArgumentTypeError(f"{text}: each side must be 200..10000 pixels")
    return w, h


def load_inputs(args, posed: bool = True):
    """Part, grasp document and the chosen tool sets; warnings (mismatched files) go to stderr. With
    ``--pose K`` the pose is checked and returned, and with ``posed`` the part and grasps are those of
    ``as_it_lies``."""
    import os

    from cadgrasp.core.errors import InputError
    from cadgrasp.part.model import load_part
    from cadgrasp.export.picks import find_pose
    from cadgrasp.io.grasp_file import read_grasp_file
    from cadgrasp.export.views import select_tools, tool_grasps
    from cadgrasp.viewer.data import as_it_lies, mismatch_warnings

    if args.top < 0:
        raise InputError("--top must be >= 0")
    document = read_grasp_file(args.grasps)  # before the part: a bad grasp file fails fast
    if not os.path.exists(args.part):
        raise InputError("part file not found", subject=args.part)
    sets = select_tools(tool_grasps(document), args.tool)  # an unknown --tool fails before the slow part
    pose = None if args.pose is None else find_pose(document, args.pose, args.grasps)
    density = args.density
    if density is None and args.material is None:
        density = (document.get("meta") or {}).get("density")
    part = load_part(args.part, density=density, material=args.material, unit=args.unit,
                     allow_assembly=args.allow_assembly)
    warnings = mismatch_warnings(document, part, args.grasps)
    for warning in part.warnings + warnings:
        print(f"warning: {warning}", file=sys.stderr)
    if pose is not None and posed:
        part, sets = as_it_lies(part, sets, pose)
    return part, document, sets, warnings, pose


def default_path(grasps: str, suffix: str) -> str:
    import os

    stem, _ = os.path.splitext(grasps)
    return stem + suffix


def run(args) -> int:
    from cadgrasp.batch.isolated import run_isolated

    # In a child process: a part that crashes the reader ends the child, and this process reports it.
    return run_isolated(draw, args, subject=args.part)


def draw(args) -> int:
    from cadgrasp.viewer.render import render

    suffix = f"_{args.view}.png" if args.pose is None else f"_pose{args.pose}_{args.view}.png"
    output = args.output or default_path(args.grasps, suffix)
    part, _, sets, warnings, pose = load_inputs(args)
    result = render(part, sets, output, view=args.view, top=args.top or None, size=args.size,
                    notes=["grasp file may not match this part"] if warnings else None, pose=pose)
    if not args.quiet:
        drawn = ", ".join(f"{p.tool} {p.n_drawn}" for p in result.panels if p.tool)
        print(f"wrote {output} ({result.size[0]} x {result.size[1]} px, {result.n_triangles} triangles, "
              f"{drawn}; {result.seconds:.2f} s)")
    return 0
