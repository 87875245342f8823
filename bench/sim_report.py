"""Merge the outputs of several `cadgrasp simulate` runs (e.g. the two halves of a part folder run on
two cores) into one report, and print what the Markdown report is written from.

    python bench/sim_report.py OUT_PREFIX RUN_PREFIX [RUN_PREFIX ...] [--grasps DIR]

Reads RUN_PREFIX.json and RUN_PREFIX_trials.csv of each run; writes OUT_PREFIX.json and OUT_PREFIX.csv
(summary rows sorted by part, tool order kept; totals recomputed trial-weighted). Prints:

* per tool family: N and lift / +perturb success for ours, random and noisy (percent);
* every failing trial of our grasps: part, tool, rank, code, the trial's own reason and slip, and from
  the grasp file (with --grasps, the folder of <stem>_grasps.json the runs used) the planner's
  torque_ratio, pad overlap or coverage and margin.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
from collections import defaultdict

from cadgrasp.io.atomic import write_text_atomic
from cadgrasp.sim.report import summary_csv, totals


def _load(prefix: str):
    with open(prefix + ".json", encoding="utf-8") as handle:
        run = json.load(handle)
    with open(prefix + "_trials.csv", encoding="utf-8", newline="") as handle:
        trials = list(csv.DictReader(handle))
    return run, trials


def _families(summary: list[dict]) -> dict:
    by_family = defaultdict(list)
    for row in summary:
        by_family[row["family"]].append(row)
    return {family: totals(rows) for family, rows in sorted(by_family.items())} | {"all": totals(summary)}


def _planner_view(grasps_dir: str | None, part: str, tool: str, index: int) -> str:
    if not grasps_dir:
        return ""
    path = os.path.join(grasps_dir, os.path.splitext(part)[0] + "_grasps.json")
    try:
        with open(path, encoding="utf-8") as handle:
            sets = json.load(handle)["point_sets"]
    except (OSError, KeyError, json.JSONDecodeError):
        return ""
    for entry in sets.values():
        if (entry.get("tool") or {}).get("name") != tool:
            continue
        points = sorted((entry.get("points") or {}).items(), key=lambda kv: int(kv[0].rsplit("_", 1)[1]))
        if index >= len(points):
            return ""
        point = points[index][1]
        parts = point.get("score_parts", {})
        shown = {"torque_ratio": parts.get("torque_ratio"), "overlap": point.get("pad_overlap"),
                 "coverage": point.get("coverage"), "margin_mm": parts.get("margin_mm")}
        position = point.get("position", {})
        where = f"({position.get('x', 0):.1f}, {position.get('y', 0):.1f}, {position.get('z', 0):.1f})"
        return where + " " + " ".join(f"{k} {v:.2f}" for k, v in shown.items() if v is not None)
    return ""


def _markdown_table(summary: list[dict]) -> None:
    columns = ["n_ours", "ours_lift_pct", "ours_perturb_pct", "n_random", "random_lift_pct", "random_perturb_pct",
               "noisy_lift_pct", "noisy_perturb_pct"]
    print("\n| part | tool | " + " | ".join(c.replace("_pct", " %").replace("_", " ") for c in columns)
          + " | ours failures |")
    print("|" + "---|" * (len(columns) + 3))
    for row in summary:
        if not row["n_ours"] and not row["random_lift_pct"]:
            continue
        cells = ["" if row[c] is None else (f"{row[c]:.1f}" if isinstance(row[c], float) else str(row[c]))
                 for c in columns]
        failures = " ".join(f"{k}:{v}" for k, v in row["ours_failures"].items())
        print(f"| {row['part']} | {row['tool']} | " + " | ".join(cells) + f" | {failures} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output")
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--grasps", help="folder of the grasp files the runs simulated")
    parser.add_argument("--markdown", action="store_true",
                        help="also print the per part and tool table (rows with a grasp or a success) in Markdown")
    args = parser.parse_args()

    summary, trials, commands, seconds, notes = [], [], [], [], []
    for prefix in args.runs:
        run, rows = _load(prefix)
        summary.extend(run["summary"])
        trials.extend(rows)
        commands.append(run.get("command"))
        seconds.append(run.get("seconds"))
        notes.extend(run.get("notes", []))
    order = {}
    for row in summary:
        order.setdefault(row["tool"], len(order))
    summary.sort(key=lambda r: (r["part"], order[r["tool"]]))
    merged = {"command": commands, "seed": 0, "summary": summary, "totals": totals(summary), "notes": notes,
              "seconds": seconds}
    write_text_atomic(args.output + ".json", json.dumps(merged, indent=1))
    write_text_atomic(args.output + ".csv", summary_csv(summary))

    print(f"{'family':10} {'N ours':>6} {'lift %':>7} {'+push %':>7} {'N rand':>6} {'lift %':>7} {'+push %':>7}"
          f" {'noisy lift %':>12} {'+push %':>7}")
    for family, t in _families(summary).items():
        cells = [t[f"{k}_{p}_pct"] for k in ("ours", "random", "noisy") for p in ("lift", "perturb")]
        text = ["  -  " if c is None else f"{c:5.1f}" for c in cells]
        print(f"{family:10} {t['n_ours']:6d} {text[0]:>7} {text[1]:>7} {t['n_random']:6d} {text[2]:>7} {text[3]:>7}"
              f" {text[4]:>12} {text[5]:>7}")
    if args.markdown:
        _markdown_table(summary)
    print("\nfailing trials of our grasps (lift, or the push after it):")
    for row in trials:
        if row["kind"] != "ours" or row["code"] == "success":
            continue
        view = _planner_view(args.grasps, row["part"], row["tool"], int(row["index"]))
        extra = " ".join(f"{k} {row[k]}" for k in ("reason", "slip_mm", "coverage", "jaw_mm") if row.get(k))
        print(f"  {row['part']} / {row['tool']} / #{row['index']} {row['code']}: {extra}  [planner: {view}]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
