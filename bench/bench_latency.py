"""Whole-process latency of ``cadgrasp plan``: median seconds per part, this tree against a base revision.

    python bench/bench_latency.py [--base REV] [--parts DIR] [--repeat N] [--python PYTHON]

Runs ``python -m cadgrasp plan PART -o TMP`` as a fresh process for every STEP file of the
part folder (default ``../shared/cad``), once with the four catalogue suction cups
(``tools/catalogue/suction_cups.json``) and once with the whole built-in catalogue, for the base
revision (default ``HEAD``; exported with ``git archive``) and for the working tree, both as it
runs by default (the first plan leaves a warm reader and a warm planner whose forks do the later
plans' work, see ``cadgrasp.runtime.warm``) and with ``CADGRASP_WARM_S=0`` (every plan imports
everything itself). The sides alternate part by part, so load from other work on the machine falls on all
alike; the numbers are wall-clock seconds including interpreter start, imports, reading the STEP
file, printing the tables and writing the JSON, and the CPU seconds (user + system) of the process
and of the warm processes' forks that worked for it, which other work on the machine disturbs less.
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
from compare_outputs import export_tree, find_parts, stop_warm  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CUPS = ROOT / "src" / "cadgrasp" / "tools" / "catalogue" / "suction_cups.json"


def plan_seconds(python: str, env: dict, part: Path, tools: list[str], out: Path) -> tuple[float, float, int]:
    """Wall-clock and CPU (user + system, with the warm processes' forks) seconds of one ``plan``
    process, and its exit code."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    warm_before = warm_cpu(env)
    t0 = time.perf_counter()
    run = subprocess.run([python, "-m", "cadgrasp", "plan", str(part), "-o", str(out), *tools],
                         env=env, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    time.sleep(0.05)  # a warm process reaps its fork once the plan has hung up
    return wall, cpu + warm_cpu(env) - warm_before, run.returncode


def warm_processes(env: dict) -> list[int]:
    """Pids of the warm processes that plans run with ``env`` left (found by their PYTHONPATH)."""
    mark = f"PYTHONPATH={env['PYTHONPATH']}".encode()
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if (Path("/proc", pid, "comm").read_bytes().strip() in (b"cadgrasp-reader", b"cadgrasp-plan")
                    and mark in Path("/proc", pid, "environ").read_bytes().split(b"\0")):
                found.append(int(pid))
        except OSError:
            continue
    return found


def warm_cpu(env: dict) -> float:
    """CPU seconds of the warm processes of ``env`` and of their reaped forks."""
    total = 0
    for pid in warm_processes(env):
        try:
            fields = Path("/proc", str(pid), "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += sum(int(v) for v in fields[11:15])  # utime stime cutime cstime
    return total / os.sysconf("SC_CLK_TCK")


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
        base, new = export_tree(args.base, tmp / "base"), export_tree(None, tmp / "new")
        cold = {"CADGRASP_WARM_S": "0"}
        sides = {f"base {args.base}": {**os.environ, **cold, "PYTHONPATH": str(base)},
                 "working tree": {**os.environ, "PYTHONPATH": str(new)},
                 "  no warm processes": {**os.environ, **cold, "PYTHONPATH": str(new)}}
        seconds = {(s, t): [] for s in sides for t in tool_sets}
        cpu = {(s, t): [] for s in sides for t in tool_sets}
        refused = {t: 0 for t in tool_sets}
        for label, tools in tool_sets.items():
            for part in parts:
                for _ in range(args.repeat):
                    for side, env in sides.items():
                        elapsed, used, code = plan_seconds(args.python, env, part, tools, tmp / "out.json")
                        seconds[side, label].append(elapsed)
                        cpu[side, label].append(used)
                        refused[label] += code != 0 and side == "working tree"
            for env in sides.values():
                stop_warm(args.python, env)  # each tool set starts as a user's first plan does
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"load average after the run {load}")
    print(f"{'tools':<18}{'side':<26}{'median wall s':>14}{'max wall s':>11}{'median CPU s':>13}")
    for label in tool_sets:
        for side in sides:
            wall, used = seconds[side, label], cpu[side, label]
            print(f"{label:<18}{side:<26}{statistics.median(wall):>14.2f}{max(wall):>11.2f}"
                  f"{statistics.median(used):>13.2f}")
        base_side, *new_sides = sides
        for side in new_sides:
            wall = statistics.median(seconds[side, label]) / statistics.median(seconds[base_side, label])
            used = statistics.median(cpu[side, label]) / statistics.median(cpu[base_side, label])
            print(f"{'':<18}{side.strip() + ' / base':<26}{wall:>14.2f}{'':>11}{used:>13.2f}")
        print(f"{'':<18}({refused[label] // args.repeat} parts refused)")


if __name__ == "__main__":
    main()
