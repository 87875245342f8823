"""Planning CPU per tool family: seconds of ``family.plan`` per part, a base revision against this tree.

    python bench/bench_planning_cpu.py [--base REV] [--parts DIR] [--only NAME_SUBSTRING]
                                       [--families sponge,gripper] [--repeat N] [--rounds N]

Each side (``--base``, default ``HEAD``, exported with ``git archive``; and the working tree) runs
in a process of its own on its own ``src/``: it loads every STEP file of the part folder (default
``../shared/cad``) as ``cadgrasp plan`` does (a part that ``load_part`` refuses is left out),
samples it once, and times each family's ``plan`` with the built-in catalogue's tools of that
family ``--repeat`` times, each time on a fresh ray caster (built outside the timing), in CPU
seconds of the process (``time.process_time``), which other work on the machine disturbs less than
wall time. The sides alternate ``--rounds`` times, so drift in the machine's load falls on both
alike. Printed: per part and family the median seconds of each side and their ratio, then per
family the sum of the medians and the median of the per-part ratios.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_outputs import export_tree, find_parts  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# Runs inside the exported tree's interpreter; prints one JSON line per part.
DRIVER = r"""
import json, sys, time
from cadgrasp import load_part
from cadgrasp.families import family
from cadgrasp.families.planning import PlanContext, PlanOptions
from cadgrasp.geometry.raycast import RayCaster
from cadgrasp.part.sampling import sample_surface
from cadgrasp.tools import builtin_catalogue

families, repeat = sys.argv[1].split(","), int(sys.argv[2])
tools = builtin_catalogue()
options = PlanOptions().validate()
warm = True
for path in sys.argv[3:]:
    try:
        part = load_part(path)
    except Exception as error:
        print(json.dumps({"part": path, "error": str(error)[:80]}), flush=True)
        continue
    samples = sample_surface(part, None)
    row = {"part": path, "samples": len(samples)}
    if warm:  # imports and first-call set-up are not planning: one untimed plan per family first
        for name in families:
            ctx = PlanContext(part=part, samples=samples, caster=RayCaster(part.mesh), options=options)
            family(name).plan(ctx, [t for t in tools if t.family == name])
        warm = False
    for name in families:
        members = [t for t in tools if t.family == name]
        seconds = []
        for _ in range(repeat):
            ctx = PlanContext(part=part, samples=samples, caster=RayCaster(part.mesh), options=options)
            t0 = time.process_time()
            family(name).plan(ctx, members)
            seconds.append(time.process_time() - t0)
        row[name] = seconds
    print(json.dumps(row), flush=True)
"""


def run_side(src: Path, parts: list[Path], families: list[str], repeat: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src)}
    run = subprocess.run([sys.executable, "-c", DRIVER, ",".join(families), str(repeat), *map(str, parts)],
                         env=env, capture_output=True, text=True)
    if run.returncode != 0:
        raise SystemExit(f"{src}: the driver failed: {run.stderr.strip().splitlines()[-1:]}")
    return {Path(row["part"]).name: row for row in map(json.loads, run.stdout.strip().splitlines())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", default="HEAD", help="git revision to compare with (default HEAD)")
    parser.add_argument("--parts", type=Path, default=ROOT.parent / "shared" / "cad")
    parser.add_argument("--only", default="", help="only parts whose file name contains this")
    parser.add_argument("--families", default="sponge,gripper")
    parser.add_argument("--repeat", type=int, default=3, help="timed plans per part, family and round")
    parser.add_argument("--rounds", type=int, default=2, help="times each side runs (alternating)")
    args = parser.parse_args()

    families = args.families.split(",")
    parts = [p for p in find_parts([args.parts]) if args.only in p.name]
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"{len(parts)} parts in {args.parts}; {os.cpu_count()} CPUs, load average before the run {load}")
    sides = {"base": args.base, "new": "working tree"}
    seconds: dict = {side: {} for side in sides}
    samples = {}
    with tempfile.TemporaryDirectory(prefix="cadgrasp-planning-cpu-") as tmp:
        tmp = Path(tmp)
        trees = {"base": export_tree(args.base, tmp / "base"), "new": export_tree(None, tmp / "new")}
        for _ in range(args.rounds):
            for side, src in trees.items():
                for name, row in run_side(src, parts, families, args.repeat).items():
                    if "error" in row:
                        continue
                    samples[name] = row["samples"]
                    for fam in families:
                        seconds[side].setdefault((name, fam), []).extend(row[fam])

    names = [p.name for p in parts if p.name in samples]
    print(f"CPU seconds of family.plan, median of {args.repeat * args.rounds} runs; base {args.base}, "
          "new = the working tree")
    header = f"{'part':36s} {'samples':>7s}" + "".join(f" {fam + ' base':>12s} {'new':>6s} {'ratio':>5s}"
                                                        for fam in families)
    print(header)
    ratios: dict = {fam: [] for fam in families}
    totals = {side: {fam: 0.0 for fam in families} for side in sides}
    for name in names:
        line = f"{name:36s} {samples[name]:7d}"
        for fam in families:
            base = statistics.median(seconds["base"][name, fam])
            new = statistics.median(seconds["new"][name, fam])
            totals["base"][fam] += base
            totals["new"][fam] += new
            ratio = new / base if base > 0 else float("nan")
            if base > 0:
                ratios[fam].append(ratio)
            line += f" {base:12.3f} {new:6.3f} {ratio:5.2f}"
        print(line)
    print(f"{len(names)} parts planned; {len(parts) - len(names)} refused by load_part")
    for fam in families:
        base, new = totals["base"][fam], totals["new"][fam]
        median_ratio = statistics.median(ratios[fam]) if ratios[fam] else float("nan")
        print(f"{fam:8s} sum of medians: base {base:7.2f} s, new {new:7.2f} s (new/base {new / base:.2f}); "
              f"median per-part ratio {median_ratio:.2f}")


if __name__ == "__main__":
    main()
