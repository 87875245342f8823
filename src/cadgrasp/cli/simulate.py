"""``cadgrasp simulate PART.step [GRASPS.json]``: check grasps in PyBullet against a random baseline.

With a folder of parts, GRASPS is a folder of grasp files named ``<part stem>_grasps.json`` (what
``cadgrasp plan`` writes); parts without one are skipped. Writes PREFIX.csv and PREFIX.json (the
per-part, per-tool table) and PREFIX_trials.csv (one row per trial). Each part runs in an isolated child, whose trials run on
``--jobs`` worker processes; Ctrl-C writes the trials done so far (the JSON says ``"complete":
false``) and exits 130.
"""
from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field

from cadgrasp.io.file_names import STEP_SUFFIXES, grasps_path
from cadgrasp.cli.common import WIDE_COLUMNS, add_part_options, add_time_limit

#: Our grasps simulated per tool by default (the best ranked), and random baseline grasps per part.
DEFAULT_MAX_GRASPS = 10
DEFAULT_RANDOM = 32


def register(subparsers) -> None:
    parser = subparsers.add_parser("simulate", help="lift-and-perturb grasps in PyBullet, against random grasps")
    parser.add_argument("part", help="STEP file, or a folder of them")
    parser.add_argument("grasps", nargs="?", help="grasp JSON from `cadgrasp plan` (default: PART_grasps.json), "
                                                  "or a folder of <stem>_grasps.json when PART is a folder")
    parser.add_argument("-o", "--output", help="output prefix (default: beside the grasp file, <stem>_sim)")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    parser.add_argument("--wide", action="store_true",
                        help=f"print the full table (the default from {WIDE_COLUMNS} terminal columns)")
    parser.add_argument("--jobs", type=int, help="worker processes for the trials (default: the usable cores)")
    group = parser.add_argument_group("trials")
    group.add_argument("--tool", action="append", metavar="NAME",
                       help="simulate only this tool (repeatable; default: every tool of the grasp file)")
    group.add_argument("--random", type=int, default=DEFAULT_RANDOM,
                       help=f"random baseline grasps per part and tool (default {DEFAULT_RANDOM})")
    group.add_argument("--seed", type=int, default=0, help="seed of the random baseline and pose noise")
    group.add_argument("--noise-mm", type=float, default=2.0, help="pose-noise offset of our grasps, mm (default 2)")
    group.add_argument("--noise-deg", type=float, default=3.0, help="pose-noise tilt of our grasps, deg (default 3)")
    group.add_argument("--no-noise", action="store_true", help="skip the pose-noise trials")
    group.add_argument("--noisy-copies", type=_positive_count, default=1,
                       help="pose-noise trials per grasp, each its own draw (default 1)")
    group.add_argument("--max-grasps", type=_count_or_all, default=DEFAULT_MAX_GRASPS,
                       help=f"simulate at most this many of our grasps per tool, best first "
                            f"(default {DEFAULT_MAX_GRASPS}; 'all' for every one)")
    group.add_argument("--pose", metavar="K",
                       help="the part as it lies in resting pose K of each grasp file: only the grasps reachable "
                            "there, gravity along the pose's down, lifted along its up; no random baseline")
    group.add_argument("--total-time-limit", type=float, metavar="S",
                       help="folder runs: start no new part after this many seconds")
    phys = parser.add_argument_group("physics")
    phys.add_argument("--lift-mm", type=float, default=50.0, help="lift height, mm (default 50)")
    phys.add_argument("--accel", type=float, default=None,
                      help="lift acceleration, m/s^2 (default: the grasp file's planning acceleration)")
    phys.add_argument("--perturb", type=float, default=1.0, help="lateral force as a multiple of m*g (default 1)")
    phys.add_argument("--lip-friction", type=float, default=None,
                      help="friction of every vacuum lip on the part (default: each tool's friction_coefficient, "
                           "0.5 unless its tool file says)")
    phys.add_argument("--cup-tilt-deg", type=float, default=10.0,
                      help="how far a cup's lip swivels onto a tilted surface, deg (default 10)")
    phys.add_argument("--decomposition", choices=("vhacd", "coacd"), default="vhacd",
                      help="convex decomposition of the part's collision shape (default vhacd)")
    phys.add_argument("--vhacd-resolution", type=int,
                      help="V-HACD voxels (default 1e6; 1e5 overfills inside corners by > 1 mm)")
    phys.add_argument("--vhacd-concavity", type=float,
                      help="V-HACD concavity (default 0.0005; PyBullet's own default is 0.0025)")
    add_time_limit(parser)
    add_part_options(parser, planned=True)
    parser.set_defaults(run=run)


def _pairs(args) -> list[tuple[str, str]]:
    from cadgrasp.core.errors import InputError

    if os.path.isdir(args.part):
        folder = args.grasps or args.part
        if not os.path.isdir(folder):
            raise InputError("with a folder of parts, GRASPS must be a folder of grasp files", subject=args.grasps)
        parts = sorted(f for f in os.listdir(args.part) if f.lower().endswith(STEP_SUFFIXES))
        if not parts:
            raise InputError("is a folder with no .step / .stp files", subject=args.part)
        return [(os.path.join(args.part, f), os.path.join(folder, grasps_path(f)))
                for f in parts]
    if not os.path.exists(args.part):
        raise InputError("part file not found", subject=args.part)
    grasps = args.grasps or grasps_path(args.part)
    if os.path.isdir(grasps):
        raise InputError("with one part, GRASPS must be a grasp file", subject=grasps)
    return [(args.part, grasps)]


@dataclass
class _Outcome:
    """What the parts' trials gave: one row per trial, one summary row per part and tool, notes,
    and whether every trial ran (False after Ctrl-C)."""

    rows: list = field(default_factory=list)
    summary: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    complete: bool = True


def run(args) -> int:
    _check_counts(args)
    pairs = _pairs(args)
    folder_mode = len(pairs) > 1 or os.path.isdir(args.part)
    prefix = args.output or (os.path.join(args.part, "simulation") if folder_mode
                             else os.path.splitext(pairs[0][1])[0] + "_sim")
    started = time.perf_counter()
    outcome = _simulate_pairs(args, pairs, folder_mode, started)
    seconds = time.perf_counter() - started
    if args.tool and folder_mode and not any(r["tool"] in args.tool for r in outcome.summary):
        outcome.notes.append(f"no grasp file has a tool named {', '.join(map(repr, args.tool))}")
    _write_outputs(args, prefix, outcome, seconds)
    if not args.quiet:
        _print_outcome(args, prefix, outcome, seconds)
    return 0 if outcome.complete else 130


def _check_counts(args) -> None:
    from cadgrasp.core.errors import InputError

    if args.random < 0 or (args.max_grasps is not None and args.max_grasps < 0):
        raise InputError("--random and --max-grasps must be >= 0")
    if args.jobs is not None and args.jobs < 1:
        raise InputError("--jobs must be >= 1")


def _simulate_pairs(args, pairs: list, folder_mode: bool, started: float) -> _Outcome:
    """Each part's trials in a child of its own (a crash or --time-limit ends that part); in a folder
    run a part that cannot run is a note, not the end of the run."""
    from cadgrasp.core.errors import InputError
    from cadgrasp.batch.isolated import run_isolated

    outcome = _Outcome()
    with _FirstInterruptWaits():
        try:
            for part_path, grasp_path in pairs:
                if not outcome.complete:
                    break
                if args.total_time_limit is not None and time.perf_counter() - started > args.total_time_limit:
                    outcome.notes.append(f"{part_path}: not simulated, --total-time-limit "
                                         f"{args.total_time_limit:g} s reached")
                    continue
                if not os.path.exists(grasp_path):
                    if not folder_mode:
                        raise InputError("grasp file not found (run `cadgrasp plan` first)", subject=grasp_path)
                    outcome.notes.append(f"{part_path}: skipped, no grasp file {os.path.basename(grasp_path)}")
                    continue
                try:
                    rows, part_summary, part_notes, outcome.complete = run_isolated(
                        simulate_part, args, part_path, grasp_path, time_limit_s=args.time_limit, subject=part_path)
                except InputError as error:
                    if not folder_mode:
                        raise
                    outcome.notes.append(f"skipped: {error}")
                    continue
                outcome.rows.extend(rows)
                outcome.summary.extend(part_summary)
                outcome.notes.extend(part_notes)
        except KeyboardInterrupt:  # a second Ctrl-C: the parts done before are still written
            outcome.complete = False
    return outcome


def _write_outputs(args, prefix: str, outcome: _Outcome, seconds: float) -> None:
    """PREFIX.json, PREFIX.csv (the summary) and PREFIX_trials.csv, each written atomically."""
    from cadgrasp.io.atomic import write_text_atomic
    from cadgrasp.sim import report

    command = "cadgrasp " + " ".join(sys.argv[1:]) if sys.argv and sys.argv[0].endswith("cadgrasp") else None
    document = {"command": command, "seed": args.seed, "pose": args.pose, "complete": outcome.complete,
                "summary": outcome.summary, "totals": report.totals(outcome.summary), "notes": outcome.notes,
                "seconds": round(seconds, 2),
                "trials_per_s": round(len(outcome.rows) / seconds, 1) if seconds > 0 else None}
    write_text_atomic(prefix + ".json", json.dumps(document, indent=1, allow_nan=False) + "\n")
    write_text_atomic(prefix + ".csv", report.summary_csv(outcome.summary))
    write_text_atomic(prefix + "_trials.csv", _trials_csv(outcome.rows))


def _print_outcome(args, prefix: str, outcome: _Outcome, seconds: float) -> None:
    from rich.console import Console

    from cadgrasp.sim import report

    console = Console(highlight=False)
    report.print_table(outcome.summary, console, wide=args.wide or console.width >= WIDE_COLUMNS)
    for note in outcome.notes:
        print(f"note: {note}")
    state = "" if outcome.complete else "interrupted: the trials done so far are "
    print(f"{state}wrote {prefix}.csv, {prefix}.json, {prefix}_trials.csv "
          f"({len(outcome.rows)} trials in {seconds:.1f} s)")


def _count_or_all(text: str) -> int | None:
    import argparse

    if text.strip().lower() == "all":
        return None
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'all', got {text!r}") from None


def _positive_count(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= 1000:
        raise argparse.ArgumentTypeError(f"expected a whole number in 1..1000, got {text!r}")
    return value


class _FirstInterruptWaits:
    """While the parts run, the first Ctrl-C does not stop this process: the part's child gets it too
    (one process group), stops its trials and returns those done, which are then written. A second
    Ctrl-C stops at once."""

    def __enter__(self):
        import signal

        def first(signum, frame):
            signal.signal(signal.SIGINT, signal.default_int_handler)
            print("interrupted: writing the trials done so far (Ctrl-C again to stop now)", file=sys.stderr)

        self._signal = signal
        try:
            self._previous = signal.signal(signal.SIGINT, first)
        except ValueError:  # not the main thread: leave Ctrl-C as it is
            self._previous = None
        return self

    def __exit__(self, *exc):
        if self._previous is not None:
            self._signal.signal(self._signal.SIGINT, self._previous)


def simulate_part(args, part_path: str, grasp_path: str):
    """One part's trials: ``(rows, summary rows, notes, complete)``; a progress bar per tool on a
    terminal, one line per tool otherwise. ``complete`` is False when Ctrl-C stopped the trials."""
    from cadgrasp.io.grasp_file import read_grasp_file
    from cadgrasp.sim import runner
    from cadgrasp.trials import part_trials

    document = read_grasp_file(grasp_path, need_tools=True)
    if args.tool and not os.path.isdir(args.part):
        _check_tool_names(args.tool, document, grasp_path)
    up, reasons = None, None
    if args.pose is not None:
        document, up, reasons = as_it_lies(document, args.pose, grasp_path)
    part = _planned_part(args, part_path, document.get("meta") or {})
    options = _run_options(args, document.get("meta") or {}, up)
    with _Display(args.quiet) as show, runner.Runner(args.jobs or runner.default_jobs()) as trial_runner:
        show.say(f"{part_path}: {part.mass:.1f} g, {len(document['point_sets'])} tools")
        return part_trials.simulate_document(part, document, options, source=part_path, trial_runner=trial_runner,
                                             progress=show.progress(os.path.basename(part_path)),
                                             tools=args.tool, log=show.tool_line, no_grasp_reasons=reasons)


def _planned_part(args, part_path: str, meta: dict):
    """The part as its grasps were planned: the grasp file's density and unit unless the options
    say otherwise; a mass that differs from the planned one by over 1 % is refused."""
    from cadgrasp.core.errors import InputError
    from cadgrasp.part.model import load_part

    density = args.density
    if density is None and args.material is None and meta.get("density"):
        density = float(meta["density"])  # simulate the part the grasps were planned for
    part = load_part(part_path, density=density, material=args.material, unit=args.unit or _planned_unit(meta),
                     allow_assembly=args.allow_assembly)
    planned = meta.get("mass")
    if planned and abs(part.mass - planned) > 0.01 * planned:
        given = args.density is not None or args.material is not None
        why = (f"; it was planned at {float(meta['density']):g} g/cm^3: leave out --density and --material "
               "to use that" if given and meta.get("density") else " (another part, unit or density?)")
        raise InputError(f"weighs {part.mass:.1f} g but its grasp file was planned for {planned:.1f} g{why}",
                         subject=part_path)
    return part


def _run_options(args, meta: dict, up):
    """The trials' options: the physics from the command line, the lift acceleration from the grasp
    file's planning unless given; no random baseline for a part as it lies (``up``)."""
    from cadgrasp.sim.world import SimOptions
    from cadgrasp.trials import part_trials

    # Unset V-HACD options keep SimOptions' defaults (the one place they are stated).
    vhacd = {k: v for k, v in (("vhacd_resolution", args.vhacd_resolution),
                               ("vhacd_concavity", args.vhacd_concavity)) if v is not None}
    run_meta = meta.get("run") or {}
    accel = args.accel if args.accel is not None else float(run_meta.get("acceleration", 5.0))
    sim = SimOptions(lift_mm=args.lift_mm, acceleration=accel, perturb_factor=args.perturb,
                     lip_friction=args.lip_friction, cup_tilt_deg=args.cup_tilt_deg,
                     decomposition=args.decomposition, up=up, **vhacd).validate()
    return part_trials.RunOptions(n_random=args.random if up is None else 0, noise_mm=args.noise_mm,
                                  noise_deg=args.noise_deg, noisy=not args.no_noise,
                                  noisy_copies=args.noisy_copies, max_grasps=args.max_grasps,
                                  seed=args.seed, sim=sim)


def _check_tool_names(names: list[str], document: dict, path: str) -> None:
    from cadgrasp.core.errors import InputError

    known = [(entry.get("tool") or {}).get("name") or entry.get("tool_name") for entry in document["point_sets"].values()]
    missing = [n for n in names if n not in known]
    if missing:
        raise InputError(f"has no tool named {', '.join(map(repr, missing))} (it has: "
                         f"{', '.join(repr(k) for k in known if k)})", subject=path)


class _Display:
    """What a part's run prints: a rich progress bar per tool on a terminal (trials/s, time left), one
    line per tool otherwise."""

    def __init__(self, quiet: bool):
        from rich.console import Console

        self.quiet = quiet
        self.bars = None
        console = Console(stderr=True)
        if not quiet and console.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, ProgressColumn, TextColumn, \
                TimeRemainingColumn
            from rich.text import Text

            class Rate(ProgressColumn):
                def render(self, task):
                    speed = task.finished_speed or task.speed
                    return Text("" if speed is None else f"{speed:.1f} trials/s")

            self.bars = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), Rate(),
                                 TimeRemainingColumn(), console=console)

    def __enter__(self):
        if self.bars is not None:
            self.bars.start()
        return self

    def __exit__(self, *exc):
        if self.bars is not None:
            self.bars.stop()

    def say(self, text: str) -> None:
        if self.quiet:
            return
        if self.bars is not None:
            self.bars.console.print(text, highlight=False)
        else:
            print(text, flush=True)

    def progress(self, part_name: str):
        bars = self.bars
        if bars is None:
            return None

        class Bars:
            def add(self, label: str, total: int):
                return bars.add_task(f"{part_name} {label}", total=total)

            def advance(self, task, n: int) -> None:
                bars.update(task, advance=n)

        return Bars()

    def tool_line(self, row: dict) -> None:
        if self.quiet or self.bars is not None:
            return
        print(f"  {tool_line(row)}", flush=True)


def tool_line(row: dict) -> str:
    """One tool's summary row in words; the kinds of trial that did not run are left out."""
    from cadgrasp.sim.report import cell

    ran = []
    if row.get("no_grasps"):
        ran.append(f"no grasps ({row['no_grasps']})")
    else:
        ran.append(f"ours {row['n_ours']} lift {cell(row['ours_lift_pct'])}% "
                   f"+perturb {cell(row['ours_perturb_pct'])}%")
    for kind in ("random", "noisy"):
        if row.get(f"n_{kind}"):
            ran.append(f"{kind} {row[f'n_{kind}']} lift {cell(row[f'{kind}_lift_pct'])}%")
    rate = f" ({row['trials_per_s']} trials/s)" if row.get("trials_per_s") and not row.get("no_grasps") else ""
    return f"{row['tool']}: " + ", ".join(ran) + rate


def _planned_unit(meta: dict) -> str | None:
    """The --unit the grasp file was planned with ("mm (override of inch)" -> "mm"), so a folder run
    loads every part as it was planned without one --unit for all of them."""
    text = str(meta.get("file_unit") or "")
    if "override" not in text:
        return None
    return text.split("(", 1)[0].strip() or None


def _trials_csv(rows: list[dict]) -> str:
    import csv
    import io

    keys = []
    for row in rows:
        keys.extend(k for k in row if k not in keys)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def as_it_lies(document: dict, pose_id: str, source: str) -> tuple[dict, tuple, dict]:
    """The grasp file cut to the grasps reachable in resting pose ``pose_id`` (each tool's points in
    the pose's order), the pose's world up in the part frame, and per tool name left with no grasp
    why: none of its grasps is reachable there (the pose's reason when it says why)."""
    from cadgrasp.export.picks import find_pose

    pose = find_pose(document, pose_id, source)
    in_pose = {row.get("tool"): row.get("reason") for row in (pose.get("tool_selection") or {}).get("tools", [])}
    point_sets, reasons = {}, {}
    for key, entry in document["point_sets"].items():
        points = entry.get("points") or {}
        reachable = [name for name in pose["reachable"].get(key, []) if name in points]
        point_sets[key] = {**entry, "points": {name: points[name] for name in reachable}}
        if points and not reachable:
            name = (entry.get("tool") or {}).get("name") or entry.get("tool_name")
            why = in_pose.get(name) or ""
            # The pose's own reason when it speaks of reach (it counts the causes), else the fact.
            reasons[name] = (f"pose {pose['id']}: {why}" if "reachable" in why else
                             f"none of its {len(points)} grasps is reachable from above in pose {pose['id']}")
    return {**document, "point_sets": point_sets}, tuple(float(c) for c in pose["up"]), reasons
