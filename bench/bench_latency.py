"""Whole-process latency of ``cadgrasp plan``: median seconds per part, this tree against a base revision.

    python bench/bench_latency.py [--base REV] [--parts DIR] [--repeat N] [--python PYTHON]

Runs ``python -m cadgrasp plan PART -o TMP`` as a fresh process for every STEP file of the
part folder (default ``../shared/cad``), once with the four catalogue suction cups
(``tools/catalogue/suction_cups.json``) and once with the whole built-in catalogue, for the base
revision (default ``HEAD``; exported with ``git archive``) and for the working tree. The two sides
alternate part by part, so load from other work on the machine falls on both alike; the numbers are
wall-clock seconds including interpreter start, imports, reading the STEP file, printing the tables
and writing the JSON, and the CPU seconds (user + system) of the process, which other work on the
machine disturbs less.
Parts that ``plan`` refuses (assemblies, ...) are timed too: a catalogue run pays for them.
Both sides are compiled to bytecode first, as an installed package is. ``--python`` names the
interpreter (default: this one); an environment made with ``pip install .`` measures what a user
gets, without the test extras (networkx, which trimesh imports when it finds it, is one of them).
"""
from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_outputs import export_tree, find_parts  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CUPS = ROOT / "src" / "cadgrasp" / "tools" / "catalogue" / "suction_cups.json"


def plan_seconds(python: str, src: Path, part: Path, tools: list[str], out: Path) -> tuple[float, float, int]:
    """Wall-clock and CPU (user + system) seconds of one ``plan`` process, and its exit code."""
    env = {**os.environ, "PYTHONPATH": str(src)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    run = subprocess.run([python, "-m", "cadgrasp", "plan", str(part), "-o", str(out), *tools],
                         env=env, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return wall, cpu, run.returncode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", default="HEAD", help="git revision to compare with (default HEAD)")
    parser.add_argument("--parts", type=Path, default=ROOT.parent / "shared" / "cad")
    parser.add_argument("--repeat", type=int, default=1, help="runs per part and side (the median is over all)")
    parser.add_argument("--python", default=sys.executable, help="interpreter that runs the plans (default: this one)")
    args = parser.parse_args()

    parts = find_parts([args.parts])
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"{len(parts)} parts in {args.parts}; {os.cpu_count()} CPUs, load average before the run {load}; "
          f"plans run by {args.python}")
    tool_sets = {"4 catalogue cups": ["--tools", str(CUPS)], "whole catalogue": []}
    with tempfile.TemporaryDirectory(prefix="cadgrasp-latency-") as tmp:
        tmp = Path(tmp)
        sides = {f"base {args.base}": export_tree(args.base, tmp / "base"), "working tree": export_tree(None, tmp / "new")}
        seconds = {(s, t): [] for s in sides for t in tool_sets}
        cpu = {(s, t): [] for s in sides for t in tool_sets}
        refused = {t: 0 for t in tool_sets}
        for label, tools in tool_sets.items():
            for part in parts:
                for _ in range(args.repeat):
                    for side, src in sides.items():
                        elapsed, used, code = plan_seconds(args.python, src, part, tools, tmp / "out.json")
                        seconds[side, label].append(elapsed)
                        cpu[side, label].append(used)
                        refused[label] += code != 0 and side == "working tree"
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"load average after the run {load}")
    print(f"{'tools':<18}{'side':<26}{'median wall s':>14}{'max wall s':>11}{'median CPU s':>13}")
    for label in tool_sets:
        for side in sides:
            wall, used = seconds[side, label], cpu[side, label]
            print(f"{label:<18}{side:<26}{statistics.median(wall):>14.2f}{max(wall):>11.2f}"
                  f"{statistics.median(used):>13.2f}")
        ratio = [statistics.median(values[s, label]) for values in (seconds, cpu) for s in sides]
        print(f"{'':<18}{'new / base':<26}{ratio[1] / ratio[0]:>14.2f}{'':>11}{ratio[3] / ratio[2]:>13.2f}"
              f"   ({refused[label] // args.repeat} parts refused)")


if __name__ == "__main__":
    main()
