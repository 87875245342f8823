"""Behaviour check for refactors: plan every part at two commits and report every grasp-file difference.

    python bench/compare_outputs.py BASE [NEW] [--parts DIR ...] [--jobs N] [-- PLAN OPTIONS]

BASE and NEW are git revisions of this repository; NEW defaults to the working tree (uncommitted
changes included). Each side's source is exported to a temporary folder (``git archive``; the
working tree is read as it is) and plans every STEP file of the part folders (default
``../shared/cad`` and ``examples/``) with ``cadgrasp plan`` in a process of its own, on its own
``src/``. A part that ``plan`` refuses is compared by its exit code and error line.

Every plan is a cold one (``CADGRASP_WARM_S=0`` keeps revisions that had warm processes from
leaving any).

The grasp files must be identical except ``export_time`` and ``meta.run.timings_s``; numbers are
compared exactly (``--tolerance`` loosens that, for a change meant to move the last bits). Exit 0
when both sides agree, 1 when they differ (each difference is listed by part and JSON path).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_PARTS = [ROOT.parent / "shared" / "cad", ROOT / "examples"]
VOLATILE = (("export_time",), ("meta", "run", "timings_s"))

#: Set for every plan: revisions before issue 21 left warm processes unless told not to.
COLD = {"CADGRASP_WARM_S": "0"}


def export_tree(revision: str | None, into: Path) -> Path:
    """A copy of the repository's ``src/`` at ``revision`` (None: the working tree) under ``into``,
    compiled to bytecode as ``pip install`` leaves a package (an uncompiled tree is compiled again
    by every process that imports it, when bytecode writing is off)."""
    into.mkdir(parents=True)
    if revision is None:
        subprocess.run(["cp", "-r", str(ROOT / "src"), str(into)], check=True)
    else:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", revision, "src"], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(into / "src")], check=True,
                   env={**os.environ, "PYTHONDONTWRITEBYTECODE": ""})
    return into / "src"


def find_parts(folders: list[Path]) -> list[Path]:
    parts = []
    for folder in folders:
        if folder.is_dir():
            parts += sorted(p for p in folder.iterdir() if p.suffix.lower() in (".step", ".stp"))
    return parts


def plan_one(src: Path, part: Path, out: Path, plan_args: list[str]) -> dict:
    """{"code", "stderr" (its last line), "document" (without the volatile fields)} of one
    ``cadgrasp plan`` process on ``src``."""
    env = {**os.environ, **COLD, "PYTHONPATH": str(src)}
    run = subprocess.run([sys.executable, "-m", "cadgrasp", "plan", str(part), "-o", str(out), "--quiet", *plan_args],
                         env=env, capture_output=True, text=True)
    outcome = {"code": run.returncode, "stderr": run.stderr.strip().splitlines()[-1:]}
    if out.exists():
        outcome["document"] = without_volatile(json.loads(out.read_text()))
    return outcome


def without_volatile(document: dict) -> dict:
    """``document`` without the fields that differ from run to run (``VOLATILE``)."""
    for path in VOLATILE:
        holder = document
        for key in path[:-1]:
            holder = holder.get(key, {})
        holder.pop(path[-1], None)
    return document


def differences(a, b, path: str, tolerance: float, found: list[str], limit: int = 20) -> None:
    """Append a line per difference between two JSON values (at most ``limit``)."""
    if len(found) >= limit:
        return
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                found.append(f"{path}.{key}: only in {'new' if key in b else 'base'}")
            else:
                differences(a[key], b[key], f"{path}.{key}", tolerance, found, limit)
        if list(a) != list(b) and set(a) == set(b):
            found.append(f"{path}: same keys, different order")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            found.append(f"{path}: length {len(a)} -> {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            differences(x, y, f"{path}[{i}]", tolerance, found, limit)
    elif (isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool)
          and not isinstance(b, bool)):
        if a != b and abs(a - b) > tolerance * max(1.0, abs(a), abs(b)):
            found.append(f"{path}: {a!r} -> {b!r}")
    elif a != b:
        found.append(f"{path}: {str(a)[:80]!r} -> {str(b)[:80]!r}")


def main() -> int:
    argv = sys.argv[1:]
    plan_args = []
    if "--" in argv:
        at = argv.index("--")
        argv, plan_args = argv[:at], argv[at + 1:]
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("base", help="git revision to compare against (e.g. main, HEAD~1)")
    parser.add_argument("new", nargs="?", help="git revision (default: the working tree)")
    parser.add_argument("--parts", type=Path, nargs="+", default=DEFAULT_PARTS)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--tolerance", type=float, default=0.0, help="relative tolerance for numbers")
    args = parser.parse_args(argv)

    parts = find_parts(args.parts)
    if not parts:
        print("no STEP files in " + ", ".join(map(str, args.parts)), file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix="cadgrasp-compare-") as tmp:
        tmp = Path(tmp)
        sides = {"base": export_tree(args.base, tmp / "base"), "new": export_tree(args.new, tmp / "new")}
        jobs = [(side, src, i, part) for i, part in enumerate(parts) for side, src in sides.items()]
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            outcomes = list(pool.map(
                lambda job: plan_one(job[1], job[3], tmp / f"{job[0]}_{job[2]}.json", plan_args), jobs))
        by_key = {(side, i): outcome for (side, _, i, _), outcome in zip(jobs, outcomes)}

    changed = 0
    for i, part in enumerate(parts):
        base, new = by_key["base", i], by_key["new", i]
        found: list[str] = []
        differences({k: v for k, v in base.items()}, {k: v for k, v in new.items()}, "", args.tolerance, found)
        label = part.name
        if found:
            changed += 1
            print(f"DIFFERS {label}")
            for line in found:
                print(f"    {line}")
        else:
            status = "planned" if base["code"] == 0 else f"refused alike (exit {base['code']})"
            print(f"same    {label} ({status})")
    print(f"{len(parts) - changed} of {len(parts)} parts identical between {args.base} and "
          f"{args.new or 'the working tree'}" + (f" (plan options: {' '.join(plan_args)})" if plan_args else ""))
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
