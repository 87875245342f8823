"""The pose simulation report before and after the load and robustness checks: plan every part of
../shared/cad and the examples with a base revision and with this tree, in steel and ABS; simulate
the grasps reachable in poses 0 and 1 (with their noisy copies) with this tree's simulation; print
per family and side the lift rates against the targets, and what the new checks removed and why.

    python bench/sim_holds_report.py WORK [--base REV] [--parts DIR] [--max-grasps N] [--noisy-copies N]
                                          [--jobs N]
                                          [--only NAME] [--report-only] [--write PREFIX]

Resumable and cheap enough to run beside other work: every plan and every (side, material, pose,
part) simulation is its own command whose output is kept under WORK; a rerun does only what is
missing (delete WORK/plans/new_* and WORK/sim/new_* after changing the tree). Both sides' source
trees are copied into WORK once, so the run measures the tree as it was when it started.
``--max-grasps`` (default 3) of each tool's reachable grasps per pose, best first, each with
``--noisy-copies`` (default 4) noisy copies (2 mm / 3 deg, each its own draw); the example part is also simulated with every grasp of every tool,
lifted along the tool axis (``simulate`` without ``--pose``), and in poses 0 and 1 with every
reachable grasp, in aluminium (its README material).

``--write PREFIX`` writes PREFIX.json (per side, material and pose the summary rows of every part)
and PREFIX.md (the tables ``docs/simulation_poses.md`` quotes).
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_outputs import export_tree, find_parts  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MATERIALS = ("steel", "abs")
POSES = (0, 1)
SIDES = ("base", "new")
EXAMPLE = ROOT / "examples" / "mounting_plate.step"
EXAMPLE_MATERIAL = "aluminium"
TARGET_LIFT, TARGET_NOISY = 98.0, 95.0
FAMILY_NAMES = {"gripper": "gripper", "sponge": "foam", "suction": "suction", "suction_array": "cup array"}


def manifest_units() -> dict:
    with open(ROOT / "docs" / "simulation_manifest.csv", encoding="utf-8", newline="") as handle:
        return {Path(row["path"]).name: row["unit"] for row in csv.DictReader(handle) if row.get("unit")}


def _cli(src: Path, *args, log: Path) -> int:
    """``python -m cadgrasp ARGS`` on the source tree ``src``, its output appended to ``log``."""
    env = {**os.environ, "PYTHONPATH": str(src), "CADGRASP_WARM_S": "0"}
    with open(log, "a", encoding="utf-8") as handle:
        handle.write("$ cadgrasp " + " ".join(map(str, args)) + "\n")
        handle.flush()
        return subprocess.run([sys.executable, "-m", "cadgrasp", *map(str, args)], env=env, stdout=handle,
                              stderr=subprocess.STDOUT).returncode


def _grasps_file(folder: Path, part: Path) -> Path:
    return folder / f"{part.stem}_grasps.json"


def plan_all(work: Path, trees: dict, parts: list[Path]) -> None:
    """Every part planned by each side in each material (and the example in aluminium), skipping
    grasp files already written."""
    units = manifest_units()
    jobs = [(side, material, part) for side in SIDES for material in MATERIALS for part in parts]
    jobs += [(side, EXAMPLE_MATERIAL, EXAMPLE) for side in SIDES]
    for side, material, part in jobs:
        folder = work / "plans" / f"{side}_{material}"
        folder.mkdir(parents=True, exist_ok=True)
        out = _grasps_file(folder, part)
        if out.exists() or (folder / f"{part.stem}.failed").exists():
            continue
        unit = ["--unit", units[part.name]] if part.name in units else []
        code = _cli(trees[side], "plan", part, "-o", out, "--material", material, "--allow-assembly", "--quiet",
                    *unit, log=work / "plan.log")
        if code != 0:
            (folder / f"{part.stem}.failed").write_text(f"exit {code}\n")


def simulate_all(work: Path, trees: dict, parts: list[Path], max_grasps: int, jobs: int, copies: int) -> None:
    """Each side's reachable grasps in poses 0 and 1 of every part and material, simulated by this
    tree; the example part's every grasp as well. Runs already written are kept."""
    runs = []
    # This tree's side first: its failures are what the report is run for.
    for side in reversed(SIDES):
        runs += [(side, material, pose, part, ["--max-grasps", max_grasps, "--pose", pose, "--noisy-copies", copies])
                 for material in MATERIALS for pose in POSES for part in parts]
        runs.append((side, EXAMPLE_MATERIAL, "axis", EXAMPLE, ["--max-grasps", "all", "--no-noise", "--random", 0]))
        runs += [(side, EXAMPLE_MATERIAL, pose, EXAMPLE, ["--max-grasps", "all", "--pose", pose, "--noisy-copies", copies])
                 for pose in POSES]
    for side, material, pose, part, options in runs:
        grasps = _grasps_file(work / "plans" / f"{side}_{material}", part)
        folder = work / "sim" / f"{side}_{material}_{pose}"
        folder.mkdir(parents=True, exist_ok=True)
        prefix = folder / part.stem
        if not grasps.exists() or prefix.with_suffix(".json").exists() or prefix.with_suffix(".skipped").exists():
            continue
        code = _cli(trees["new"], "simulate", part, grasps, "-o", prefix, "--jobs", jobs, "--quiet",
                    "--allow-assembly", *options, log=work / "simulate.log")
        if code != 0 or not prefix.with_suffix(".json").exists():
            prefix.with_suffix(".skipped").write_text(f"exit {code}\n")


def _rows(work: Path, side: str, material: str, pose) -> list[dict]:
    rows = []
    for path in sorted((work / "sim" / f"{side}_{material}_{pose}").glob("*.json")):
        rows += json.loads(path.read_text(encoding="utf-8"))["summary"]
    return rows


def _rate(rows: list[dict], kind: str, phase: str = "lift"):
    n = sum(r[f"n_{kind}"] for r in rows)
    if n == 0:
        return 0, None
    return n, 100.0 * sum(r[f"n_{kind}"] * (r[f"{kind}_{phase}_pct"] or 0) / 100.0 for r in rows) / n


def family_table(work: Path) -> list[dict]:
    """Per material, pose, family and side: trials of ours and their lift / +push rates, noisy trials
    and their lift rate."""
    table = []
    for material in MATERIALS:
        for pose in POSES:
            for family in (*FAMILY_NAMES, "all"):
                entry = {"material": material, "pose": pose, "family": FAMILY_NAMES.get(family, family)}
                for side in SIDES:
                    rows = [r for r in _rows(work, side, material, pose) if family == "all" or r["family"] == family]
                    entry[side] = {"n": _rate(rows, "ours")[0], "lift": _rate(rows, "ours")[1],
                                   "push": _rate(rows, "ours", "perturb")[1], "n_noisy": _rate(rows, "noisy")[0],
                                   "noisy": _rate(rows, "noisy")[1]}
                table.append(entry)
    return table


def removals(work: Path) -> dict:
    """Per family and material: holding grasps in poses 0 and 1 the new checks remove, by rule, from
    the new side's grasp files (each grasp counted once per pose), and the grasps reachable there
    on each side."""
    counts: dict = defaultdict(lambda: defaultdict(int))
    reasons: dict = defaultdict(lambda: defaultdict(int))
    for material in MATERIALS:
        for path in sorted((work / "plans" / f"base_{material}").glob("*_grasps.json")):
            for pose in (json.loads(path.read_text(encoding="utf-8")).get("poses") or [])[:2]:
                for row in (pose.get("tool_selection") or {}).get("tools", []):
                    key = (FAMILY_NAMES.get(row["family"], row["family"]), material)
                    counts[key]["reachable_before"] += len(pose["reachable"].get(f"tool_{row['tool_index']}", []))
        for path in sorted((work / "plans" / f"new_{material}").glob("*_grasps.json")):
            document = json.loads(path.read_text(encoding="utf-8"))
            for pose in (document.get("poses") or [])[:2]:
                for row in (pose.get("tool_selection") or {}).get("tools", []):
                    key = (FAMILY_NAMES.get(row["family"], row["family"]), material)
                    for rule, n in (row.get("unreachable") or {}).items():
                        counts[key][rule] += n
                    reachable = len(pose["reachable"].get(f"tool_{row['tool_index']}", []))
                    counts[key]["reachable"] += reachable
                    if row.get("load_reason"):
                        need = row["load_reason"].split(":", 1)[1].split(",")[0].strip()
                        reasons[key][re.sub(r"^needs \S+ \S+ (of )?", "", need)] += 1
    return {f"{family} {material}": {"counts": dict(c), "load_kinds": dict(reasons[(family, material)])}
            for (family, material), c in sorted(counts.items())}


def failure_codes(work: Path) -> dict:
    """Per side, family, material and pose: the failure codes of the trials that did not lift
    (ours and noisy), counted, from the trial tables."""
    counts: dict = defaultdict(lambda: defaultdict(int))
    for side in SIDES:
        for material in MATERIALS:
            for pose in POSES:
                for path in sorted((work / "sim" / f"{side}_{material}_{pose}").glob("*_trials.csv")):
                    with open(path, encoding="utf-8", newline="") as handle:
                        for trial in csv.DictReader(handle):
                            if trial["kind"] in ("ours", "noisy") and trial["lift_code"] != "success":
                                family = FAMILY_NAMES.get(trial["family"], trial["family"])
                                counts[f"{side} {family} {material} {pose}"][f"{trial['kind']} {trial['lift_code']}"] += 1
    return {key: dict(sorted(c.items())) for key, c in sorted(counts.items())}


def simulated(work: Path) -> dict:
    """Per side, material and pose: how many parts have a finished simulation (a part without
    reachable grasps counts: its run says so)."""
    return {f"{side} {material} {pose}": len(list((work / "sim" / f"{side}_{material}_{pose}").glob("*.json")))
            for side in SIDES for material in MATERIALS for pose in POSES}


def example_check(work: Path) -> dict:
    """The example part: per side and run (axis, poses 0, 1) trials of every tool and how many lifted."""
    out = {}
    for side in SIDES:
        for pose in ("axis", *POSES):
            rows = _rows(work, side, EXAMPLE_MATERIAL, pose)
            n, lift = _rate(rows, "ours")
            failing = [f"{r['tool']}: {r['ours_failures']}" for r in rows if r["n_ours"] and r["ours_lift_pct"] < 100]
            out[f"{side} {pose}"] = {"n": n, "lift": lift, "failing": failing}
    return out


def _pct(value) -> str:
    return "-" if value is None else f"{value:.1f}"


def markdown(table: list[dict], removed: dict, example: dict, max_grasps: int, failures: dict, done: dict,
             n_parts: int, copies: int = 1) -> str:
    runs = ", ".join(f"{key.replace('base', 'before').replace('new', 'after')} {n}" for key, n in done.items())
    noisy = "one noisy copy" if copies == 1 else f"{copies} noisy copies"
    lines = [f"Best {max_grasps} reachable grasps per tool and pose, each with {noisy} (2 mm / 3 deg).",
             f"Parts simulated (of {n_parts}) per side, material and pose: {runs}.", "",
             "| material | pose | family | before N | lift % | +push % | noisy % | after N | lift % | +push % | noisy % |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for e in table:
        b, a = e["base"], e["new"]
        lines.append(f"| {e['material']} | {e['pose']} | {e['family']} | {b['n']} | {_pct(b['lift'])} | "
                     f"{_pct(b['push'])} | {_pct(b['noisy'])} | {a['n']} | {_pct(a['lift'])} | {_pct(a['push'])} | "
                     f"{_pct(a['noisy'])} |")
    lines += ["", "| family, material | reachable before | after | removed: load | removed: robustness | tilted | on or touching support "
              "| load reasons (tools x poses) |", "|---|---|---|---|---|---|---|---|"]
    for key, entry in removed.items():
        c = entry["counts"]
        kinds = ", ".join(f"{kind} {n}" for kind, n in sorted(entry["load_kinds"].items()))
        lines.append(f"| {key} | {c.get('reachable_before', 0)} | {c.get('reachable', 0)} | {c.get('load', 0)} | {c.get('robustness', 0)} | "
                     f"{c.get('tilted', 0)} | {c.get('on_support', 0) + c.get('touches_support', 0)} | {kinds} |")
    lines += ["", "| example (aluminium) | before N | lift % | after N | lift % |", "|---|---|---|---|---|"]
    for run in ("axis", *POSES):
        b, a = example[f"base {run}"], example[f"new {run}"]
        lines.append(f"| {run} | {b['n']} | {_pct(b['lift'])} | {a['n']} | {_pct(a['lift'])} |")
    lines += ["", "| side, family, material, pose | trials that did not lift, by failure code |", "|---|---|"]
    for key, codes in failures.items():
        lines.append(f"| {key} | {', '.join(f'{code} {n}' for code, n in codes.items())} |")
    return "\n".join(lines) + "\n"


def targets(table: list[dict], example: dict) -> list[str]:
    """The issue's targets against the new side, one line each."""
    out = []
    for e in table:
        a = e["new"]
        if e["family"] == "all" or not a["n"]:
            continue
        ok = (a["lift"] or 0) >= TARGET_LIFT and (a["noisy"] is None or a["noisy"] >= TARGET_NOISY)
        out.append(f"{'met    ' if ok else 'NOT met'} {e['material']:5s} pose {e['pose']} {e['family']:8s} "
                   f"lift {_pct(a['lift'])} % of {a['n']} (>= {TARGET_LIFT:g}), noisy {_pct(a['noisy'])} % "
                   f"(>= {TARGET_NOISY:g})")
    axis = example["new axis"]
    out.append(f"{'met    ' if axis['lift'] == 100 else 'NOT met'} example: every grasp of every tool lifts "
               f"({_pct(axis['lift'])} % of {axis['n']}) {'; '.join(axis['failing'])}")
    return out


def page_text(report: dict) -> str:
    """The tables and the target lines of a report (``--write``'s JSON), as ``docs/simulation_poses.md``
    quotes them."""
    text = markdown(report["families"], report["removed"], report["example"], report["max_grasps"], report["failures"],
                    report["simulated"], report["n_parts"], report.get("noisy_copies", 1))
    return text + "\n" + "".join(f"    {line}\n" for line in targets(report["families"], report["example"]))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("work", type=Path, help="folder for the trees, plans, simulations and logs")
    parser.add_argument("--base", default="HEAD", help="revision before the checks (default HEAD)")
    parser.add_argument("--parts", type=Path, default=ROOT.parent / "shared" / "cad")
    parser.add_argument("--only", default="", help="only parts whose file name contains this")
    parser.add_argument("--max-grasps", type=int, default=3)
    parser.add_argument("--noisy-copies", type=int, default=4, help="noisy copies of each grasp (default 4)")
    parser.add_argument("--jobs", type=int, default=1, help="trial worker processes per simulation (default 1)")
    parser.add_argument("--report-only", action="store_true", help="tabulate what is there, run nothing")
    parser.add_argument("--write", help="write PREFIX.json and PREFIX.md")
    args = parser.parse_args()

    work = args.work.resolve()
    parts = [p for p in find_parts([args.parts]) if args.only in p.name]
    trees = {side: work / "trees" / side / "src" for side in SIDES}
    if not args.report_only:
        for side, revision in (("base", args.base), ("new", None)):
            if not trees[side].exists():
                export_tree(revision, work / "trees" / side)
        plan_all(work, trees, parts)
        simulate_all(work, trees, parts, args.max_grasps, args.jobs, args.noisy_copies)
    report = {"max_grasps": args.max_grasps, "noisy_copies": args.noisy_copies, "n_parts": len(parts), "simulated": simulated(work),
              "families": family_table(work), "removed": removals(work),
              "example": example_check(work), "failures": failure_codes(work)}
    text = page_text(report)
    print(text)
    if args.write:
        Path(args.write + ".json").write_text(json.dumps(report, indent=1) + "\n")
        Path(args.write + ".md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
