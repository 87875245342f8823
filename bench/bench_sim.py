"""Simulation speed: trials per second of gripper and vacuum tools, on one process and on a pool.

    python bench/bench_sim.py [--jobs 1 2] [--max-grasps 10] [--random 16] [part.step ...]

Default parts: examples/mounting_plate.step and, when ../shared/cad is there, four of its parts with
grippers, cups and foam grasps (a 39-hull fork lever, a key, a disc, a bracket). Each part is planned
with the built-in catalogue (`cadgrasp plan`, into a temporary folder), then its trials run with
each --jobs value. Prints per part and family: trials, wall seconds, trials/s on the wall clock, and
CPU seconds per trial in the workers (what a core costs a trial, whatever else the machine runs);
then the same over all parts. Also profiles one gripper trial of the first part: steps per phase,
ms per step, contact points, hull count, solver iterations and time step.

Timings move with the machine's load: compare numbers from one run, and read the load average printed.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED_CAD = ROOT.parent / "shared" / "cad"
DEFAULT_SHARED = ["caxif_b1_fork_lever.stp", "caxif_k1_key_inch.stp", "occt_disc_center_hole.step",
                  "caxif_as1_lbracket.stp"]


def _plan(part: str, folder: str) -> str:
    out = os.path.join(folder, Path(part).stem + "_grasps.json")
    subprocess.run([sys.executable, "-m", "cadgrasp", "plan", part, "-o", out, "--quiet", "--allow-assembly"],
                   check=True, env={**os.environ, "PYTHONPATH": str(ROOT / "src")})
    return out


def _cpu(summary: list[dict]) -> tuple[int, float]:
    """(trials, CPU seconds the workers spent on them) over summary rows."""
    return (sum(r["n_ours"] + r["n_random"] + r["n_noisy"] for r in summary),
            sum(r["cpu_seconds"] for r in summary))


def _profile(part, document) -> None:
    from cadgrasp.families.gripper import simulation as gripper
    from cadgrasp.trials import part_trials
    from cadgrasp.sim.world import CONTACT_BREAKING_THRESHOLD_M, PartWorld, SimOptions, lift_profile

    sets = [s for s in part_trials.tool_sets(document, part.path)
            if s[1] is not None and s[1].family == "gripper" and s[2]]
    if not sets:
        return
    _, tool, points, _ = sets[0]
    pos, rot = part_trials.grasp_poses(points[:1])
    with PartWorld(part, SimOptions()) as world:
        p, original = world.p, world.p.stepSimulation
        count = {"steps": 0, "seconds": 0.0, "contacts": []}

        def counted():
            t0 = time.process_time()
            original()
            count["seconds"] += time.process_time() - t0
            count["steps"] += 1
            count["contacts"].append(len(p.getContactPoints(bodyA=world.body)))

        p.stepSimulation = counted
        trial = gripper.run_trial(world, gripper.GripperTool.of(tool), pos[0], rot[0, :, 2], rot[0, :, 0],
                                  gripper.jaw_from_point(points[0]))
        options = world.options
        contacts = np.array(count["contacts"])
        print(f"profile of one gripper trial ({tool.name}, {trial.code}): {len(world.hulls)} hulls, time step "
              f"{options.timestep_s * 1000:.2f} ms, {gripper._SOLVER_ITERATIONS} solver iterations, pads "
              f"{gripper._PAD_CELLS} x {gripper._PAD_CELLS} cells, contact breaking threshold "
              f"{CONTACT_BREAKING_THRESHOLD_M * 1000:g} mm")
        phases = {"settle": options.steps(options.settle_s), "lift": len(lift_profile(options)),
                  "hold": options.steps(options.hold_s), "push": options.steps(options.perturb_s),
                  "hold after push": options.steps(options.hold_s)}
        held = sum(phases.values())
        print(f"  steps {count['steps']} (closing and squeeze ramp {count['steps'] - held}, "
              + ", ".join(f"{k} {v}" for k, v in phases.items()) + ")")
        print(f"  {1000 * count['seconds'] / max(count['steps'], 1):.2f} ms CPU per step, contact points per step: "
              f"median {np.median(contacts):.0f}, max {contacts.max()}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("parts", nargs="*")
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--max-grasps", type=int, default=10)
    parser.add_argument("--random", type=int, default=16)
    parser.add_argument("--no-profile", action="store_true")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT / "src"))
    from cadgrasp.io.grasp_file import read_grasp_file
    from cadgrasp.part.model import load_part
    from cadgrasp.trials import part_trials
    from cadgrasp.sim import runner

    parts = args.parts or [str(ROOT / "examples" / "mounting_plate.step")] + \
        [str(SHARED_CAD / name) for name in DEFAULT_SHARED if (SHARED_CAD / name).exists()]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; {len(parts)} parts, "
          f"{args.max_grasps} grasps per tool, {args.random} random")
    with tempfile.TemporaryDirectory(prefix="cadgrasp-bench-sim-") as folder:
        planned = []
        for path in parts:
            document = read_grasp_file(_plan(path, folder), need_tools=True)
            part = load_part(path, density=document["meta"].get("density"), allow_assembly=True)
            planned.append((part, document))
        if not args.no_profile:
            _profile(*planned[0])
        options = part_trials.RunOptions(n_random=args.random, max_grasps=args.max_grasps)
        for part, document in planned:  # decompose once, outside the timing (hulls are cached on disk)
            from cadgrasp.sim.world import part_hulls

            part_hulls(part, options.sim)
        print(f"{'part':32} {'jobs':>4} {'family':8} {'trials':>6} {'wall s':>7} {'trials/s':>8} {'CPU ms/trial':>12}")
        for jobs in args.jobs:
            totals = defaultdict(lambda: [0, 0.0, 0.0])
            with runner.Runner(jobs) as trial_runner:
                for part, document in planned:
                    for family in ("gripper", "vacuum"):
                        names = [t.name for _, t, _, _ in part_trials.tool_sets(document, "") if t is not None and
                                 (t.family == "gripper") == (family == "gripper")]
                        if not names:
                            continue
                        t0 = time.perf_counter()
                        _, summary, _, _ = part_trials.simulate_document(part, document, options, source=part.path,
                                                                            trial_runner=trial_runner, tools=names)
                        wall = time.perf_counter() - t0
                        n, worker_s = _cpu(summary)
                        totals[family][0] += n
                        totals[family][1] += wall
                        totals[family][2] += worker_s
                        print(f"{Path(part.path).name[:32]:32} {jobs:4d} {family:8} {n:6d} {wall:7.1f} "
                              f"{n / wall:8.1f} {1000 * worker_s / max(n, 1):12.1f}", flush=True)
            for family, (n, wall, worker_s) in totals.items():
                print(f"{'all parts':32} {jobs:4d} {family:8} {n:6d} {wall:7.1f} {n / wall:8.1f} "
                      f"{1000 * worker_s / max(n, 1):12.1f}", flush=True)
    print(f"load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
