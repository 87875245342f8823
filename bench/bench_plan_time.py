"""Planning CPU per part, a base revision against this tree: the whole ``plan_part`` (sampling, every
family's planner, re-tests, robustness, resting poses and the load checks as the part lies).

    python bench/bench_plan_time.py [--base REV] [--parts DIR] [--only NAME_SUBSTRING] [--repeat N]
                                    [--rounds N]

Each side (``--base``, default ``HEAD``, exported with ``git archive``; and the working tree) runs
in a process of its own on its own ``src/``: it loads every STEP file of the part folder (default
``../shared/cad``; a file the repository's docs/simulation_manifest.csv gives a unit is read in
it) and the examples, with the built-in catalogue's cups, foam pads and grippers (the families both
sides have), and times ``plan_part`` ``--repeat`` times (the tree also once without robustness) in
CPU seconds of the process (``time.process_time``, all its threads), which other work on the
machine disturbs less than wall time; loading is timed once. The sides alternate ``--rounds``
times. Printed: per part the median seconds of each side (plan, and load + plan) and their ratio,
and the tree's plan without robustness; then the medians over the parts and the median of the
per-part ratios, against the target (+30 % at most). A base revision carries every other change
made since it too (faster planners, new stages): the tree without robustness shows that stage's
own share.
"""
from __future__ import annotations

import argparse
import csv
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
TARGET = 1.30

# Runs inside the exported tree's interpreter; prints one JSON line per part.
DRIVER = r"""
import json, sys, time
from cadgrasp import load_part
from cadgrasp.planning.pipeline import plan_part
from cadgrasp.tools import builtin_catalogue

repeat, units = int(sys.argv[1]), json.loads(sys.argv[2])
# The families both sides have, so that a family added since the base is not counted as a slow-down.
tools = [t for t in builtin_catalogue() if t.family in ("suction", "sponge", "gripper")]
try:
    from cadgrasp.families.planning import PlanOptions
    plain = PlanOptions(robustness_samples=0)
except TypeError:  # a base without robustness
    plain = None
warm = True
for path in sys.argv[3:]:
    name = path.rsplit("/", 1)[-1]
    t0 = time.process_time()
    try:
        part = load_part(path, allow_assembly=True, unit=units.get(name))
    except Exception as error:
        print(json.dumps({"part": name, "error": str(error)[:80]}), flush=True)
        continue
    row = {"part": name, "load": time.process_time() - t0, "plan": []}
    if warm:  # imports and first-call set-up are not planning: one untimed plan first
        plan_part(part, tools)
        warm = False
    for _ in range(repeat):
        t0 = time.process_time()
        result = plan_part(part, tools)
        row["plan"].append(time.process_time() - t0)
    if plain is not None:
        t0 = time.process_time()
        plan_part(part, tools, options=plain)
        row["no_robustness"] = time.process_time() - t0
    print(json.dumps(row), flush=True)
"""


def manifest_units() -> dict:
    with open(ROOT / "docs" / "simulation_manifest.csv", encoding="utf-8", newline="") as handle:
        return {Path(row["path"]).name: row["unit"] for row in csv.DictReader(handle) if row.get("unit")}


def run_side(src: Path, parts: list[Path], repeat: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src), "CADGRASP_WARM_S": "0"}
    run = subprocess.run([sys.executable, "-c", DRIVER, str(repeat), json.dumps(manifest_units()),
                          *map(str, parts)], env=env, capture_output=True, text=True)
    if run.returncode != 0:
        raise SystemExit(f"{src}: the driver failed: {run.stderr.strip().splitlines()[-1:]}")
    return {row["part"]: row for row in map(json.loads, run.stdout.strip().splitlines())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", default="HEAD", help="git revision to compare with (default HEAD)")
    parser.add_argument("--parts", type=Path, default=ROOT.parent / "shared" / "cad")
    parser.add_argument("--only", default="", help="only parts whose file name contains this")
    parser.add_argument("--repeat", type=int, default=1, help="timed plans per part and round")
    parser.add_argument("--rounds", type=int, default=2, help="times each side runs (alternating)")
    args = parser.parse_args()

    parts = [p for p in find_parts([args.parts, ROOT / "examples"]) if args.only in p.name]
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"{len(parts)} parts; {os.cpu_count()} CPUs, load average before the run {load}")
    rows: dict = {"base": {}, "new": {}}
    with tempfile.TemporaryDirectory(prefix="cadgrasp-plan-time-") as tmp:
        trees = {"base": export_tree(args.base, Path(tmp) / "base"), "new": export_tree(None, Path(tmp) / "new")}
        for _ in range(args.rounds):
            for side, src in trees.items():
                for name, row in run_side(src, parts, args.repeat).items():
                    if "error" in row:
                        continue
                    kept = rows[side].setdefault(name, {"load": [], "plan": [], "no_robustness": []})
                    kept["load"].append(row["load"])
                    kept["plan"].extend(row["plan"])
                    if "no_robustness" in row:
                        kept["no_robustness"].append(row["no_robustness"])
    report(rows, args.base)


def report(rows: dict, base_name: str) -> None:
    names = [n for n in rows["new"] if n in rows["base"]]
    print(f"CPU seconds, medians; base {base_name}, new = the working tree")
    print(f"{'part':34s} {'plan base':>9s} {'new':>6s} {'ratio':>5s} {'+load base':>10s} {'new':>6s} {'ratio':>5s}"
          f" {'new without robustness':>22s}")
    plan_ratios, total_ratios, plans, totals = [], [], {"base": [], "new": []}, {"base": [], "new": []}
    for name in names:
        cells = {}
        for side in ("base", "new"):
            plan = statistics.median(rows[side][name]["plan"])
            total = plan + statistics.median(rows[side][name]["load"])
            plans[side].append(plan)
            totals[side].append(total)
            cells[side] = (plan, total)
        plan_ratios.append(cells["new"][0] / cells["base"][0])
        total_ratios.append(cells["new"][1] / cells["base"][1])
        plain = rows["new"][name]["no_robustness"]
        plain = f"{statistics.median(plain):22.2f}" if plain else f"{'-':>22s}"
        print(f"{name:34s} {cells['base'][0]:9.2f} {cells['new'][0]:6.2f} {plan_ratios[-1]:5.2f}"
              f" {cells['base'][1]:10.2f} {cells['new'][1]:6.2f} {total_ratios[-1]:5.2f} {plain}")
    robust = [statistics.median(rows["new"][n]["plan"]) / statistics.median(rows["new"][n]["no_robustness"])
              for n in names if rows["new"][n]["no_robustness"]]
    if robust:
        print(f"robustness: median per-part ratio of the tree's plan with and without it {statistics.median(robust):.2f}")
    for label, values, ratios in (("plan", plans, plan_ratios), ("load + plan", totals, total_ratios)):
        base, new = statistics.median(values["base"]), statistics.median(values["new"])
        print(f"{label:12s}: median over {len(names)} parts base {base:.2f} s, new {new:.2f} s "
              f"(new/base {new / base:.2f}); median per-part ratio {statistics.median(ratios):.2f} "
              f"(target: median per-part ratio <= {TARGET:.2f}: {'met' if statistics.median(ratios) <= TARGET else 'NOT met'})")


if __name__ == "__main__":
    main()
