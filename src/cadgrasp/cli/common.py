"""Options shared by the subcommands that load a part and plan grasps."""
from __future__ import annotations

import argparse

from cadgrasp.core.physics import DEFAULT_ACCELERATION, DEFAULT_SAFETY_FACTOR

#: Terminal width from which ``plan`` and ``simulate`` print their wide layout (below it, 80 columns).
WIDE_COLUMNS = 120


def add_part_options(parser: argparse.ArgumentParser, planned: bool = False) -> None:
    """The options that say how to read a part; ``planned``: the command reads a grasp file too,
    whose density is the default (the part the grasps were planned for)."""
    default = ("the density the grasp file was planned with; 7.85, steel, for a file without one"
               if planned else "7.85, steel")
    group = parser.add_argument_group("part")
    group.add_argument("--density", type=float, help=f"material density in g/cm^3 (default: {default})")
    group.add_argument("--material", help="material name instead of --density (steel, aluminium, abs, ...)")
    group.add_argument("--unit", help="the unit the file's numbers are really in, when its header is wrong "
                                      "(mm, cm, m, inch, foot)")
    group.add_argument("--allow-assembly", action="store_true",
                       help="treat a STEP assembly as one rigid body instead of refusing it")


def positive_seconds(text: str) -> float:
    import argparse
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


def add_time_limit(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--time-limit", type=positive_seconds, metavar="S",
                        help="seconds one part may take; a part that takes longer is stopped with "
                             "exit 2 (batch: an error row) and nothing is written for it")


def add_plan_options(parser: argparse.ArgumentParser) -> None:
    add_part_options(parser)
    group = parser.add_argument_group("planning")
    group.add_argument("--per-solid", action="store_true",
                       help="plan each solid of a multi-solid file (an assembly, a kit of parts) as its own part: "
                            "one grasp file per solid, PART_<solid>_grasps.json, in the solid's own frame with "
                            "its placement recorded")
    group.add_argument("--tools", help="tool file (one tool or a list, native or thesis format) or a folder "
                                       "of them; default: the built-in catalogue")
    group.add_argument("--spacing", type=float, help="surface sample spacing in mm (default: part diagonal "
                                                     "/ 60, clamped to 1..5 mm)")
    group.add_argument("--resolution", type=float, default=1.0, help="height-map cell size in mm (default 1)")
    group.add_argument("--safety", type=float, default=DEFAULT_SAFETY_FACTOR,
                       help=f"force safety factor S (default {DEFAULT_SAFETY_FACTOR})")
    group.add_argument("--accel", type=float, default=DEFAULT_ACCELERATION,
                       help=f"lift acceleration in m/s^2 (default {DEFAULT_ACCELERATION})")
    group.add_argument("--min-margin", type=float, default=0.5,
                       help="mm a grasp must survive sliding in its plane (default 0.5)")
    group.add_argument("--no-cluster", action="store_true", help="export every valid sample, unclustered")
    group.add_argument("--approach-mm", type=float, default=50.0,
                       help="pre-grasp pose this far from the TCP along the approach, mm (default 50)")
    group.add_argument("--retreat-mm", type=float, default=50.0,
                       help="retreat pose this far from the TCP, mm (default 50)")
    group = parser.add_argument_group("resting poses (the part lies on a table, picked from above)")
    group.add_argument("--poses", choices=("stable", "none"), default="stable",
                       help="stable: the part's stable resting poses and the grasps reachable in each "
                            "(default); none: no poses section")
    group.add_argument("--up", metavar="X,Y,Z",
                       help="one pose instead: the part as modelled with this part-frame axis up "
                            "(a fixture or a known orientation)")
    group.add_argument("--max-tilt", type=float, default=60.0,
                       help="deg a reachable grasp's approach may tilt from up (default 60)")
    group = parser.add_argument_group("robustness (the share of perturbed placements that still pass)")
    group.add_argument("--noise-mm", type=float, default=2.0,
                       help="placement error across the approach, mm (default 2)")
    group.add_argument("--noise-deg", type=float, default=3.0, help="tilt of the approach, deg (default 3)")
    group.add_argument("--robustness-samples", type=int, default=32,
                       help="perturbed placements per grasp (default 32; 0: no robustness)")
    group.add_argument("--min-robustness", type=float, default=0.9,
                       help="share of them a grasp needs to be reachable in a resting pose (default 0.9)")


def _axis(text: str | None) -> tuple | None:
    if text is None:
        return None
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise ValueError(f"--up expects three numbers X,Y,Z, got {text!r}")
    return values


def part_kwargs(args) -> dict:
    return {"density": args.density, "material": args.material, "unit": args.unit,
            "allow_assembly": args.allow_assembly}


def plan_options(args):
    """The PlanOptions of the parsed arguments (imported here: the planners pull in trimesh)."""
    from cadgrasp.families.planning import PlanOptions

    return PlanOptions(resolution_mm=args.resolution, safety_factor=args.safety, acceleration=args.accel,
                       min_margin_mm=args.min_margin,
                       cluster=not args.no_cluster, approach_mm=args.approach_mm,
                       retreat_mm=args.retreat_mm, poses=args.poses, up=_axis(args.up),
                       max_tilt_deg=args.max_tilt, noise_mm=args.noise_mm, noise_deg=args.noise_deg,
                       robustness_samples=args.robustness_samples,
                       min_robustness=args.min_robustness).validate()
