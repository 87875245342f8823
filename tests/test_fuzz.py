"""Fuzzing: mutated copies of the example part (tests/mutations.py, fixed seeds) end cleanly, every one.

A run may end in grasps (exit 0, a schema-valid file) or in a one-line error (exit 2, no file); never
in a traceback, a signal, an internal error or a file left behind. The copies go through one
``cadgrasp batch`` (one process; each part in its own child) and a few through ``cadgrasp plan``.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import jsonschema
import pytest

from cadgrasp.export import load_schema
from mutations import KINDS, mutate

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "mounting_plate.step"
PER_KIND = 10
SEED = 11
#: Seconds a copy may take: far above a sound copy's plan, so only a hang reaches it.
TIME_LIMIT_S = 60
#: One small cup keeps each part that does load quick to plan (the catalogue is tested elsewhere).
CUP = [{"name": "cup 20", "type": "suction", "diameter_mm": 20, "penetration_mm": 0.5, "rated_force_n": 40}]


@pytest.fixture(scope="module")
def mutated(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mutated")
    data = EXAMPLE.read_bytes()
    paths = []
    for kind in KINDS:
        for k in range(PER_KIND):
            path = folder / f"{kind}_{k:02d}.step"
            path.write_bytes(mutate(data, kind, SEED * 1000 + k))
            paths.append(path)
    tools = tmp_path_factory.mktemp("tools") / "cup.json"
    tools.write_text(json.dumps(CUP))
    return folder, paths, tools


def test_mutations_are_deterministic_and_really_differ():
    data = EXAMPLE.read_bytes()
    for kind in KINDS:
        assert mutate(data, kind, 5) == mutate(data, kind, 5)
        assert mutate(data, kind, 5) != data
    assert len({mutate(data, "flip", s) for s in range(10)}) == 10


@pytest.mark.slow
def test_every_mutated_part_ends_in_grasps_or_one_line(mutated, tmp_path, cli):
    folder, paths, tools = mutated
    assert len(paths) >= 40
    out = tmp_path / "out"
    # numbers_00 hangs OpenCASCADE's reader (found by this test): the time limit makes it a row.
    result = cli("batch", folder, "-o", out, "--tools", tools, "--spacing", "5", "--jobs", "2",
                      "--time-limit", str(TIME_LIMIT_S), "--quiet", timeout=1200)
    assert result.returncode in (0, 3), result.stderr
    assert "Traceback" not in result.stderr and result.stderr.strip() == "", result.stderr
    rows = json.loads((out / "summary.json").read_text())["parts"]
    assert [Path(r["path"]).name for r in rows] == sorted(p.name for p in paths)
    schema = load_schema()
    expected_files = {"summary.csv", "summary.json"}
    for row in rows:
        if row["status"] == "ok":
            jsonschema.validate(json.loads(Path(row["output"]).read_text()), schema)
            expected_files.add(Path(row["output"]).name)
        else:
            error = row["error"]
            assert "\n" not in error and error.startswith(row["path"] + ": "), error
            assert "internal error" not in error and "planner crashed" not in error, error
            assert row["output"] is None  # a failed part names no output: none was written
    assert set(os.listdir(out)) == expected_files  # no temp file, no half-written grasp file
    kinds = {k: [r["status"] for r in rows if Path(r["path"]).name.startswith(k)] for k in KINDS}
    assert all(len(v) == PER_KIND for v in kinds.values())


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_plan_on_a_mutated_part_exits_0_with_a_valid_file_or_2_with_one_line(mutated, tmp_path, kind, cli):
    folder, _, tools = mutated
    path = folder / f"{kind}_01.step"
    out = tmp_path / "grasps.json"
    result = cli("plan", path, "-o", out, "--tools", tools, "--spacing", "5", "--quiet",
                      "--time-limit", str(TIME_LIMIT_S), timeout=1200)
    assert "Traceback" not in result.stderr
    if result.returncode == 0:
        jsonschema.validate(json.loads(out.read_text()), load_schema())
        assert os.listdir(tmp_path) == ["grasps.json"]
    else:
        assert result.returncode == 2, (result.returncode, result.stderr)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"cadgrasp: error: {path}: "), result.stderr
        assert os.listdir(tmp_path) == []
