"""Big parts at the speed of small ones: a base revision against this tree on one big part.

    python bench/bench_scale.py [--part STEP] [--base REV] [--spacing 8,4,2,1] [--repeat N]
                                [--family-parts STEP ...] [--sections process,families,scaling]
                                [--tool-sets catalogue,geometry-only] [--scale-base]

Each side (``--base``, exported with ``git archive``, and the working tree) runs in processes of
its own on its own ``src/``; the sides alternate ``--repeat`` times, so drift in the machine's
load falls on both alike, and every figure is the median of the repeats. Three sections:

* process: the whole ``cadgrasp plan PART --material aluminium`` command (no warm processes), with
  the built-in catalogue and with the geometry-only tools: the thesis's tools (the three cups of
  its appendix and the three tools of its template) with every rating made huge, so that no tool
  is decided by its ratings and every family plans (``--tool-sets`` picks either). Wall seconds,
  CPU seconds of the process tree, and the peak resident memory of its largest process; the load
  average is printed after each round of runs, since wall times mean little on a busy machine.
* families: in one process per side, the part (and each ``--family-parts`` part) planned with the
  geometry-only tools at the default spacing: CPU seconds and samples/s of sampling and of each
  family's evaluation (``Family.plan``), base against new.
* scaling: the working tree (both sides with ``--scale-base``) plans the part with the geometry-only
  tools at each ``--spacing``: samples, CPU seconds and samples/s per stage, peak memory, and per
  stage the slope of log time against log samples (1 = time in proportion to samples).

The targets the issue set are printed last, each with its measured value.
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

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_outputs import export_tree  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED_CAD = ROOT.parent / "shared" / "cad"
FAMILY_PARTS = ("nist_ctc_01.stp", "nist_ctc_03_inch.stp", "nist_ftc_06_inch.stp")
#: The thesis's appendix lists these cups (name, diameter mm, lip compression mm).
APPENDIX_CUPS = (("Piab piGRIP S-50", 50.0), ("Piab piGRIP S-35", 35.0), ("Piab piGRIP S-15", 15.0))
HUGE = {"max_payload": 1e5, "max_force": 1e5, "max_torque": 1e5}   # kg, N, N*m: within every spec's bounds

# Runs one command and prints what it cost: wall s, CPU s and the largest resident set (MB) of the
# whole process tree (the kernel folds a reaped child's own children into its figures).
WRAPPER = r"""
import json, resource, subprocess, sys, time
t0 = time.perf_counter()
code = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE).returncode
wall = time.perf_counter() - t0
use = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"code": code, "wall": wall, "cpu": use.ru_utime + use.ru_stime, "rss_mb": use.ru_maxrss / 1024}))
"""

# Plans one part in this process and prints CPU seconds per stage; each family's ``plan`` and the
# pipeline's stage functions are wrapped with a timer (the same names on both sides).
DRIVER = r"""
import json, resource, sys, time
from cadgrasp import load_part, plan_part
from cadgrasp.families import family
from cadgrasp.families.planning import PlanOptions
from cadgrasp.planning import pipeline, reach
from cadgrasp.tools import load_tools

part_path, tools_path, spacing = sys.argv[1], sys.argv[2], sys.argv[3]
tools = load_tools(tools_path)
cpu = {}

def timed(name, function):
    def run(*args, **kwargs):
        t0 = time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            cpu[name] = cpu.get(name, 0.0) + time.process_time() - t0
    return run

for name in sorted({tool.family for tool in tools}):
    fam = family(name)
    fam.plan = timed("evaluate " + name, fam.plan)
pipeline.sample_surface = timed("sample", pipeline.sample_surface)
pipeline._evaluate = timed("evaluate", pipeline._evaluate)
reach.reach = timed("poses", reach.reach)
t0 = time.process_time()
part = load_part(part_path, material="aluminium")
cpu["load"] = time.process_time() - t0
t0 = time.process_time()
result = plan_part(part, tools, spacing=None if spacing == "default" else float(spacing), options=PlanOptions())
total = time.process_time() - t0
cpu["cluster_rank"] = total - cpu["sample"] - cpu["evaluate"] - cpu.get("poses", 0.0)
print(json.dumps({"samples": len(result.samples), "spacing": result.samples.spacing, "cpu": cpu,
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def geometry_only_tools(folder: Path) -> Path:
    """The thesis's tools with every rating made huge, as a thesis-format tool file in ``folder``."""
    template = json.loads((ROOT / "tests" / "data" / "tool-template-example.json").read_text())
    cups = [{"name": name, "type": "suction",
             "specification": {"end_effector": {"type": "circular", "dimensions": {"diameter": diameter}},
                               "max_distances": {"max_height_diff": 0.5}}} for name, diameter in APPENDIX_CUPS]
    tools = []
    for entry in cups + template:
        entry = json.loads(json.dumps(entry))
        entry.pop("source", None)
        entry["specification"]["max_load"] = dict(HUGE)
        tools.append(entry)
    path = folder / "geometry_only_tools.json"
    path.write_text(json.dumps(tools, indent=1))
    return path


def run_json(src: Path, code: str, *args: str) -> dict:
    """The last line a Python snippet prints, as JSON, run on ``src`` without warm processes."""
    env = {**os.environ, "PYTHONPATH": str(src), "CADGRASP_WARM_S": "0"}
    run = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True)
    if run.returncode != 0:
        raise SystemExit(f"{src}: failed: {run.stderr.strip().splitlines()[-3:]}")
    return json.loads(run.stdout.strip().splitlines()[-1])


def whole_process(src: Path, part: Path, tools: Path | None, out: Path) -> dict:
    command = [sys.executable, "-m", "cadgrasp", "plan", str(part), "--material", "aluminium", "-o", str(out), "--quiet"]
    if tools is not None:
        command += ["--tools", str(tools)]
    row = run_json(src, WRAPPER, *command)
    if row["code"] != 0:
        raise SystemExit(f"{src}: plan exited {row['code']}")
    return row


def median(rows: list[dict], *keys) -> float:
    values = []
    for row in rows:
        for key in keys:
            row = row[key]
        values.append(row)
    return statistics.median(values)


def process_section(trees: dict, part: Path, tools: Path, repeat: int, tmp: Path,
                    tool_sets=("catalogue", "geometry-only")) -> dict:
    print(f"\n== whole process: cadgrasp plan {part.name} --material aluminium (median of {repeat}) ==")
    runs = {(side, label): [] for side in trees for label in tool_sets}
    for round_ in range(repeat):
        for side, src in trees.items():
            for label in tool_sets:
                runs[side, label].append(whole_process(src, part, None if label == "catalogue" else tools,
                                                       tmp / f"{side}_{label}.json"))
        print(f"round {round_ + 1}: load average {os.getloadavg()[0]:.1f}, "
              + ", ".join(f"{side} {label} {rows[-1]['wall']:.2f} s" for (side, label), rows in runs.items()))
    print(f"{'tools':14s} {'side':5s} {'wall s':>7s} {'CPU s':>7s} {'peak MB':>8s}")
    for (side, label), rows in runs.items():
        print(f"{label:14s} {side:5s} {median(rows, 'wall'):7.2f} {median(rows, 'cpu'):7.2f} "
              f"{median(rows, 'rss_mb'):8.0f}")
    return runs


def family_section(trees: dict, parts: list[Path], tools: Path, repeat: int) -> dict:
    print(f"\n== sampling and evaluation per family, geometry-only tools, default spacing (CPU, median of {repeat}) ==")
    rows = {(side, part.name): [] for part in parts for side in trees}
    for _ in range(repeat):
        for part in parts:
            for side, src in trees.items():
                rows[side, part.name].append(run_json(src, DRIVER, str(part), str(tools), "default"))
    stages = ["sample"] + sorted({k for r in rows.values() for k in r[0]["cpu"] if k.startswith("evaluate ")})
    print(f"{'part':26s} {'samples':>7s} {'stage':18s} {'base s':>7s} {'new s':>7s} {'base /s':>9s} {'new /s':>9s} "
          f"{'speed-up':>8s}")
    speedups = {stage: [] for stage in stages}
    for part in parts:
        base, new = rows["base", part.name], rows["new", part.name]
        n = base[0]["samples"]
        for stage in stages:
            b, w = median(base, "cpu", stage), median(new, "cpu", stage)
            speedups[stage].append(b / w if w > 0 else float("inf"))
            print(f"{part.name:26s} {n:7d} {stage:18s} {b:7.2f} {w:7.2f} {n / b:9.0f} {n / w:9.0f} {b / w:8.2f}")
        if base[0]["samples"] != new[0]["samples"]:
            print(f"  samples differ: base {base[0]['samples']}, new {new[0]['samples']}")
    return {"rows": rows, "speedups": speedups}


def scaling_section(trees: dict, part: Path, tools: Path, spacings: list[float], repeat: int) -> dict:
    print(f"\n== scaling: {part.name}, geometry-only tools, spacing {', '.join(map(str, spacings))} mm "
          f"(CPU, median of {repeat}) ==")
    out = {}
    for side, src in trees.items():
        by_spacing = {spacing: [run_json(src, DRIVER, str(part), str(tools), str(spacing)) for _ in range(repeat)]
                      for spacing in spacings}
        stages = list(next(iter(by_spacing.values()))[0]["cpu"])
        print(f"{side}: {'spacing':>7s} {'samples':>8s} {'peak MB':>8s} " + " ".join(f"{s:>16s}" for s in stages))
        samples = []
        seconds = {stage: [] for stage in stages}
        for spacing, rows in by_spacing.items():
            n = rows[0]["samples"]
            samples.append(n)
            cells = []
            for stage in stages:
                t = median(rows, "cpu", stage)
                seconds[stage].append(t)
                cells.append(f"{t:7.2f}s {n / t if t > 0 else float('inf'):7.0f}/s")
            print(f"{'':6s}{spacing:7g} {n:8d} {median(rows, 'rss_mb'):8.0f} " + " ".join(cells))
        slopes = {stage: float(np.polyfit(np.log(samples), np.log(np.maximum(seconds[stage], 1e-6)), 1)[0])
                  for stage in stages if stage != "load"}
        print(f"{'':6s}slope of log time / log samples: " + ", ".join(f"{k} {v:.2f}" for k, v in slopes.items()))
        out[side] = {"slopes": slopes}
    return out


def print_targets(process: dict | None, families: dict | None, scaling: dict | None) -> None:
    print("\n== targets ==")
    if process:
        for label, limit in (("catalogue", 4.0), ("geometry-only", 8.0)):
            if ("new", label) not in process:
                continue
            base, new = median(process["base", label], "wall"), median(process["new", label], "wall")
            print(f"whole process, {label}: {new:.2f} s (base {base:.2f} s), target <= {limit:g} s: "
                  f"{'met' if new <= limit else 'NOT met'}")
        peak = max(median(rows, "rss_mb") for (side, _), rows in process.items() if side == "new")
        print(f"peak memory at the default spacing: {peak:.0f} MB, target <= 1024 MB: "
              f"{'met' if peak <= 1024 else 'NOT met'}")
    if families:
        rows = families["rows"]
        first = next(key for key in rows if key[0] == "new")
        n = rows[first][0]["samples"]
        rate = n / median(rows[first], "cpu", "sample")
        print(f"sampling on {first[1]}: {rate:.0f} samples/s, target >= 150000: {'met' if rate >= 150000 else 'NOT met'}")
        for stage, speedups in families["speedups"].items():
            if stage.startswith("evaluate "):
                low = min(speedups)
                print(f"{stage}: speed-up {', '.join(f'{s:.2f}' for s in speedups)} (parts in order), target >= 3: "
                      f"{'met' if low >= 3 else 'NOT met'}")
    if scaling:
        for side, result in scaling.items():
            worst = max(result["slopes"].items(), key=lambda item: item[1])
            print(f"{side}: steepest slope {worst[0]} {worst[1]:.2f}, target <= 1: {'met' if worst[1] <= 1.05 else 'NOT met'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--part", type=Path, default=SHARED_CAD / "nist_ctc_02.stp")
    parser.add_argument("--base", default="main", help="git revision to compare with (default main)")
    parser.add_argument("--spacing", default="8,4,2,1", help="sample spacings (mm) of the scaling section")
    parser.add_argument("--repeat", type=int, default=3, help="runs per side and configuration (medians)")
    parser.add_argument("--family-parts", type=Path, nargs="*",
                        default=[SHARED_CAD / name for name in FAMILY_PARTS])
    parser.add_argument("--sections", default="process,families,scaling")
    parser.add_argument("--tool-sets", default="catalogue,geometry-only",
                        help="the process section's tool sets: catalogue, geometry-only or both")
    parser.add_argument("--scale-base", action="store_true", help="run the scaling section on the base too")
    args = parser.parse_args()
    if not args.part.is_file():
        raise SystemExit(f"no such part: {args.part} (give --part)")
    sections = set(args.sections.split(","))
    spacings = [float(s) for s in args.spacing.split(",")]
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"{args.part.name}; base {args.base}, new = the working tree; {os.cpu_count()} CPUs, "
          f"load average before the run {load}")
    with tempfile.TemporaryDirectory(prefix="cadgrasp-scale-") as tmp:
        tmp = Path(tmp)
        tools = geometry_only_tools(tmp)
        trees = {"base": export_tree(args.base, tmp / "base"), "new": export_tree(None, tmp / "new")}
        process = (process_section(trees, args.part, tools, args.repeat, tmp, args.tool_sets.split(","))
                   if "process" in sections else None)
        parts = [args.part] + [p for p in args.family_parts if p.is_file() and p != args.part]
        families = family_section(trees, parts, tools, args.repeat) if "families" in sections else None
        scaled = None
        if "scaling" in sections:
            chosen = trees if args.scale_base else {"new": trees["new"]}
            scaled = scaling_section(chosen, args.part, tools, spacings, max(1, args.repeat // 3))
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print(f"load average after the run {load}")
    print_targets(process, families, scaled)


if __name__ == "__main__":
    main()
