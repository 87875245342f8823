"""Whole-process latency of a cold ``cadgrasp plan``: median seconds per part, this tree against a base revision.

    python bench/bench_latency.py [--base REV] [--parts DIR] [--repeat N] [--python PYTHON] [--whole-catalogue]

Runs ``python -m cadgrasp plan PART -o TMP`` as a fresh process for every STEP file of the part
folder (default ``../shared/cad``) with the four catalogue suction cups
(``tools/catalogue/suction_cups.json``; with ``--whole-catalogue`` also with every built-in tool),
for the base revision (default ``5bee6cc``, the last one before issue 21; exported with ``git
archive``) and for the working tree. Every plan is cold: nothing of cadgrasp runs before it
(``CADGRASP_WARM_S=0`` keeps a base revision that had warm processes from leaving any). The sides
alternate part by part and run after run, so load from other work on the machine falls on both
alike; the load average (``uptime``) before and after is printed. The numbers are wall-clock
seconds including interpreter start, imports, reading the STEP file, printing the tables and
writing the JSON, and the CPU seconds (user + system) of the process and its children, which other
work on the machine disturbs less. Parts that ``plan`` refuses (assemblies, ...) are timed too: a
catalogue run pays for them. Both sides are compiled to bytecode first, as an installed package is.
``--python`` names the interpreter (default: this one); an environment made with ``pip install .``
measures what a user gets, without the test extras (networkx, which trimesh imports when it finds
it, is one of them).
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
from compare_outputs import COLD, export_tree, find_parts  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CUPS = ROOT / "src" / "cadgrasp" / "tools" / "catalogue" / "suction_cups.json"
#: The last revision before issue 21 (the package regroup, the domain without processes, serve).
DEFAULT_BASE = "5bee6cc"


def plan_seconds(python: str, env: dict, part: Path, tools: list[str], out: Path) -> tuple[float, float, int]:
    """Wall-clock and CPU (user + system, children included) seconds of one ``plan`` process, and
    its exit code."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    run = subprocess.run([python, "-m", "cadgrasp", "plan", str(part), "-o", str(out), *tools],
                         env=env, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime, run.returncode


def load_average() -> str:
    return ", ".join(f"{v:.1f}" for v in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", default=DEFAULT_BASE, help=f"git revision to compare with (default {DEFAULT_BASE})")
    parser.add_argument("--parts", type=Path, default=ROOT.parent / "shared" / "cad")
    parser.add_argument("--repeat", type=int, default=1, help="runs per part and side (the median is over all)")
    parser.add_argument("--python", default=sys.executable, help="interpreter that runs the plans (default: this one)")
    parser.add_argument("--whole-catalogue", action="store_true", help="also plan with every built-in tool")
    args = parser.parse_args()

    parts = find_parts([args.parts])
    print(f"{len(parts)} parts in {args.parts}; {os.cpu_count()} CPUs, load average before the run "
          f"{load_average()}; plans run by {args.python}")
    tool_sets = {"4 catalogue cups": ["--tools", str(CUPS)]}
    if args.whole_catalogue:
        tool_sets["whole catalogue"] = []
    with tempfile.TemporaryDirectory(prefix="cadgrasp-latency-") as tmp:
        tmp = Path(tmp)
        base, new = export_tree(args.base, tmp / "base"), export_tree(None, tmp / "new")
        sides = {f"base {args.base}": {**os.environ, **COLD, "PYTHONPATH": str(base)},
                 "working tree": {**os.environ, **COLD, "PYTHONPATH": str(new)}}
        seconds = {(s, t): [] for s in sides for t in tool_sets}
        cpu = {(s, t): [] for s in sides for t in tool_sets}
        refused = {t: 0 for t in tool_sets}
        for label, tools in tool_sets.items():
            for run in range(args.repeat):
                for part in parts:
                    # Which side goes first alternates, so neither always follows the other's file reads.
                    order = list(sides.items()) if (run + parts.index(part)) % 2 == 0 else list(sides.items())[::-1]
                    for side, env in order:
                        elapsed, used, code = plan_seconds(args.python, env, part, tools, tmp / "out.json")
                        seconds[side, label].append(elapsed)
                        cpu[side, label].append(used)
                        refused[label] += code != 0 and side == "working tree"
    print(f"load average after the run {load_average()}")
    print(f"{'tools':<18}{'side':<26}{'median wall s':>14}{'max wall s':>11}{'median CPU s':>13}")
    for label in tool_sets:
        for side in sides:
            wall, used = seconds[side, label], cpu[side, label]
            print(f"{label:<18}{side:<26}{statistics.median(wall):>14.2f}{max(wall):>11.2f}"
                  f"{statistics.median(used):>13.2f}")
        base_side, new_side = sides
        wall = statistics.median(seconds[new_side, label]) / statistics.median(seconds[base_side, label])
        used = statistics.median(cpu[new_side, label]) / statistics.median(cpu[base_side, label])
        print(f"{'':<18}{'working tree / base':<26}{wall:>14.2f}{'':>11}{used:>13.2f}")
        print(f"{'':<18}({refused[label] // args.repeat} parts refused)")


if __name__ == "__main__":
    main()
