"""Batch benchmark: parts per minute of ``run_batch`` over ../shared/cad with the built-in catalogue,
for each job count given (default 1 and 2), plus the slowest parts and the speed-up.

    python bench/bench_batch.py [--parts DIR] [--jobs 1 2] [--allow-assembly]

Each job count plans every part into its own temporary folder from a cold start (new worker
processes), so the times include what a real run pays: starting workers and importing OpenCASCADE.
Failed parts (assemblies, unless --allow-assembly) count: a catalogue run pays for them too.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from cadgrasp.batch import find_parts, run_batch

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--parts", default=str(ROOT.parent / "shared" / "cad"))
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--allow-assembly", action="store_true")
    args = parser.parse_args()

    parts = find_parts(args.parts)
    print(f"{len(parts)} parts in {args.parts}, built-in catalogue")
    # Other work on the machine takes cores from the workers: say how busy it was, or the
    # speed-up of more jobs cannot be read.
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"{os.cpu_count()} CPUs, load average before the run {load}")
    rates = {}
    for jobs in args.jobs:
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            report = run_batch(parts, out, jobs=jobs, source=args.parts,
                               part_kwargs={"allow_assembly": args.allow_assembly})
            wall = time.perf_counter() - t0
        rates[jobs] = 60.0 * len(parts) / wall
        counts = report.counts
        cpu = sum(r.seconds or 0.0 for r in report.rows)
        print(f"jobs={jobs}: {wall:6.1f} s wall, {rates[jobs]:5.1f} parts/min "
              f"({counts['ok']} ok, {counts['error']} failed; {cpu:.1f} s summed over parts)")
        if jobs == args.jobs[0]:
            slowest = sorted((r for r in report.rows if r.seconds), key=lambda r: -r.seconds)[:5]
            print("  slowest: " + ", ".join(f"{Path(r.path).name} {r.seconds:.1f} s" for r in slowest))
    base = args.jobs[0]
    for jobs in args.jobs[1:]:
        print(f"speed-up jobs={jobs} over jobs={base}: {rates[jobs] / rates[base]:.2f}x")


if __name__ == "__main__":
    main()
