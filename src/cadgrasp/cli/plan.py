"""``cadgrasp plan PART.step``: grasps for every tool, written as one JSON file."""
from __future__ import annotations

import functools
import os
import sys

from cadgrasp.cli import export
from cadgrasp.cli.common import WIDE_COLUMNS, add_plan_options, add_time_limit, part_kwargs, plan_options


def register(subparsers) -> None:
    parser = subparsers.add_parser("plan", help="plan grasps for one STEP part and write them as JSON")
    parser.add_argument("part", help="STEP file (.step / .stp)")
    parser.add_argument("-o", "--output", help="output JSON (default: PART_grasps.json beside the part); "
                                               "with --per-solid, the folder of the grasp files")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    parser.add_argument("--wide", action="store_true", help=f"print every column of the tables (the default "
                                                            f"from {WIDE_COLUMNS} terminal columns; below it "
                                                            f"they fit 80)")
    parser.add_argument("--export", help="also write these robot formats beside the JSON, comma-separated: "
                                         "csv, ros2-yaml, ros2-bag (see cadgrasp export)")
    parser.add_argument("--server", metavar="URL", help="plan through a grasp service (cadgrasp serve) at "
                                                      "unix:/path/to/socket or http://127.0.0.1:PORT; the same files "
                                                      "are written")
    add_time_limit(parser)
    add_plan_options(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    from cadgrasp.batch.isolated import run_isolated
    from cadgrasp.io.file_names import grasps_path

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
    if args.server is not None:
        document, summary = _served(args, output)
        _write(document, output, exports, summary, args)
        sys.stdout.flush()
        return 0
    # The part is planned in a child process (a crash or --time-limit ends it, not us); this
    # process writes the file, so an interrupted or failed run leaves none. The child reads the
    # tool files (a bad one fails it before any planning) while its reader reads the part.
    document, summary = run_isolated(plan_and_summarise, args.part, args.tools, output, args.spacing,
                                     functools.partial(plan_options, args), part_kwargs(args), _layout(args),
                                     time_limit_s=args.time_limit, subject=args.part)
    _write(document, output, exports, summary, args)
    sys.stdout.flush()
    return 0


def _layout(args) -> str | None:
    """What the summary prints: nothing (``--quiet``), every column (``--wide``) or as wide as the
    terminal is (``auto``)."""
    return None if args.quiet else "wide" if args.wide else "auto"


def _served(args, output: str) -> tuple[dict, str]:
    """The grasp document planned by the service at ``args.server``, and the summary to print:
    the tool selection and the file written (the service sends the grasp file only)."""
    import io
    import json
    import time

    from rich.console import Console

    from cadgrasp.cli.serve.client import plan_remote
    from cadgrasp.cli.summary import print_selection

    t0 = time.perf_counter()
    document = json.loads(plan_remote(args.server, args))
    if args.quiet:
        return document, ""
    buffer = io.StringIO()
    console = Console(file=buffer, highlight=False, width=Console(file=sys.stdout).width,
                      force_terminal=sys.stdout.isatty())
    for warning in document["meta"]["warnings"]:
        console.print(f"warning: {warning}")
    if document.get("tool_selection") is not None:
        print_selection(console, document["tool_selection"], wide=args.wide or console.width >= WIDE_COLUMNS)
    console.print(f"wrote {output} (planned by {args.server} in {time.perf_counter() - t0:.2f} s)")
    return document, buffer.getvalue()


def _write(document: dict, output: str, exports: dict, summary: str, args) -> None:
    """The grasp file, its robot formats, and what the child's summary and the writes print."""
    from cadgrasp.io.grasp_file import write_grasp_file

    write_grasp_file(document, output)
    written = export.write_exports(document, output, exports, args) if exports else []
    sys.stdout.write(summary)
    if not args.quiet:
        for path in written:
            print(f"wrote {path}")


def plan_and_summarise(part_path, tools, output, spacing, options, part_kwargs: dict, summarise: str | None):
    """The grasp document and the printed summary (text; empty when not ``summarise``, else in its
    layout, see ``_layout``). ``tools``: ToolSpecs, a tool file or folder, or None for the built-in
    catalogue. ``options``: PlanOptions, or a function that makes them (called once the reader has
    started: the option models' imports are then no longer on the reader's way)."""
    from cadgrasp.cli import read_ahead

    # Before the planners' imports: the part is read on the other core meanwhile.
    ahead = read_ahead.start(part_path, spacing, **part_kwargs)
    try:
        from cadgrasp.planning import pipeline

        options = options() if callable(options) else options

        if summarise:
            import rich.console  # noqa: F401 - the summary's, imported while the part is read
        if ahead is None:
            result, selection, document = pipeline.plan_document(part_path, tools, spacing=spacing,
                                                                 options=options, **part_kwargs)
        else:
            result, selection, document = pipeline.documented(_plan_read_ahead(ahead, tools, spacing, options))
    finally:
        if ahead is not None:
            ahead.stop()
    return document, _summary(result, output, selection, document, summarise) if summarise else ""


def _plan_read_ahead(ahead, tools, spacing, options):
    """The PlanResult of the part ``ahead`` reads: the planners made ready meanwhile, the reader's
    samples passed in, some families planned on the other core (``read_ahead.beside``)."""
    import time

    from cadgrasp.cli import read_ahead
    from cadgrasp.part.sampling import checked_spacing
    from cadgrasp.planning import pipeline

    t0 = time.perf_counter()
    tools = pipeline.tool_list(tools)
    pipeline.prepare(tools)  # while the reader reads: this work no longer waits for it
    part = ahead.part()
    load_time = time.perf_counter() - t0
    step = checked_spacing(part, spacing)
    result = pipeline.plan_part(part, tools, spacing=step, options=options, samples=lambda: ahead.samples(step),
                                beside=read_ahead.beside)
    result.timings = {"load": load_time, **result.timings}
    return result


def _summary(result, output: str, selection: dict, document: dict, layout: str = "auto") -> str:
    """What ``summary.print_summary`` prints, as text (a child process sends it to the parent)."""
    import io

    from rich.console import Console

    from cadgrasp.cli.summary import print_summary

    buffer = io.StringIO()
    width = Console(file=sys.stdout).width  # what printing straight to stdout would use
    print_summary(result, output, selection, document,
                  Console(file=buffer, highlight=False, width=width, force_terminal=sys.stdout.isatty()),
                  wide=True if layout == "wide" else None)
    return buffer.getvalue()


def run_per_solid(args) -> int:
    """One grasp file per solid: ``<folder>/<part stem>_<solid name>_grasps.json``."""
    if args.server is not None:
        raise ValueError("--per-solid is planned here, not by a server: leave out --server")
    from cadgrasp.batch.isolated import run_isolated
    from cadgrasp.io.file_names import grasps_path, solid_output
    from cadgrasp.tools import load_tools

    folder = args.output or os.path.dirname(os.path.abspath(args.part))
    if not os.path.isdir(folder):  # fail before the work, not after it
        raise FileNotFoundError(f"output folder does not exist: {folder}")
    base = os.path.join(folder, os.path.basename(grasps_path(args.part)))
    formats = export.parse_formats(args.export) if args.export is not None else []
    tools = load_tools(args.tools)
    planned = run_isolated(plan_solids_and_summarise, args.part, tools, base, args.spacing, plan_options(args),
                           part_kwargs(args), _layout(args), time_limit_s=args.time_limit, subject=args.part)
    outputs = [solid_output(base, name) for name, _, _ in planned]
    exports = [{fmt: export.default_output(output, fmt) for fmt in formats} for output in outputs]
    for targets in exports:  # every solid planned and every target checked before any file is written
        export.check_outputs(targets, "mcap")
    for (_, document, summary), output, targets in zip(planned, outputs, exports):
        _write(document, output, targets, summary, args)
    sys.stdout.flush()
    return 0


def plan_solids_and_summarise(part_path, tools, base, spacing, options, part_kwargs: dict,
                              summarise: str | None):
    """``[(name, document, summary text)]`` for each solid, as ``plan_and_summarise`` for one part."""
    from cadgrasp.io.file_names import solid_output
    from cadgrasp.planning.pipeline import solid_documents

    planned = solid_documents(part_path, tools, spacing=spacing, options=options, **part_kwargs)
    return [(name, document, _summary(result, solid_output(base, name), selection, document, summarise)
             if summarise else "")
            for name, result, selection, document in planned]
