"""``cadgrasp plan PART.step``: grasps for every tool, written as one JSON file."""
from __future__ import annotations

import os
import sys

from cadgrasp.cli import export
from cadgrasp.cli.common import add_plan_options, add_time_limit, part_kwargs, plan_options


def register(subparsers) -> None:
    parser = subparsers.add_parser("plan", help="plan grasps for one STEP part and write them as JSON")
    parser.add_argument("part", help="STEP file (.step / .stp)")
    parser.add_argument("-o", "--output", help="output JSON (default: PART_grasps.json beside the part); "
                                               "with --per-solid, the folder of the grasp files")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    parser.add_argument("--export", help="also write these robot formats beside the JSON, comma-separated: "
                                         "csv, ros2-yaml, ros2-bag (see cadgrasp export)")
    add_time_limit(parser)
    add_plan_options(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    from cadgrasp.io.file_names import grasps_path
    from cadgrasp.runtime.isolate import run_isolated

    if args.per_solid:
        return run_per_solid(args)
    output = args.output or grasps_path(args.part)
    folder = os.path.dirname(os.path.abspath(output))
    if not os.path.isdir(folder):  # fail before the work, not after it
        raise FileNotFoundError(f"output folder does not exist: {folder}")
    exports = {}
    if args.export is not None:
        exports = {fmt: export.default_output(output, fmt) for fmt in export.parse_formats(args.export)}
        export.check_outputs(exports, "mcap")
    # The part is planned in a child process (a crash or --time-limit ends it, not us); this
    # process writes the file, so an interrupted or failed run leaves none. The child reads the
    # tool files (a bad one fails it before any planning) while its reader reads the part.
    document, summary = run_isolated(plan_and_summarise, args.part, args.tools, output, args.spacing,
                                     plan_options(args), part_kwargs(args), not args.quiet,
                                     time_limit_s=args.time_limit, subject=args.part, warm_child=True)
    _write(document, output, exports, summary, args)
    sys.stdout.flush()
    return 0


def _write(document: dict, output: str, exports: dict, summary: str, args) -> None:
    """The grasp file, its robot formats, and what the child's summary and the writes print."""
    from cadgrasp.io.grasp_file import write_grasp_file

    write_grasp_file(document, output)
    written = export.write_exports(document, output, exports, args) if exports else []
    sys.stdout.write(summary)
    if not args.quiet:
        for path in written:
            print(f"wrote {path}")


def plan_and_summarise(part_path, tools, output, spacing, options, part_kwargs: dict, summarise: bool):
    """The grasp document and the printed summary (text; empty when not ``summarise``). ``tools``:
    ToolSpecs, a tool file or folder, or None for the built-in catalogue."""
    from cadgrasp.runtime import read_ahead

    # Before the planners' imports: the part is read on the other core meanwhile.
    read_ahead.start(part_path, spacing, **part_kwargs)
    from cadgrasp.planning.pipeline import plan_document, share_cores
    share_cores()  # the reader will have read the part: the other core is free for planning
    if summarise:
        import rich.console  # noqa: F401 - the summary's, imported while the part is read

    result, selection, document = plan_document(part_path, tools, spacing=spacing, options=options,
                                                **part_kwargs)
    return document, _summary(result, output, selection, document) if summarise else ""


def _summary(result, output: str, selection: dict, document: dict) -> str:
    """What ``print_summary`` prints, as text (a child process sends it to the parent)."""
    import io

    from rich.console import Console

    buffer = io.StringIO()
    width = Console(file=sys.stdout).width  # what printing straight to stdout would use
    print_summary(result, output, selection, document,
                  Console(file=buffer, highlight=False, width=width, force_terminal=sys.stdout.isatty()))
    return buffer.getvalue()


def run_per_solid(args) -> int:
    """One grasp file per solid: ``<folder>/<part stem>_<solid name>_grasps.json``."""
    from cadgrasp.io.file_names import grasps_path, solid_output
    from cadgrasp.runtime.isolate import run_isolated
    from cadgrasp.tools import load_tools

    folder = args.output or os.path.dirname(os.path.abspath(args.part))
    if not os.path.isdir(folder):  # fail before the work, not after it
        raise FileNotFoundError(f"output folder does not exist: {folder}")
    base = os.path.join(folder, os.path.basename(grasps_path(args.part)))
    formats = export.parse_formats(args.export) if args.export is not None else []
    tools = load_tools(args.tools)
    planned = run_isolated(plan_solids_and_summarise, args.part, tools, base, args.spacing, plan_options(args),
                           part_kwargs(args), not args.quiet, time_limit_s=args.time_limit, subject=args.part)
    outputs = [solid_output(base, name) for name, _, _ in planned]
    exports = [{fmt: export.default_output(output, fmt) for fmt in formats} for output in outputs]
    for targets in exports:  # every solid planned and every target checked before any file is written
        export.check_outputs(targets, "mcap")
    for (_, document, summary), output, targets in zip(planned, outputs, exports):
        _write(document, output, targets, summary, args)
    sys.stdout.flush()
    return 0


def plan_solids_and_summarise(part_path, tools, base, spacing, options, part_kwargs: dict, summarise: bool):
    """``[(name, document, summary text)]`` for each solid, as ``plan_and_summarise`` for one part."""
    from cadgrasp.io.file_names import solid_output
    from cadgrasp.planning.pipeline import solid_documents

    planned = solid_documents(part_path, tools, spacing=spacing, options=options, **part_kwargs)
    return [(name, document, _summary(result, solid_output(base, name), selection, document) if summarise else "")
            for name, result, selection, document in planned]


def print_summary(result, output: str, selection: dict | None = None, document: dict | None = None,
                  console=None) -> None:
    from rich.console import Console
    from rich.table import Table

    part = result.part
    console = console or Console(file=sys.stdout, highlight=False)
    for warning in part.warnings:
        console.print(f"warning: {warning}")
    size = " x ".join(f"{v:.1f}" for v in part.extent)
    which = part.path if part.solid is None else \
        f"{part.path} solid {part.solid.index + 1} of {part.solid.count}" + (f" ({part.solid.name})" if part.solid.name else "")
    console.print(f"{which}: {size} mm, {part.mass:.1f} g, {len(result.samples)} samples "
                  f"at {result.samples.spacing:.2f} mm")
    table = Table("tool", "family", "grasps", "best score", "best torque N*m", "rejected (samples)")
    for grasp_set in result.grasp_sets:
        rejected = ", ".join(f"{k} {v}" for k, v in sorted(grasp_set.rejected.items()) if v)
        best = (f"{grasp_set.score[0]:.3f}", f"{grasp_set.torque_nm[0]:.3g}") if len(grasp_set) else ("-", "-")
        table.add_row(grasp_set.tool.name, grasp_set.tool.family, str(len(grasp_set)), *best, rejected)
    console.print(table)
    if selection is not None:
        print_selection(console, selection)
    if document is not None and document.get("poses") is not None:
        print_poses(console, document)
    timing = ", ".join(f"{k} {v:.2f} s" for k, v in result.timings.items())
    console.print(f"wrote {output} ({timing})")


def _cell(value, fmt: str, none: str = "-") -> str:
    return none if value is None else format(value, fmt)


SELECTION_COLUMNS = ("rank", "tool", "grasps", "best safety factor", "best margin mm", "verdict")


def selection_cells(selection: dict) -> list[tuple[str, ...]]:
    """The tool-selection table as text cells (one tuple of ``SELECTION_COLUMNS`` per tool):
    qualifying tools ranked first, then each rejected tool with its reason."""
    rows = []
    for row in selection["tools"]:
        if row["best_force_safety_factor"] is None and row["grasps"]:
            sf = "not rated"
        else:
            sf = _cell(row["best_force_safety_factor"], ".2f")
        verdict = row["verdict"] if row["reason"] is None else f"{row['verdict']}: {row['reason']}"
        rows.append((_cell(row["rank"], "d"), row["tool"], str(row["grasps"]), sf,
                     _cell(row["best_margin_mm"], ".1f"), verdict))
    return rows


def print_selection(console, selection: dict) -> None:
    from rich.table import Table

    table = Table(*SELECTION_COLUMNS, title="tool selection")
    for cells in selection_cells(selection):
        table.add_row(*cells)
    console.print(table)
    console.print(selection["summary"])


#: Poses the summary describes (the file lists them all).
SHOWN_POSES = 3


def _axis_name(up) -> str:
    """``+Z`` for a part axis, else the rounded vector."""
    for i, name in enumerate("XYZ"):
        if abs(abs(up[i]) - 1.0) < 1e-6:
            return ("+" if up[i] > 0 else "-") + name
    return "(" + ", ".join(f"{c + 0.0:.2f}" for c in up) + ")"


def print_poses(console, document: dict) -> None:
    """For the most probable poses: the best tool and grasp as the part lies; then the tools that
    qualify in some poses only."""
    poses = document["poses"]
    if not poses:
        console.print("resting poses: none")
        return
    console.print(f"as it lies ({len(poses)} resting poses; picked from above):")
    for pose in poses[:SHOWN_POSES]:
        chance = "given" if pose["probability"] is None else f"{pose['probability']:.0%}"
        selection = pose["tool_selection"]
        head = f"  pose {pose['id']} ({chance}, part {_axis_name(pose['up'])} up): "
        if selection["recommended"] is None:
            console.print(head + "no tool can pick it from above")
            continue
        row = next(r for r in selection["tools"] if r["rank"] == 1)
        key = f"tool_{row['tool_index']}"
        point = document["point_sets"][key]["points"][f"point_{row['best_grasp']}"]
        console.print(head + f"{row['tool']} {key}.point_{row['best_grasp']}, score {point['score']:.3f} "
                             f"({len(pose['reachable'][key])} of its grasps reachable)")
    overall = [r["tool"] for r in document.get("tool_selection", {}).get("tools", []) if r["rank"] is not None]
    for tool in overall:
        ids = [pose["id"] for pose in poses
               if any(r["tool"] == tool and r["rank"] is not None for r in pose["tool_selection"]["tools"])]
        if len(ids) < len(poses):
            where = "in no pose" if not ids else "in poses " + ", ".join(map(str, ids))
            console.print(f"  {tool} qualifies only {where} (of {len(poses)})")
