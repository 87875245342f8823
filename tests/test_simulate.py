"""`cadgrasp simulate`: trials on a pool give the trials of one process, tool selection, the table
at 80 and 120 columns, nothing from PyBullet's C code on the terminal, Ctrl-C keeps what is done."""
from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest

pytest.importorskip("pybullet")

from cadgrasp.cad import shapes  # noqa: E402

TOOLS = [{"name": "cup 30", "type": "suction", "diameter_mm": 30, "penetration_mm": 0.5},
         {"name": "tiny cup", "type": "suction", "diameter_mm": 10, "penetration_mm": 0.5, "max_payload_kg": 0.001},
         {"name": "jaws", "type": "gripper", "max_opening_mm": 85, "finger_width_mm": 20, "finger_depth_mm": 40,
          "grip_force_n": 100, "friction_coefficient": 0.5}]
FAST = ["--max-grasps", "2", "--random", "3", "--lift-mm", "20"]


@pytest.fixture(scope="module")
def planned(tmp_path_factory, cli):
    """A 60 x 40 x 20 mm box (48 g at 1 g/cm^3) and its grasp file for a cup, a cup rated for 1 g and jaws."""
    folder = tmp_path_factory.mktemp("sim")
    part = shapes.write_step(shapes.centred_box(60, 40, 20), os.fspath(folder / "box.step"), "MM")
    tools = folder / "tools.json"
    tools.write_text(json.dumps(TOOLS))
    grasps = folder / "box_grasps.json"
    result = cli("plan", part, "--tools", tools, "--density", "1.0", "-o", grasps, "--quiet")
    assert result.returncode == 0, result.stderr
    return part, grasps, folder


def test_pool_gives_the_trials_of_one_process(planned):
    from cadgrasp.io.grasp_file import read_grasp_file
    from cadgrasp.part.model import load_part
    from cadgrasp.trials import part_trials
    from cadgrasp.sim import runner

    part_path, grasps, _ = planned
    document = read_grasp_file(os.fspath(grasps), need_tools=True)
    part = load_part(part_path, density=1.0)
    options = part_trials.RunOptions(n_random=4, max_grasps=3)
    results = []
    for jobs in (1, 2):
        with runner.Runner(jobs) as trial_runner:
            rows, summary, _, complete = part_trials.simulate_document(part, document, options,
                                                                       trial_runner=trial_runner, tools=["cup 30"])
        assert complete
        results.append([(r["kind"], r["index"], r["code"], r.get("peel_nm")) for r in rows])
    n_ours = sum(kind == "ours" for kind, *_ in results[0])
    assert results[0] == results[1] and n_ours >= 1 and len(results[0]) == 2 * n_ours + 4


def test_noisy_copies_give_that_many_noisy_trials_per_grasp(planned):
    from cadgrasp.io.grasp_file import read_grasp_file
    from cadgrasp.part.model import load_part
    from cadgrasp.trials import part_trials
    from cadgrasp.sim import runner

    part_path, grasps, _ = planned
    document = read_grasp_file(os.fspath(grasps), need_tools=True)
    part = load_part(part_path, density=1.0)
    options = part_trials.RunOptions(n_random=0, max_grasps=2, noisy_copies=3)
    with runner.Runner(1) as trial_runner:
        rows, summary, _, complete = part_trials.simulate_document(part, document, options,
                                                                   trial_runner=trial_runner, tools=["cup 30"])
    assert complete
    n_ours = sum(r["kind"] == "ours" for r in rows)
    noisy = [r for r in rows if r["kind"] == "noisy"]
    assert n_ours >= 1 and len(noisy) == 3 * n_ours and summary[0]["n_noisy"] == 3 * n_ours


def test_a_trial_does_not_depend_on_the_trials_before_it(planned):
    from cadgrasp.families import family
    from cadgrasp.families.gripper import simulation as gripper
    from cadgrasp.part.model import load_part
    from cadgrasp.sim.world import PartWorld, SimOptions
    from cadgrasp.tools import parse_tool

    part = load_part(planned[0], density=1.0)
    spec = parse_tool(TOOLS[2], "jaws")
    tool = family(spec.family).simulation(spec).tool
    options = SimOptions(lift_mm=20.0, settle_s=0.05, hold_s=0.1, perturb_s=0.2)
    grasps = [([0, 0, 5.0], [0, 0, 1], [1, 0, 0], 40.0), ([10, 0, 0], [0, 0, 1], [0, 1, 0], 40.0)]
    with PartWorld(part, options, friction=1.0) as world:
        in_sequence = [gripper.run_trial(world, tool, *g) for g in grasps]
    with PartWorld(part, options, friction=1.0) as world:
        alone = gripper.run_trial(world, tool, *grasps[1])
    assert in_sequence[1].code == alone.code and in_sequence[1].detail == alone.detail


def test_simulate_one_tool_compact_table_and_no_pybullet_banner(planned, tmp_path, cli):
    part, grasps, _ = planned
    out = tmp_path / "sim"
    result = cli("simulate", part, grasps, "-o", out, "--tool", "cup 30", "--tool", "tiny cup", *FAST,
                 env={"COLUMNS": "80"})
    assert result.returncode == 0, result.stderr
    text = result.stdout + result.stderr
    assert "pybullet build time" not in text and "argv[0]" not in text
    table = [line for line in result.stdout.splitlines() if line[:1] in "┏┃┡│└"]
    assert table and max(len(line) for line in table) <= 80
    document = json.loads((tmp_path / "sim.json").read_text())
    assert document["complete"] is True
    assert [r["tool"] for r in document["summary"]] == ["cup 30", "tiny cup"]
    tiny = document["summary"][1]
    assert tiny["n_ours"] == 0 and "payload" in tiny["no_grasps"]
    header = next(line for line in result.stdout.splitlines() if "ours lift" in line)
    assert "random lift" in header and "+push" not in header
    tiny_line = next(line for line in result.stdout.splitlines() if "tiny cup" in line and "│" in line)
    assert tiny_line.split("│")[2].strip() == "-"
    assert any("tiny cup: no grasps" in line and "payload" in line for line in result.stdout.splitlines())


def test_simulate_wide_table_from_120_columns(planned, tmp_path, cli):
    part, grasps, _ = planned
    result = cli("simulate", part, grasps, "-o", tmp_path / "sim", "--tool", "cup 30", *FAST, env={"COLUMNS": "120"})
    assert result.returncode == 0, result.stderr
    header = [line for line in result.stdout.splitlines() if line[:1] == "┃"]
    assert len(header) == 1 and "+push %" in header[0] and "failures of ours" in header[0]


def test_unknown_tool_name_is_a_one_line_error(planned, tmp_path, cli):
    part, grasps, _ = planned
    result = cli("simulate", part, grasps, "-o", tmp_path / "sim", "--tool", "no such tool")
    assert result.returncode == 2
    assert "no such tool" in result.stderr and "cup 30" in result.stderr and len(result.stderr.splitlines()) == 1
    assert not (tmp_path / "sim.json").exists()


#: A progress bar of the cup's trials with at least one chunk of them done ("box.step cup 30 ━━╸━ 16/5004").
CUP_TRIALS_RUNNING = r"cup 30\b.*\b[1-9]\d*/\d+"


@pytest.mark.slow
def test_ctrl_c_writes_the_trials_done_and_exits_130(planned, tmp_path, cli):
    part, grasps, _ = planned
    out = tmp_path / "sim"
    # On a terminal, as a user runs it: Ctrl-C interrupts the whole process group, the command and its
    # part's child, once the progress bar shows trials done.
    running = cli.start("simulate", part, grasps, "-o", out, "--jobs", "1", "--tool", "cup 30", "--random", "5000",
                        "--lift-mm", "20", terminal=True)
    running.wait_for(CUP_TRIALS_RUNNING, stream="stderr")
    running.signal(signal.SIGINT)
    result = running.finish()
    assert result.returncode == 130, result.stderr
    assert "interrupted" in result.stdout + result.stderr
    document = json.loads((tmp_path / "sim.json").read_text())
    assert document["complete"] is False
    row = document["summary"][0]
    assert row["incomplete"] is True
    trials = (tmp_path / "sim_trials.csv").read_text().splitlines()
    assert 0 < len(trials) - 1 == row["n_ours"] + row["n_random"] + row["n_noisy"] < 5000 + 2 * row["n_ours"]


@pytest.mark.slow
def test_ctrl_c_on_a_pool_of_workers_leaves_no_process_behind(planned, tmp_path, cli):
    """With --jobs 2 the trials run on worker processes: after Ctrl-C none of them (nor anything else
    the command started) is left running."""
    import time
    import uuid

    part, grasps, _ = planned
    tag = uuid.uuid4().hex
    running = cli.start("simulate", part, grasps, "-o", tmp_path / "sim", "--jobs", "2", "--random", "400",
                        env={"CADGRASP_TEST_TAG": tag}, terminal=True)
    running.wait_for(CUP_TRIALS_RUNNING, stream="stderr")  # the workers are running trials
    running.signal(signal.SIGINT)
    assert running.finish().returncode == 130

    def tagged() -> list[str]:
        found = []
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                if f"CADGRASP_TEST_TAG={tag}".encode() in open(f"/proc/{pid}/environ", "rb").read():
                    found.append(pid)
            except OSError:
                continue
        return found

    deadline = time.monotonic() + 20.0
    while tagged() and time.monotonic() < deadline:
        time.sleep(0.5)
    assert tagged() == []


def _pose_document():
    point = {"position": {"x": 0, "y": 0, "z": 0}, "quaternion": {"x": 0, "y": 0, "z": 0, "w": 1}}
    sets = {"tool_0": {"tool_name": "jaws", "tool": {"name": "jaws"}, "points": {f"point_{j}": point for j in range(3)}},
            "tool_1": {"tool_name": "cup", "tool": {"name": "cup"}, "points": {"point_0": point}}}
    pose = {"id": 0, "up": [0, 0, 1], "reachable": {"tool_0": [], "tool_1": ["point_0"]},
            "tool_selection": {"tools": [{"tool": "jaws", "reason": "too heavy"}]}}
    return {"point_sets": sets, "poses": [pose]}


def test_as_it_lies_says_none_of_a_tools_grasps_is_reachable():
    from cadgrasp.cli.simulate import as_it_lies

    document, up, reasons = as_it_lies(_pose_document(), "0", "g.json")
    assert up == (0.0, 0.0, 1.0) and document["point_sets"]["tool_0"]["points"] == {}
    assert reasons == {"jaws": "none of its 3 grasps is reachable from above in pose 0"}
    said = _pose_document()
    said["poses"][0]["tool_selection"]["tools"][0]["reason"] = "none of its 3 holding grasps is reachable (3 tilted)"
    assert as_it_lies(said, "0", "g.json")[2] == {"jaws": "pose 0: none of its 3 holding grasps is reachable "
                                                          "(3 tilted)"}


def _row(tool, **values):
    row = {"part": "box.step", "tool": tool, "family": "suction", "n_ours": 2, "ours_lift_pct": 100.0,
           "ours_perturb_pct": 50.0, "n_random": 0, "random_lift_pct": None, "random_perturb_pct": None,
           "n_noisy": 0, "noisy_lift_pct": None, "noisy_perturb_pct": None, "ours_failures": {},
           "trials_per_s": 9.5}
    return {**row, **values}


def test_what_was_not_run_is_left_out_of_lines_and_tables():
    import io

    from rich.console import Console

    from cadgrasp.cli.simulate import tool_line
    from cadgrasp.sim import report

    assert tool_line(_row("cup")) == "cup: ours 2 lift 100.0% +perturb 50.0% (9.5 trials/s)"
    assert tool_line(_row("jaws", n_ours=0, no_grasps="none reachable")) == "jaws: no grasps (none reachable)"
    with_random = tool_line(_row("cup", n_random=4, random_lift_pct=25.0))
    assert with_random == "cup: ours 2 lift 100.0% +perturb 50.0%, random 4 lift 25.0% (9.5 trials/s)"
    for wide in (False, True):
        buffer = io.StringIO()
        report.print_table([_row("cup")], Console(file=buffer, width=160), wide=wide)
        text = buffer.getvalue()
        assert "random" not in text and "noisy" not in text and "ours lift" in text or wide
        assert "N rand" not in text and "100.0" in text
