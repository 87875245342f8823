"""What planning a part in a child process costs, and how much memory a part takes.

    python bench/bench_isolation.py [--parts ../shared/cad] [--plan-largest 3]

For every STEP file of ``--parts`` the part is loaded (read, mass properties, mesh) in an isolated
child that sends the mesh back as arrays; the child times its own work, so the added time per part
is the parent's wall time minus the child's (fork, pickling the result, reaping the child). Prints
the median and the largest added time and each child's peak RSS. ``--plan-largest N`` also plans
the N largest files with the built-in catalogue (the ``plan`` command's child) and prints their
peak RSS and added time.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import cadgrasp.batch  # noqa: E402,F401 - imported before the children fork, as a batch worker has them
import cadgrasp.cad.handle  # noqa: E402,F401
import cadgrasp.planning.pipeline  # noqa: E402,F401
from cadgrasp.core.errors import CadGraspError  # noqa: E402
from cadgrasp.batch.isolated import Outcome, run_isolated  # noqa: E402


def load_arrays(path: str):
    from cadgrasp.part.model import load_part

    t0 = time.perf_counter()
    part = load_part(path, allow_assembly=True)
    return part.mesh.vertices.copy(), part.mesh.faces.copy(), time.perf_counter() - t0


def plan_timed(path: str):
    from cadgrasp.batch import document_of
    from cadgrasp.families.planning import PlanOptions
    from cadgrasp.tools import builtin_catalogue

    t0 = time.perf_counter()
    document = document_of(path, builtin_catalogue(), None, PlanOptions(), {"allow_assembly": True})
    return document, time.perf_counter() - t0


def measure(fn, path: str):
    outcome = Outcome()
    t0 = time.perf_counter()
    result = run_isolated(fn, path, subject=path, outcome=outcome)
    wall = time.perf_counter() - t0
    return result, wall - result[-1], outcome.peak_rss_mb


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--parts", default=str(ROOT.parent / "shared" / "cad"))
    parser.add_argument("--plan-largest", type=int, default=0)
    args = parser.parse_args()
    paths = sorted(p for p in Path(args.parts).iterdir() if p.suffix.lower() in (".step", ".stp"))
    if not paths:
        sys.exit(f"no STEP files in {args.parts}")

    added, peaks = [], []
    print(f"{'part':40s} {'MB':>6s} {'load s':>8s} {'added s':>8s} {'peak RSS MB':>12s}")
    for path in paths:
        try:
            (vertices, faces, inside), extra, peak = measure(load_arrays, str(path))
        except CadGraspError as error:
            print(f"{path.name:40s} skipped: {error}")
            continue
        added.append(extra)
        peaks.append(peak)
        print(f"{path.name:40s} {path.stat().st_size / 1e6:6.2f} {inside:8.3f} {extra:8.3f} {peak:12.0f}")
    print(f"\n{len(added)} parts loaded in a child: added time per part median {statistics.median(added):.3f} s, "
          f"max {max(added):.3f} s; child peak RSS median {statistics.median(peaks):.0f} MB, "
          f"max {max(peaks):.0f} MB (parent {os.getpid()}: "
          f"{__import__('resource').getrusage(__import__('resource').RUSAGE_SELF).ru_maxrss / 1024:.0f} MB)")

    if args.plan_largest:
        print("\nplanning the largest files with the built-in catalogue:")
        for path in sorted(paths, key=lambda p: -p.stat().st_size)[:args.plan_largest]:
            try:
                (document, inside), extra, peak = measure(plan_timed, str(path))
            except CadGraspError as error:
                print(f"{path.name:40s} {error}")
                continue
            print(f"{path.name:40s} {path.stat().st_size / 1e6:6.2f} MB  plan {inside:7.2f} s  added {extra:.3f} s  "
                  f"peak RSS {peak:.0f} MB")


if __name__ == "__main__":
    main()
