"""Export benchmark: seconds and grasps per second for each robot format on a planned part.

    python bench/bench_export.py [PART.step] [--repeat 3]

Plans the part (default: examples/mounting_plate.step, aluminium) with the built-in catalogue once,
then times, best of ``--repeat``: adding the robot targets to the grasp document (part of ``plan``),
reading the picks from the document, and writing CSV, MoveIt YAML and a ROS 2 bag (MCAP and sqlite3)
into a temporary folder.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from cadgrasp.export import robot
from cadgrasp.export.csv import write_csv
from cadgrasp.export.picks import read_picks
from cadgrasp.export.ros2 import write_bag, write_yaml
from cadgrasp.planning.pipeline import plan_document
from cadgrasp.tools import builtin_catalogue

ROOT = Path(__file__).resolve().parents[1]


def best_of(repeat: int, work) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        work()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("part", nargs="?", default=str(ROOT / "examples" / "mounting_plate.step"))
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()

    result, _, document = plan_document(args.part, builtin_catalogue(), material="aluminium")
    n = sum(len(s) for s in result.grasp_sets)
    print(f"{os.path.basename(args.part)}: {n} grasps over {len(result.grasp_sets)} tools")

    def targets():
        for grasp_set in result.grasp_sets:
            robot.grasp_set_targets(grasp_set)

    rows = [("robot targets (plan)", best_of(args.repeat, targets))]
    rows.append(("read picks", best_of(args.repeat, lambda: read_picks(document, args.part))))
    picks = read_picks(document, args.part)
    with tempfile.TemporaryDirectory() as folder:
        rows.append(("csv", best_of(args.repeat, lambda: write_csv(picks, os.path.join(folder, "g.csv")))))
        rows.append(("ros2-yaml", best_of(args.repeat, lambda: write_yaml(picks, os.path.join(folder, "g.yaml")))))
        for storage in ("mcap", "sqlite3"):
            path = os.path.join(folder, f"g_{storage}")
            rows.append((f"ros2-bag ({storage})", best_of(args.repeat, lambda: write_bag(picks, path, storage))))
    print(f"{'step':<22} {'seconds':>8} {'grasps/s':>10}")
    for name, seconds in rows:
        print(f"{name:<22} {seconds:8.3f} {n / seconds:10.0f}")


if __name__ == "__main__":
    main()
