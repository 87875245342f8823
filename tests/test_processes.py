"""A command leaves no process running when it exits: not in its process group, not anywhere else.

Each command runs in a session of its own with a marker in its environment; once it has exited,
no process may be left in its session or carry the marker (a process that left the session, as a
daemon does, still carries the environment it was started with). The fork servers that
multiprocessing starts end when the command does; the check waits for that, briefly.
"""
from __future__ import annotations

import os
import time
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "mounting_plate.step"
CUPS = ROOT / "src" / "cadgrasp" / "tools" / "catalogue" / "suction_cups.json"
#: Seconds the processes a command started get to end after it (a fork server notices its parent's end).
GONE_WITHIN_S = 10.0

pytestmark = pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="reads /proc (Linux)")


def leftovers(session: int, marker: bytes) -> list[str]:
    """``pid command`` of every process in ``session`` or with ``marker`` in its environment."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            stat = Path("/proc", pid, "stat").read_text()
            environment = Path("/proc", pid, "environ").read_bytes()
            command = Path("/proc", pid, "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:  # gone meanwhile, or another user's
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if fields[0] == "Z":
            continue
        if int(fields[3]) == session or marker in environment.split(b"\0"):
            found.append(f"{pid} {command}")
    return found


def run_alone(cli, *args, cwd: Path) -> None:
    """``cadgrasp ARGS`` in a new session; asserts it succeeded and left nothing running."""
    tag = uuid.uuid4().hex
    running = cli.start(*args, cwd=cwd, env={"CADGRASP_PROCESS_TEST": tag})
    done = running.finish(600)
    assert done.returncode == 0, (args, done.stderr)
    marker = f"CADGRASP_PROCESS_TEST={tag}".encode()
    deadline = time.monotonic() + GONE_WITHIN_S
    while (left := leftovers(running.pid, marker)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert left == [], (args[0], left)


@pytest.mark.slow
def test_no_command_leaves_a_process_behind(cli, tmp_path):
    grasps = tmp_path / "plate_grasps.json"
    run_alone(cli, "plan", EXAMPLE, "-o", grasps, "--tools", CUPS, "--quiet", cwd=tmp_path)
    run_alone(cli, "plan", EXAMPLE, "-o", tmp_path / "all.json", "--quiet", cwd=tmp_path)  # every family: planned beside
    folder = tmp_path / "parts"
    folder.mkdir()
    (folder / "plate.step").symlink_to(EXAMPLE)
    run_alone(cli, "batch", folder, "-o", tmp_path / "batch", "--tools", CUPS, "--jobs", "2", "--quiet", cwd=tmp_path)
    run_alone(cli, "simulate", EXAMPLE, grasps, "-o", tmp_path / "sim", "--random", "0", "--max-grasps", "1",
              "--jobs", "2", "--quiet", cwd=tmp_path)
    run_alone(cli, "render", EXAMPLE, grasps, "-o", tmp_path / "plate.png", "--quiet", cwd=tmp_path)
    run_alone(cli, "view", EXAMPLE, grasps, "-o", tmp_path / "plate.html", "--quiet", cwd=tmp_path)
    run_alone(cli, "export", grasps, "-f", "csv", "-o", tmp_path / "plate.csv", "--quiet", cwd=tmp_path)
    assert (tmp_path / "batch" / "summary.json").exists() and (tmp_path / "plate.html").exists()
