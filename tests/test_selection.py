"""Tool selection: which tools qualify, their order, and the plain reasons for the others."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from cadgrasp.cli import main as cli
from cadgrasp.cad import shapes
from cadgrasp.core.grasps import GraspSet
from cadgrasp.planning.pipeline import plan
from cadgrasp.families.planning import PlanOptions
from cadgrasp.planning.selection import count_directions, select_tools
from cadgrasp.tools import load_tools, parse_tool

CUPS = [t for t in load_tools() if t.family == "suction"]


@pytest.fixture(scope="module")
def heavy_plate(tmp_path_factory):
    # 190 x 190 x 10 mm steel: 2.834 kg; m (g + a) S = 83.9 N
    path = tmp_path_factory.mktemp("heavy") / "plate.step"
    return shapes.write_step(shapes.box(190, 190, 10), str(path))


def test_heavy_plate_rejects_the_small_cups_and_picks_the_large_one(heavy_plate):
    result = plan(heavy_plate, CUPS, material="steel")
    selection = select_tools(result)
    by_name = {row["tool"]: row for row in selection["tools"]}
    assert selection["recommended"] == "Piab piGRIP S-50"
    assert by_name["Piab piGRIP S-50"]["verdict"] == "qualifies" and by_name["Piab piGRIP S-50"]["rank"] == 1
    assert by_name["Piab piGRIP S-50"]["best_force_safety_factor"] == pytest.approx(
        94.2 / (2.834 * (9.80665 + 5)), rel=2e-3)
    assert by_name["Piab piGRIP S-50"]["directions"] == 2  # top and bottom face
    assert by_name["Piab piGRIP S-50"]["best_margin_mm"] > 0
    for small in ("Piab piGRIP S-15", "Piab piGRIP S-25"):
        assert by_name[small]["verdict"] == "rejected"
        assert by_name[small]["reason"].startswith("too heavy")
    assert by_name["Piab piGRIP S-35"]["reason"].startswith("force: holds 46.1 N, needs 83.9 N")
    assert [row["tool"] for row in selection["tools"]][0] == "Piab piGRIP S-50"
    json.dumps(selection, allow_nan=False)


def test_no_tool_can_hold_says_so(heavy_plate):
    result = plan(heavy_plate, CUPS[:2], material="steel")
    selection = select_tools(result)
    assert selection["recommended"] is None
    assert selection["summary"].startswith("No tool in the set can hold this part (2.83 kg)")
    assert all(row["rank"] is None and row["reason"] for row in selection["tools"])


def _set(tool, scores, directions, margins, sf=None):
    n = len(scores)
    approach = np.asarray(directions, dtype=float)
    return GraspSet(tool=tool, positions=np.arange(3 * n, dtype=float).reshape(n, 3), approach=approach,
                    quaternions=np.tile([0, 0, 0, 1.0], (n, 1)), torque_nm=np.zeros(n), score=np.asarray(scores),
                    face=np.zeros(n, np.int64),
                    score_parts={"margin_mm": np.asarray(margins, float), "torque_ratio": np.zeros(n),
                                 "force_safety_factor": np.full(n, 3.0 if sf is None else sf)},
                    rejected={}, n_samples=10)


def _result(sets):
    part = SimpleNamespace(mass=1000.0, mass_kg=1.0, extent=np.array([100.0, 100, 10]))
    return SimpleNamespace(part=part, grasp_sets=sets, options=PlanOptions())


def test_ranking_by_score_then_directions_and_margin_required():
    cup = lambda name: parse_tool({"name": name, "type": "suction", "diameter_mm": 20,  # noqa: E731
                                   "penetration_mm": 0.5, "rated_force_n": 100})
    up, side, tilted = [0, 0, 1.0], [1.0, 0, 0], [np.sin(0.05), 0, np.cos(0.05)]  # tilted: 2.9 deg from up
    sets = [_set(cup("one way"), [0.8, 0.8], [up, tilted], [3, 3]),
            _set(cup("two ways"), [0.8, 0.7], [up, side], [3, 3]),
            _set(cup("best"), [0.9], [up], [1]),
            _set(cup("no margin"), [0.95], [up], [0.0]),
            _set(cup("weak"), [0.99], [up], [5], sf=1.5)]
    selection = select_tools(_result(sets))
    order = [row["tool"] for row in selection["tools"]]
    assert order[:3] == ["best", "two ways", "one way"]
    rows = {row["tool"]: row for row in selection["tools"]}
    assert rows["one way"]["directions"] == 1 and rows["two ways"]["directions"] == 2
    assert rows["no margin"]["verdict"] == "rejected" and "margin" in rows["no margin"]["reason"]
    assert rows["weak"]["verdict"] == "rejected"
    assert selection["recommended"] == "best"


def test_count_directions_clusters_at_the_angle():
    d = np.array([[0, 0, 1.0], [np.sin(np.radians(8)), 0, np.cos(np.radians(8))], [0, 1.0, 0]])
    assert count_directions(d, 10.0) == 2
    assert count_directions(d, 5.0) == 3
    assert count_directions(np.zeros((0, 3)), 10.0) == 0


def test_plan_prints_the_selection_table_and_writes_it(heavy_plate, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")  # rich wraps cells to the terminal width
    tools = tmp_path / "tools.json"
    tools.write_text(json.dumps([t.model_dump(mode="json", exclude_none=True) for t in CUPS]))
    out = tmp_path / "out.json"
    assert cli.main(["plan", heavy_plate, "--tools", str(tools), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "tool selection" in printed and "qualifies" in printed and "too heavy" in printed
    document = json.loads(out.read_text())
    assert document["tool_selection"]["recommended"] == "Piab piGRIP S-50"
