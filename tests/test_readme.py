"""The README's example numbers are what ``plan`` gives for the bundled example part."""
from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_table_script():
    spec = importlib.util.spec_from_file_location("readme_table", ROOT / "examples" / "readme_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_readme_example_table_is_what_plan_prints():
    script = _readme_table_script()
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start, end = script.readme_block(text)
    shown, planned = text[start:end], script.example_table()
    assert shown == planned, "README.md is out of date: python examples/readme_table.py --write"
    # The table is the plan's own: one row per catalogue tool, a header and the summary line.
    from cadgrasp.tools import load_tools

    assert len(planned.splitlines()) == len(load_tools()) + 2


def _anchor(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_links_of_readme_and_docs_point_at_files_and_headings():
    """Every relative link of README.md and docs/*.md names a file of the repo, and an anchor a heading of it."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    broken = []
    for page in pages:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text(encoding="utf-8")):
            if re.match(r"[a-z]+:", target):
                continue
            path, _, anchor = target.partition("#")
            file = (page.parent / path).resolve() if path else page
            if not file.exists():
                broken.append(f"{page.name}: {target}")
            elif anchor and file.suffix == ".md":
                headings = re.findall(r"^#+ (.+)$", file.read_text(encoding="utf-8"), flags=re.M)
                if anchor not in {_anchor(h) for h in headings}:
                    broken.append(f"{page.name}: {target} (no such heading)")
    assert not broken, broken


def test_readme_is_a_front_door():
    """The README stays short; the reference lives in docs/ and the README links every page there."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    linked = set(re.findall(r"\]\(docs/([\w\-]+\.md)", text))
    unlinked = {page.name for page in (ROOT / "docs").glob("*.md")} - linked
    assert not unlinked, f"README.md links no docs/{sorted(unlinked)}: add a line to its Documentation table"


def _family_lift_pct(report: Path) -> dict[str, float]:
    """Per family, the share of our grasps' trials that lifted the part (%), and ``random`` for the baseline."""
    rows = json.loads(report.read_text(encoding="utf-8"))["summary"]
    lifted, trials = {}, {}
    for row in rows:
        for name, kind in ((row["family"], "ours"), ("random", "random")):
            if row[f"n_{kind}"]:
                trials[name] = trials.get(name, 0) + row[f"n_{kind}"]
                lifted[name] = lifted.get(name, 0) + row[f"n_{kind}"] * row[f"{kind}_lift_pct"] / 100
    return {name: round(100 * lifted[name] / trials[name], 1) for name in trials}


def test_simulation_page_shows_the_reports_lift_rates():
    """docs/simulation.md quotes the lift rates of docs/simulation_report.json (steel) and _abs.json (ABS)."""
    text = " ".join((ROOT / "docs" / "simulation.md").read_text(encoding="utf-8").split())
    number = r"([\d.]+) %"
    match = re.search(rf"lift in {number} / {number} \(suction, steel / ABS\), {number} / {number} \(foam\) and "
                      rf"{number} / {number} \(grippers;.*? against {number} / {number} for random grasps", text)
    assert match, "docs/simulation.md no longer has the sentence with the report's lift rates"
    shown = [float(x) for x in match.groups()]
    steel, abs_ = (_family_lift_pct(ROOT / "docs" / name) for name in ("simulation_report.json",
                                                                         "simulation_report_abs.json"))
    assert shown == [steel["suction"], abs_["suction"], steel["sponge"], abs_["sponge"],
                     steel["gripper"], abs_["gripper"], steel["random"], abs_["random"]]


def test_paths_named_in_readme_and_docs_exist():
    """A repo path in a code span of the README or docs/ (`src/...`, `tests/...`, `bench/...`) names a real file."""
    missing = []
    for page in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for path in re.findall(r"`((?:src|tests|bench|examples|docs)/[^`\s]*)`", page.read_text(encoding="utf-8")):
            if not any(c in path for c in "<*") and not (ROOT / path).exists():
                missing.append(f"{page.relative_to(ROOT)}: {path}")
    assert not missing, f"moved or deleted? update the page: {missing}"


def test_pose_simulation_page_shows_the_holds_report():
    """docs/simulation_poses.md quotes the tables and target lines that bench/sim_holds_report.py
    renders from its written report, docs/simulation_holds.json."""
    spec = importlib.util.spec_from_file_location("sim_holds_report", ROOT / "bench" / "sim_holds_report.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    report = json.loads((ROOT / "docs" / "simulation_holds.json").read_text(encoding="utf-8"))
    page = (ROOT / "docs" / "simulation_poses.md").read_text(encoding="utf-8")
    assert script.page_text(report) in page, ("docs/simulation_poses.md is out of date: python bench/sim_holds_report.py "
                                             "WORK --report-only --write PREFIX; copy PREFIX.json to docs/simulation_holds.json and "
                                             "paste PREFIX.md into the page")
