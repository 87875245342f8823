"""``cadgrasp export GRASPS.json -f csv|ros2-yaml|ros2-bag``: the grasps in a robot cell's format.

Every input is checked before anything is written: the grasp file against the schema, the format,
the pose id, the tool names and the output; each output is written atomically.
"""
from __future__ import annotations

import os

from cadgrasp.core.errors import InputError

#: format -> what ``plan --export`` and the default output add to the grasp file's stem.
FORMATS = {"csv": ".csv", "ros2-yaml": ".yaml", "ros2-bag": "_bag"}


def register(subparsers) -> None:
    parser = subparsers.add_parser("export", help="write the grasps as CSV, MoveIt Grasp YAML or a ROS 2 bag")
    parser.add_argument("grasps", help="grasp file written by cadgrasp plan (.json)")
    parser.add_argument("-f", "--format", required=True, help=f"one of: {', '.join(FORMATS)}")
    parser.add_argument("-o", "--output", help="output file (a folder for ros2-bag); default: beside the "
                                               "grasp file, <stem>.csv, <stem>.yaml or <stem>_bag")
    add_export_options(parser)
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    parser.set_defaults(run=run)


def add_export_options(parser) -> None:
    group = parser.add_argument_group("export")
    group.add_argument("--pose", help="resting pose id: retreat along its world up, mark reachable grasps "
                                      "(the ROS outputs then hold only those)")
    group.add_argument("--tool", action="append", help="export only this tool (name or tool_K; repeatable)")
    group.add_argument("--frame", help="frame_id written into the outputs (default: part, or world with --world)")
    group.add_argument("--world", action="store_true",
                       help="express the poses in the --pose world frame (support at z = 0, +Z up) "
                            "instead of the STEP frame")
    group.add_argument("--storage", default="mcap", help="ros2-bag storage: mcap (default) or sqlite3")


def parse_formats(text: str) -> list[str]:
    """Formats from ``csv,ros2-bag``; InputError naming an unknown one."""
    formats = [f.strip().lower() for f in text.split(",") if f.strip()]
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise InputError(f"unknown export format {', '.join(unknown) or repr(text)}; use one of: "
                         f"{', '.join(FORMATS)}")
    return list(dict.fromkeys(formats))


def default_output(grasp_path: str, fmt: str) -> str:
    stem, _ = os.path.splitext(grasp_path)
    return stem + FORMATS[fmt]


def check_outputs(outputs: dict, storage: str) -> None:
    """Fail before any work or writing: the folders exist, a bag replaces only a bag."""
    from cadgrasp.export.ros2 import STORAGES, check_bag_target

    if storage not in STORAGES:
        raise InputError(f"unknown bag storage {storage!r}; use one of: {', '.join(STORAGES)}")
    for fmt, path in outputs.items():
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise FileNotFoundError(f"output folder does not exist: {folder}")
        if fmt == "ros2-bag":
            check_bag_target(path)
        elif os.path.isdir(path):
            raise InputError("is a folder, not a file to write", subject=path)


def write_exports(document: dict, source: str, outputs: dict, args) -> list[str]:
    """Write each ``{format: path}`` of ``outputs`` from the checked grasp document; ``args`` holds
    the export options (``add_export_options``; absent ones take their defaults)."""
    from cadgrasp.export.csv import write_csv
    from cadgrasp.export.picks import read_picks
    from cadgrasp.export.ros2 import write_bag, write_yaml

    option = vars(args).get
    picks = read_picks(document, source, pose_id=option("pose"), tools=option("tool"), frame=option("frame"),
                       world=bool(option("world")))
    storage = option("storage") or "mcap"
    writers = {"csv": write_csv, "ros2-yaml": write_yaml,
               "ros2-bag": lambda p, path: write_bag(p, path, storage=storage)}
    return [writers[fmt](picks, path) for fmt, path in outputs.items()]


def run(args) -> int:
    from cadgrasp.io.grasp_file import read_grasp_file

    formats = parse_formats(args.format)
    if len(formats) != 1:
        raise InputError(f"export writes one format at a time, got {args.format!r} (plan --export takes a list)")
    fmt = formats[0]
    output = args.output or default_output(args.grasps, fmt)
    check_outputs({fmt: output}, args.storage)
    document = read_grasp_file(args.grasps)
    written = write_exports(document, args.grasps, {fmt: output}, args)
    if not args.quiet:
        print(f"wrote {written[0]}")
    return 0
