"""Time the parallel-gripper planner on every part of ../shared/cad (or the STEP files given).

    python bench/bench_gripper.py [part.stp ...]

Prints, per part: load time, samples, and per catalogue gripper the grasps kept and the planner's
own evaluation time (that gripper alone, ``timings["evaluate"]``), then the whole ``plan_part`` time
with both grippers (sampling + evaluation + thinning), all in seconds.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import cadgrasp
from cadgrasp.core.errors import InputError
from cadgrasp.tools import load_tools

SHARED_CAD = Path(__file__).resolve().parents[1].parent / "shared" / "cad"


def main(paths: list[str]) -> int:
    if not paths:
        paths = sorted(str(p) for p in SHARED_CAD.glob("*.stp"))
    grippers = [t for t in load_tools() if t.family == "gripper"]
    print(f"{'part':34} {'load s':>7} {'samples':>8}  " + "  ".join(
        f"{t.name[:22]:>22} {'grasps':>6} {'eval s':>6}" for t in grippers) + f"  {'total s':>7}")
    totals = []
    for path in paths:
        t0 = time.perf_counter()
        try:
            part = cadgrasp.load_part(path, allow_assembly=True)
        except InputError as error:
            print(f"{Path(path).name:34} skipped: {error}")
            continue
        load_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        result = cadgrasp.plan_part(part, grippers)
        total = time.perf_counter() - t0
        totals.append(total)
        cells = []
        for grasp_set in result.grasp_sets:
            # plan_part evaluates all grippers together; report the share by re-running one alone.
            alone = cadgrasp.plan_part(part, [grasp_set.tool]).timings["evaluate"]
            cells.append(f"{'':>22} {len(grasp_set):6d} {alone:6.2f}")
        print(f"{Path(path).name:34} {load_s:7.2f} {len(result.samples):8d}  " + "  ".join(cells)
              + f"  {total:7.2f}", flush=True)
    if totals:
        totals.sort()
        print(f"plan_part with both grippers: median {totals[len(totals) // 2]:.2f} s, max {totals[-1]:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
