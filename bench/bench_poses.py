"""Resting poses and reachability: what they add to ``plan`` over ../shared/cad with the catalogue.

    python bench/bench_poses.py [--parts DIR]

Each part is planned once with the poses on (the default). The pose stage (stable poses, then every
grasp of every tool classified in every pose) is timed inside that same run, so the comparison with
the rest of the plan sees the same machine load. Printed: per part the plan time without the pose
stage, the pose stage, the poses found and the reachable grasps in the most probable pose; then the
median plan time without and with the pose stage and the overhead in per cent. The pose stage
includes the per-pose tool selection (``reach.select_in_pose``), which ``plan`` also pays.
"""
from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

from cadgrasp.batch import find_parts
from cadgrasp.core.errors import CadGraspError
from cadgrasp.planning.pipeline import plan
from cadgrasp.planning.reach import select_in_pose
from cadgrasp.planning.selection import select_tools

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--parts", default=str(ROOT.parent / "shared" / "cad"))
    args = parser.parse_args()
    parts = find_parts(args.parts)
    print(f"{len(parts)} parts in {args.parts}, built-in catalogue, assemblies as one body; "
          f"load average {', '.join(f'{v:.1f}' for v in os.getloadavg())}")
    print(f"{'part':34s} {'plan s':>8s} {'poses s':>8s} {'select s':>8s} {'poses':>5s} {'reachable@0':>11s}")
    without, with_poses = [], []
    for path in parts:
        unit = "mm" if "inch_quirk" in os.path.basename(path) else None
        try:
            result = plan(path, None, allow_assembly=True, unit=unit)
        except CadGraspError as error:
            print(f"{os.path.basename(path):34s} skipped: {error}")
            continue
        timings = result.timings
        t_select = time.perf_counter()
        selection = select_tools(result)  # plan pays this with or without poses
        t0 = time.perf_counter()
        timings["select"] = t0 - t_select
        for entry in result.poses:
            select_in_pose(result, selection, entry)
        select_s = time.perf_counter() - t0
        pose_s = timings["poses"] + select_s
        rest = sum(v for k, v in timings.items() if k != "poses")
        without.append(rest)
        with_poses.append(rest + pose_s)
        reachable = sum(len(o) for o in result.poses[0].order) if result.poses else 0
        print(f"{os.path.basename(path):34s} {rest:8.2f} {timings['poses']:8.3f} {select_s:8.3f} "
              f"{len(result.poses):5d} {reachable:11d}")
    a, b = statistics.median(without), statistics.median(with_poses)
    print(f"median plan time without poses {a:.2f} s, with poses {b:.2f} s: +{100 * (b / a - 1):.1f} % "
          f"(limit 20 %); total pose time {sum(with_poses) - sum(without):.1f} s of {sum(with_poses):.1f} s")


if __name__ == "__main__":
    main()
