"""The warm reader (warm_reader): a plan leaves one behind, later plans read through it and write the
same grasp file, it serves only its own code and user, ends a reader whose plan hung up, and ends
when idle or asked."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
SRC = TESTS.parent / "src"
EXAMPLE = TESTS.parent / "examples" / "mounting_plate.step"
CRASHES = sorted((TESTS / "data" / "crash_corpus").glob("*.step"))[0]
HANGS = TESTS / "data" / "reader_hang" / "mounting_plate_numbers_11000.step"

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2,
                                reason="the warm reader runs on Linux with two cores")


def warm_readers(env: dict) -> list[int]:
    """Pids of the warm readers started with ``env``'s cache folder (each test has its own)."""
    mark = f"CADGRASP_CACHE={env['CADGRASP_CACHE']}".encode()
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if Path("/proc", pid, "comm").read_bytes().strip() != b"cadgrasp-reader":
                continue
            if mark in Path("/proc", pid, "environ").read_bytes().split(b"\0"):
                found.append(int(pid))
        except OSError:
            continue
    return found


def children(pid: int) -> list[int]:
    try:
        return [int(p) for p in Path("/proc", str(pid), "task", str(pid), "children").read_text().split()]
    except OSError:
        return []


def wait_until(condition, timeout_s: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


@pytest.fixture
def warm(tmp_path):
    """An environment whose plans leave a warm reader of their own; it is ended afterwards."""
    env = {**os.environ, "PYTHONPATH": str(SRC), "CADGRASP_WARM_READER_S": "120",
           "CADGRASP_CACHE": str(tmp_path / "cache")}
    yield env
    for pid in warm_readers(env):
        os.kill(pid, signal.SIGKILL)


def plan(env: dict, part, output, *args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cadgrasp", "plan", str(part), "-o", str(output), "--quiet", *args],
                          capture_output=True, text=True, timeout=600, env=env, cwd=cwd)


def fresh(script: str, env: dict) -> dict:
    result = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], capture_output=True, text=True,
                            timeout=600, env=env)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def stable(path: Path) -> dict:
    document = json.loads(path.read_text())
    document.pop("export_time")
    document["meta"]["run"].pop("timings_s")
    return document


def test_a_plan_leaves_a_warm_reader_and_the_next_reads_through_it_to_the_same_file(warm, tmp_path):
    first = plan(warm, EXAMPLE, tmp_path / "first.json")
    assert first.returncode == 0, first.stderr
    assert wait_until(lambda: len(warm_readers(warm)) == 1)
    (server,) = warm_readers(warm)
    assert os.getsid(server) == server  # a session of its own: the plan's Ctrl-C is not its
    assert sorted(os.listdir(f"/proc/{server}/fd")) == ["0", "1", "2", "3", "4", "5"]  # null x 3, socket, wake pipe
    verdict = fresh(f"""
        import json, numpy as np
        from cadgrasp import read_ahead
        started = read_ahead.start_early()
        warm = read_ahead._early[3]
        read_ahead.start({str(EXAMPLE)!r}, None, density=2.7)
        from cadgrasp.part import load_part
        from cadgrasp.sampling import sample_surface
        ahead = load_part({str(EXAMPLE)!r}, density=2.7)
        a = sample_surface(ahead)
        here = load_part({str(EXAMPLE)!r}, density=2.7)
        b = sample_surface(here)
        same = (np.array_equal(ahead.mesh.vertices, here.mesh.vertices) and ahead.mass == here.mass
                and all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("points", "normals", "face", "planar")))
        print(json.dumps(dict(started=started, warm=warm, same=bool(same), n=len(a))))
    """, warm)
    assert verdict["started"] and verdict["warm"] and verdict["same"] and verdict["n"] > 100
    second = plan(warm, EXAMPLE, tmp_path / "second.json")
    assert second.returncode == 0, second.stderr
    cold = plan({**warm, "CADGRASP_WARM_READER_S": "0"}, EXAMPLE, tmp_path / "cold.json")
    assert stable(tmp_path / "second.json") == stable(tmp_path / "first.json") == stable(tmp_path / "cold.json")
    assert warm_readers(warm) == [server]  # one warm reader serves them all


def test_a_relative_path_is_read_from_the_plans_folder_and_errors_read_as_without_it(warm, tmp_path):
    assert plan(warm, EXAMPLE, tmp_path / "g.json").returncode == 0
    assert wait_until(lambda: len(warm_readers(warm)) == 1)
    relative = plan(warm, EXAMPLE.name, tmp_path / "relative.json", cwd=EXAMPLE.parent)
    assert relative.returncode == 0, relative.stderr
    cold = plan({**warm, "CADGRASP_WARM_READER_S": "0"}, EXAMPLE.name, tmp_path / "cold.json", cwd=EXAMPLE.parent)
    assert cold.returncode == 0, cold.stderr
    assert stable(tmp_path / "relative.json") == stable(tmp_path / "cold.json")
    crash = plan(warm, CRASHES, tmp_path / "crash.json")
    assert crash.returncode == 2
    assert crash.stderr.strip() == f"cadgrasp: error: {CRASHES}: is a corrupt STEP file (the reader crashed on it)"
    missing = plan(warm, "no_such_part.step", tmp_path / "missing.json", cwd=tmp_path)
    cold = plan({**warm, "CADGRASP_WARM_READER_S": "0"}, "no_such_part.step", tmp_path / "missing.json", cwd=tmp_path)
    assert missing.returncode == cold.returncode == 2 and missing.stderr == cold.stderr
    assert not (tmp_path / "crash.json").exists() and not (tmp_path / "missing.json").exists()
    assert len(warm_readers(warm)) == 1  # the crash was its fork's, not its own


def test_a_plan_stopped_by_its_time_limit_leaves_the_warm_reader_reading_nothing(warm, tmp_path):
    assert plan(warm, EXAMPLE, tmp_path / "g.json").returncode == 0
    assert wait_until(lambda: len(warm_readers(warm)) == 1)
    (server,) = warm_readers(warm)
    stopped = plan(warm, HANGS, tmp_path / "h.json", "--time-limit", "5")
    assert stopped.returncode == 2 and "took longer than --time-limit 5 s" in stopped.stderr
    assert wait_until(lambda: children(server) == [], timeout_s=5)
    assert warm_readers(warm) == [server]


def test_it_ends_when_idle_or_asked_and_none_is_left_when_turned_off(warm, tmp_path):
    off = {**warm, "CADGRASP_WARM_READER_S": "0"}
    assert plan(off, EXAMPLE, tmp_path / "g.json").returncode == 0
    time.sleep(0.5)
    assert warm_readers(off) == []
    brief = {**warm, "CADGRASP_WARM_READER_S": "1.5"}
    assert plan(brief, EXAMPLE, tmp_path / "g.json").returncode == 0
    assert wait_until(lambda: len(warm_readers(brief)) == 1, timeout_s=5)
    assert wait_until(lambda: warm_readers(brief) == [], timeout_s=10)
    assert plan(warm, EXAMPLE, tmp_path / "g.json").returncode == 0
    assert wait_until(lambda: len(warm_readers(warm)) == 1)
    assert fresh("""
        import json
        from cadgrasp import warm_reader
        print(json.dumps(dict(stopped=warm_reader.stop(), again=warm_reader.stop())))
    """, warm) == {"stopped": True, "again": False}
    assert warm_readers(warm) == []


def test_a_reader_of_other_code_or_settings_is_not_used(warm, tmp_path):
    """Every file of the package and every CADGRASP_ setting makes the warm reader's name."""
    verdict = fresh(f"""
        import json, os, pathlib
        from cadgrasp import warm_reader
        before = warm_reader.address()
        os.environ["CADGRASP_DEBUG"] = "1"
        debug = warm_reader.address()
        del os.environ["CADGRASP_DEBUG"]
        os.environ["CADGRASP_WARM_READER_S"] = "30"
        idle = warm_reader.address()
        module = pathlib.Path(warm_reader.__file__).parent / "physics.py"
        stat = module.stat()
        os.utime(module, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1))
        touched = warm_reader.address()
        os.utime(module, ns=(stat.st_atime_ns, stat.st_mtime_ns))
        print(json.dumps(dict(debug=debug != before, idle=idle == before, touched=touched != before,
                              back=warm_reader.address() == before, abstract=before.startswith(b"\\0"))))
    """, warm)
    assert verdict == {"debug": True, "idle": True, "touched": True, "back": True, "abstract": True}


def test_a_warm_reader_that_does_not_greet_is_passed_over(warm, tmp_path):
    """A warm reader that is stopped (SIGSTOP) accepts connections but forks nobody: the plan reads
    the part itself after GREETING_S and writes the same file."""
    assert plan(warm, EXAMPLE, tmp_path / "g.json").returncode == 0
    assert wait_until(lambda: len(warm_readers(warm)) == 1)
    (server,) = warm_readers(warm)
    os.kill(server, signal.SIGSTOP)
    try:
        started = time.monotonic()
        again = plan(warm, EXAMPLE, tmp_path / "again.json")
        took = time.monotonic() - started
    finally:
        os.kill(server, signal.SIGCONT)
    assert again.returncode == 0, again.stderr
    assert stable(tmp_path / "again.json") == stable(tmp_path / "g.json")
    assert took >= 2.0  # it waited for the greeting (GREETING_S) before reading itself
