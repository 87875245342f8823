"""``cadgrasp batch PARTS -o OUT_DIR``: plan a whole part catalogue, one grasp file per part.

Exit 0 when every part planned, 3 when some failed (their rows in summary.csv say why), 2 when
the batch could not start (no parts, bad tool file, bad manifest, bad option).
"""
from __future__ import annotations

import os
import sys

from cadgrasp.cli.common import add_plan_options, add_time_limit, part_kwargs, plan_options


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "batch", help="plan every STEP part of a folder or list; one JSON per part plus summary.csv/.json")
    parser.add_argument("parts", help="folder (searched recursively for .step/.stp) or a text file with one "
                                      "part path per line (# comments)")
    parser.add_argument("-o", "--output", required=True, help="output folder (created; sub-folders mirror "
                                                              "the input's)")
    parser.add_argument("--manifest", help="CSV with columns path,material,density,unit: per-part overrides "
                                           "(empty cell: the command-line value)")
    parser.add_argument("--jobs", type=int, help="worker processes (default: the CPUs available)")
    parser.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786): plan on that cluster "
                                            "instead of local processes; needs cadgrasp[batch]")
    parser.add_argument("--resume", action="store_true",
                        help="skip parts whose grasp file is newer than the part and the tool file and was "
                             "made with the same tools, density and options")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    add_time_limit(parser)
    add_plan_options(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    from cadgrasp.batch import find_parts, run_batch

    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {args.jobs}")
    if args.jobs is not None and args.scheduler:
        raise ValueError("give --jobs or --scheduler, not both (the cluster decides its own workers)")
    parts = find_parts(args.parts)
    kwargs = dict(tools=args.tools, spacing=args.spacing, options=plan_options(args), part_kwargs=part_kwargs(args),
                  manifest=args.manifest, jobs=args.jobs, scheduler=args.scheduler, resume=args.resume,
                  source=args.parts, time_limit_s=args.time_limit, per_solid=args.per_solid)
    if args.quiet or not sys.stderr.isatty():
        report = run_batch(parts, args.output, **kwargs)
    else:
        report = _with_progress(parts, args.output, kwargs)
    if not args.quiet:
        _print_report(report)
    return report.exit_code


def _with_progress(parts, out_dir, kwargs):
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from cadgrasp.batch import run_batch

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               TextColumn("{task.fields[failed]} failed"), TimeRemainingColumn())
    with Progress(*columns, console=Console(stderr=True), transient=False) as bar:
        task = bar.add_task("planning", total=len(parts), failed=0)
        failed = 0

        def advance(row):
            nonlocal failed
            failed += row.status != "ok"
            bar.update(task, advance=1, failed=failed, description=os.path.basename(row.path))

        report = run_batch(parts, out_dir, progress=advance, **kwargs)
        bar.update(task, description="planned")
    return report


def _print_report(report) -> None:
    counts = report.counts
    resumed = f", {counts['resumed']} kept from an earlier run" if counts["resumed"] else ""
    print(f"{counts['parts']} parts: {counts['ok']} ok, {counts['error']} failed{resumed} "
          f"in {report.seconds:.1f} s")
    for row in report.rows:
        if row.status != "ok":
            print(f"  failed: {row.error}" if row.path in (row.error or "") else f"  failed: {row.path}: {row.error}")
    print(f"wrote {os.path.join(report.out_dir, 'summary.csv')} and summary.json")
