"""``cadgrasp simulate PART.step [GRASPS.json]``: check grasps in PyBullet against a random baseline.

With a folder of parts, GRASPS is a folder of grasp files named ``<part stem>_grasps.json`` (what
``cadgrasp plan`` writes); parts without one are skipped. Writes PREFIX.csv and PREFIX.json (the
per-part, per-tool table) and PREFIX_trials.csv (one row per trial).
"""
from __future__ import annotations

import json
import os
import sys
import time

from .common import add_part_options, add_time_limit

STEP_SUFFIXES = (".step", ".stp")


def register(subparsers) -> None:
    parser = subparsers.add_parser("simulate", help="lift-and-perturb grasps in PyBullet, against random grasps")
    parser.add_argument("part", help="STEP file, or a folder of them")
    parser.add_argument("grasps", nargs="?", help="grasp JSON from `cadgrasp plan` (default: PART_grasps.json), "
                                                  "or a folder of <stem>_grasps.json when PART is a folder")
    parser.add_argument("-o", "--output", help="output prefix (default: beside the grasp file, <stem>_sim)")
    parser.add_argument("--quiet", action="store_true", help="print nothing but errors")
    group = parser.add_argument_group("trials")
    group.add_argument("--random", type=int, default=64, help="random baseline grasps per part and tool (default 64)")
    group.add_argument("--seed", type=int, default=0, help="seed of the random baseline and pose noise")
    group.add_argument("--noise-mm", type=float, default=2.0, help="pose-noise offset of our grasps, mm (default 2)")
    group.add_argument("--noise-deg", type=float, default=3.0, help="pose-noise tilt of our grasps, deg (default 3)")
    group.add_argument("--no-noise", action="store_true", help="skip the pose-noise trials")
    group.add_argument("--max-grasps", type=int, help="simulate at most this many of our grasps per tool (best first)")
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
    phys.add_argument("--lip-friction", type=float, default=0.5, help="friction of a vacuum lip on the part (0.5)")
    phys.add_argument("--cup-tilt-deg", type=float, default=10.0,
                      help="how far a cup's lip swivels onto a tilted surface, deg (default 10)")
    phys.add_argument("--decomposition", choices=("vhacd", "coacd"), default="vhacd",
                      help="convex decomposition of the part's collision shape (default vhacd)")
    phys.add_argument("--vhacd-resolution", type=int,
                      help="V-HACD voxels (default 1e6; 1e5 overfills inside corners by > 1 mm)")
    phys.add_argument("--vhacd-concavity", type=float,
                      help="V-HACD concavity (default 0.0005; PyBullet's own default is 0.0025)")
    add_time_limit(parser)
    add_part_options(parser)
    parser.set_defaults(run=run)


def _pairs(args) -> list[tuple[str, str]]:
    from ..errors import InputError

    if os.path.isdir(args.part):
        folder = args.grasps or args.part
        if not os.path.isdir(folder):
            raise InputError("with a folder of parts, GRASPS must be a folder of grasp files", subject=args.grasps)
        parts = sorted(f for f in os.listdir(args.part) if f.lower().endswith(STEP_SUFFIXES))
        if not parts:
            raise InputError("is a folder with no .step / .stp files", subject=args.part)
        return [(os.path.join(args.part, f), os.path.join(folder, os.path.splitext(f)[0] + "_grasps.json"))
                for f in parts]
    if not os.path.exists(args.part):
        raise InputError("part file not found", subject=args.part)
    grasps = args.grasps or os.path.splitext(args.part)[0] + "_grasps.json"
    if os.path.isdir(grasps):
        raise InputError("with one part, GRASPS must be a grasp file", subject=grasps)
    return [(args.part, grasps)]


def run(args) -> int:
    from ..atomic import write_text_atomic
    from ..errors import InputError
    from ..isolate import run_isolated
    from ..sim import report

    if args.random < 0 or (args.max_grasps is not None and args.max_grasps < 0):
        raise InputError("--random and --max-grasps must be >= 0")
    pairs = _pairs(args)
    folder_mode = len(pairs) > 1 or os.path.isdir(args.part)
    prefix = args.output or (os.path.join(args.part, "simulation") if folder_mode
                             else os.path.splitext(pairs[0][1])[0] + "_sim")
    started = time.perf_counter()
    all_rows, summary, notes = [], [], []
    for part_path, grasp_path in pairs:
        if args.total_time_limit is not None and time.perf_counter() - started > args.total_time_limit:
            notes.append(f"{part_path}: not simulated, --total-time-limit {args.total_time_limit:g} s reached")
            continue
        if not os.path.exists(grasp_path):
            if not folder_mode:
                raise InputError("grasp file not found (run `cadgrasp plan` first)", subject=grasp_path)
            notes.append(f"{part_path}: skipped, no grasp file {os.path.basename(grasp_path)}")
            continue
        try:
            # One child per part: a crash or --time-limit ends that part, and the files are written here.
            rows, part_summary, part_notes = run_isolated(simulate_part, args, part_path, grasp_path,
                                                          time_limit_s=args.time_limit, subject=part_path)
        except InputError as error:
            if not folder_mode:
                raise
            notes.append(f"skipped: {error}")
            continue
        all_rows.extend(rows)
        summary.extend(part_summary)
        notes.extend(part_notes)

    document = {"command": "cadgrasp " + " ".join(sys.argv[1:]) if sys.argv and sys.argv[0].endswith("cadgrasp")
                else None, "seed": args.seed, "pose": args.pose, "summary": summary, "totals": report.totals(summary),
                "notes": notes, "seconds": round(time.perf_counter() - started, 2)}
    write_text_atomic(prefix + ".json", json.dumps(document, indent=1, allow_nan=False) + "\n")
    write_text_atomic(prefix + ".csv", report.summary_csv(summary))
    write_text_atomic(prefix + "_trials.csv", _trials_csv(all_rows))
    if not args.quiet:
        report.print_table(summary)
        for note in notes:
            print(f"note: {note}")
        print(f"wrote {prefix}.csv, {prefix}.json, {prefix}_trials.csv ({document['seconds']} s)")
    return 0


def simulate_part(args, part_path: str, grasp_path: str):
    """One part's trials: ``(rows, summary rows, notes)``; progress lines go to stdout as they come."""
    from ..errors import InputError
    from ..part import load_part
    from ..sim import report
    from ..sim.world import SimOptions

    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))
    # Unset V-HACD options keep SimOptions' defaults (the one place they are stated).
    vhacd = {k: v for k, v in (("vhacd_resolution", args.vhacd_resolution),
                               ("vhacd_concavity", args.vhacd_concavity)) if v is not None}
    document = report.read_grasp_file(grasp_path)
    up = None
    if args.pose is not None:
        document, up = as_it_lies(document, args.pose, grasp_path)
    meta = document.get("meta") or {}
    density = args.density
    if density is None and args.material is None and meta.get("density"):
        density = float(meta["density"])  # simulate the part the grasps were planned for
    unit = args.unit or _planned_unit(meta)
    part = load_part(part_path, density=density, material=args.material, unit=unit,
                     allow_assembly=args.allow_assembly)
    planned = meta.get("mass")
    if planned and abs(part.mass - planned) > 0.01 * planned:
        raise InputError(f"weighs {part.mass:.1f} g but its grasp file was planned for {planned:.1f} g "
                         "(another part, unit or density?)", subject=part_path)
    run_meta = meta.get("run") or {}
    accel = args.accel if args.accel is not None else float(run_meta.get("acceleration", 5.0))
    sim = SimOptions(lift_mm=args.lift_mm, acceleration=accel, perturb_factor=args.perturb,
                     lip_friction=args.lip_friction, cup_tilt_deg=args.cup_tilt_deg,
                     decomposition=args.decomposition, up=up, **vhacd).validate()
    options = report.RunOptions(n_random=args.random if up is None else 0, noise_mm=args.noise_mm,
                                noise_deg=args.noise_deg,
                                noisy=not args.no_noise, max_grasps=args.max_grasps, seed=args.seed,
                                sim=sim)
    say(f"{part_path}: {part.mass:.1f} g, {len(document['point_sets'])} tools")
    return report.simulate_document(
        part, document, options, source=part_path,
        log=lambda s: say(f"  {s['tool']}: ours {s['n_ours']} lift {report._cell(s['ours_lift_pct'])}% "
                          f"+perturb {report._cell(s['ours_perturb_pct'])}%, random {s['n_random']} "
                          f"lift {report._cell(s['random_lift_pct'])}% ({s['trials_per_s']} trials/s)"))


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


def as_it_lies(document: dict, pose_id: str, source: str) -> tuple[dict, tuple]:
    """The grasp file cut to the grasps reachable in resting pose ``pose_id`` (each tool's points in
    the pose's order) and the pose's world up in the part frame."""
    from ..export.picks import find_pose

    pose = find_pose(document, pose_id, source)
    point_sets = {}
    for key, entry in document["point_sets"].items():
        points = entry.get("points") or {}
        reachable = [name for name in pose["reachable"].get(key, []) if name in points]
        point_sets[key] = {**entry, "points": {name: points[name] for name in reachable}}
    return {**document, "point_sets": point_sets}, tuple(float(c) for c in pose["up"])
