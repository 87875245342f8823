"""``cadgrasp pick GRASPS.json --scene SCENE.json --part-pose POSE``: the planned grasps a robot can
make on a part lying in its cell, best first, as targets in the robot's base frame (docs/pick.md).

Every input is checked before anything is written: the options, the output folders, the scene
file, the grasp file with its part, the pose. The answer (JSON) and any robot formats are written
atomically; an empty answer is an answer (exit 0) and says which rule refused how many grasps.
"""
from __future__ import annotations

import os
import sys

from cadgrasp.core.errors import InputError


def register(subparsers) -> None:
    parser = subparsers.add_parser("pick", help="choose among planned grasps for a part lying in a cell "
                                                "(bins, fixtures, neighbours); targets in the robot base frame")
    parser.add_argument("grasps", help="grasp file written by cadgrasp plan (.json)")
    parser.add_argument("--scene", required=True, help="scene file (JSON, mm): the robot base, bins, boxes, "
                                                       "cylinders, meshes and neighbouring parts (docs/pick.md)")
    parser.add_argument("--part-pose", required=True, metavar="POSE",
                        help="the part's pose in the scene: 16 numbers (4 x 4, row by row), x,y,z,qx,qy,qz,qw, "
                             "a JSON file holding either, or a resting pose id of the grasp file with --at")
    parser.add_argument("--at", metavar="X,Y,Z,YAW",
                        help="place the resting pose given as --part-pose: its support point at x, y, z mm, "
                             "turned yaw deg about +Z")
    parser.add_argument("--tool", action="append", metavar="NAME",
                        help="choose only among this tool's grasps (name or tool_K; repeatable)")
    parser.add_argument("-o", "--output", help="the answer, JSON (default: beside the grasp file, <stem>_picks.json)")
    parser.add_argument("--top", type=int, help="keep at most this many picks (default: all)")
    parser.add_argument("--max-tilt", type=float, default=60.0,
                        help="deg a pick's approach may tilt from the scene's up (default 60)")
    parser.add_argument("--clearance-mm", type=float, default=2.0,
                        help="mm the tool and the held part keep from every obstacle (default 2)")
    parser.add_argument("--retreat", choices=("approach", "up"), default="approach",
                        help="after the grasp: back out along the approach (default) or straight up the scene's +Z")
    parser.add_argument("--part", help="the planned STEP file, when not where the grasp file's cad_file_path says")
    parser.add_argument("--safety", type=float, help="force safety factor S of the load check (default: the plan's)")
    parser.add_argument("--accel", type=float, help="lift acceleration, m/s^2 (default: the plan's)")
    parser.add_argument("--min-robustness", type=float,
                        help="share of perturbed placements a pick must pass, 0..1 (default: the plan's)")
    parser.add_argument("--export", metavar="FORMATS",
                        help="also write robot formats beside the answer, e.g. csv,ros2-yaml,ros2-bag")
    parser.add_argument("--frame", default="base", help="frame_id of the robot outputs (default base)")
    parser.add_argument("--storage", default="mcap", help="ros2-bag storage: mcap (default) or sqlite3")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors and warnings")
    parser.set_defaults(run=run)


def default_output(grasp_path: str) -> str:
    stem, _ = os.path.splitext(grasp_path)
    return stem + "_picks.json"


def _outputs(args) -> dict:
    """{format: path} of every output, checked (folders exist, a bag replaces only a bag)."""
    from cadgrasp.cli.export import FORMATS, check_outputs, parse_formats

    answer = args.output or default_output(args.grasps)
    outputs = {"json": answer}
    stem, _ = os.path.splitext(answer)
    if args.export:
        outputs.update({fmt: stem + FORMATS[fmt] for fmt in parse_formats(args.export)})
    check_outputs(outputs, args.storage)
    return outputs


def _options(args):
    from cadgrasp.cell.picking import PickOptions

    return PickOptions(max_tilt_deg=args.max_tilt, clearance_mm=args.clearance_mm, retreat=args.retreat,
                       tools=tuple(args.tool) if args.tool else None, top=args.top, safety_factor=args.safety,
                       acceleration=args.accel, frame=args.frame, min_robustness=args.min_robustness).check()


def write_answer(answer, outputs: dict, storage: str = "mcap") -> list[str]:
    """Write the answer's JSON and robot formats (``{format: path}``), each atomically."""
    import json

    from cadgrasp.cell.answer import to_document, to_picks
    from cadgrasp.export.csv import write_csv
    from cadgrasp.export.ros2 import write_bag, write_yaml
    from cadgrasp.io.atomic import write_text_atomic

    written = [write_text_atomic(outputs["json"], json.dumps(to_document(answer), indent=1, allow_nan=False) + "\n",
                                 suffix=".json")]
    writers = {"csv": write_csv, "ros2-yaml": write_yaml,
               "ros2-bag": lambda picks, path: write_bag(picks, path, storage=storage)}
    formats = [fmt for fmt in outputs if fmt != "json"]
    if formats:
        picks = to_picks(answer)
        written += [writers[fmt](picks, outputs[fmt]) for fmt in formats]
    return written


def given_pose(text: str, at: str | None):
    """The pose of ``--part-pose`` when it needs no grasp file (numbers, a file), else None (a
    resting pose id, read with the grasp file)."""
    from cadgrasp.cell.frames import parse_part_pose

    if at is not None or not (os.path.isfile(text) or any(ch.isdigit() for ch in text) and ("," in text or " " in text)):
        return None
    try:
        return parse_part_pose(text)[0]
    except ValueError as error:
        raise InputError(f"part pose: {error}") from None


def run(args) -> int:
    from cadgrasp.cell.api import load_grasps, load_scene, part_pose_matrix
    from cadgrasp.cell.picking import pick

    options = _options(args)
    outputs = _outputs(args)
    given = given_pose(args.part_pose, args.at)  # numbers or a file: checked before any reading
    scene = load_scene(args.scene)
    grasps = load_grasps(args.grasps, args.part)
    if not grasps.tools:
        raise InputError("holds no tools' grasps to pick from", subject=args.grasps)
    pose = given if given is not None else part_pose_matrix(args.part_pose, grasps, args.at)
    answer = pick(grasps, scene, pose, options)
    for warning in answer.warnings:
        print(f"cadgrasp: warning: {warning}", file=sys.stderr)
    written = write_answer(answer, outputs, args.storage)
    if not args.quiet:
        print(answer.summary())
        print("wrote " + ", ".join(written))
    return 0
