"""The warm reader and planner (``warm``): a plan leaves them behind, later plans read and plan
through their forks and print and write what a plan without them does; they serve only their own
code and settings, end a fork whose plan hung up, and end when idle or asked."""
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


def warm_processes(env: dict, name: str = "cadgrasp-reader") -> list[int]:
    """Pids of the warm processes called ``name`` started with ``env``'s cache folder (each test
    has its own)."""
    mark = f"CADGRASP_CACHE={env['CADGRASP_CACHE']}".encode()
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if Path("/proc", pid, "comm").read_bytes().strip() != name.encode():
                continue
            if mark in Path("/proc", pid, "environ").read_bytes().split(b"\0"):
                found.append(int(pid))
        except OSError:
            continue
    return found


def warm_readers(env: dict) -> list[int]:
    return warm_processes(env, "cadgrasp-reader")


def warm_planners(env: dict) -> list[int]:
    return warm_processes(env, "cadgrasp-plan")


def children_cpu_ticks(pid: int) -> int:
    """CPU (clock ticks, user + system) of the reaped children of ``pid``."""
    fields = Path("/proc", str(pid), "stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[13]) + int(fields[14])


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
    env = {**os.environ, "PYTHONPATH": str(SRC), "CADGRASP_WARM_S": "120",
           "CADGRASP_CACHE": str(tmp_path / "cache")}
    yield env
    for pid in warm_readers(env) + warm_planners(env):
        os.kill(pid, signal.SIGKILL)


def both_warm(env: dict) -> tuple[int, int]:
    """(warm reader, warm planner) pids, once the first plan has left both."""
    assert wait_until(lambda: len(warm_readers(env)) == 1 and len(warm_planners(env)) == 1)
    return warm_readers(env)[0], warm_planners(env)[0]


def summary(result: subprocess.CompletedProcess) -> list[str]:
    """What a plan printed, up to the line that names the file and its timings."""
    lines = result.stdout.splitlines()
    return lines[:max(i for i, line in enumerate(lines) if line.startswith("wrote "))]


def plan(env: dict, part, output, *args, cwd=None, quiet: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cadgrasp", "plan", str(part), "-o", str(output),
                           *(["--quiet"] if quiet else []), *args],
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


def test_a_plan_leaves_warm_processes_and_the_next_plans_through_them_to_the_same_output(warm, tmp_path):
    first = plan(warm, EXAMPLE, tmp_path / "first.json", quiet=False)
    assert first.returncode == 0, first.stderr
    server, planner = both_warm(warm)
    for pid in (server, planner):
        assert os.getsid(pid) == pid  # a session of its own: the plan's Ctrl-C is not its
        assert sorted(os.listdir(f"/proc/{pid}/fd")) == ["0", "1", "2", "3", "4", "5"]  # null x 3, socket, wake pipe
    verdict = fresh(f"""
        import json, numpy as np
        from cadgrasp.runtime import read_ahead
        started = read_ahead.start_early()
        warm = read_ahead._early[3]
        read_ahead.start({str(EXAMPLE)!r}, None, density=2.7)
        from cadgrasp.part.model import load_part
        from cadgrasp.part.sampling import sample_surface
        ahead = load_part({str(EXAMPLE)!r}, density=2.7)
        a = sample_surface(ahead)
        here = load_part({str(EXAMPLE)!r}, density=2.7)
        b = sample_surface(here)
        same = (np.array_equal(ahead.mesh.vertices, here.mesh.vertices) and ahead.mass == here.mass
                and all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("points", "normals", "face", "planar")))
        print(json.dumps(dict(started=started, warm=warm, same=bool(same), n=len(a))))
    """, warm)
    assert verdict["started"] and verdict["warm"] and verdict["same"] and verdict["n"] > 100
    read_before, planned_before = children_cpu_ticks(server), children_cpu_ticks(planner)
    second = plan(warm, EXAMPLE, tmp_path / "second.json", quiet=False)
    assert second.returncode == 0, second.stderr
    assert wait_until(lambda: children_cpu_ticks(server) > read_before and children_cpu_ticks(planner) > planned_before)
    cold = plan({**warm, "CADGRASP_WARM_S": "0"}, EXAMPLE, tmp_path / "cold.json", quiet=False)
    assert stable(tmp_path / "second.json") == stable(tmp_path / "first.json") == stable(tmp_path / "cold.json")
    printed = [summary(r) for r in (first, second, cold)]
    assert printed[1] == [line.replace("cold.json", "second.json") for line in printed[2]]
    assert len(printed[2]) > 5 and second.stderr == cold.stderr == ""
    assert warm_readers(warm) == [server] and warm_planners(warm) == [planner]  # one of each serves them all


def test_a_relative_path_is_read_from_the_plans_folder_and_errors_read_as_without_it(warm, tmp_path):
    assert plan(warm, EXAMPLE, tmp_path / "g.json").returncode == 0
    assert wait_until(lambda: len(warm_readers(warm)) == 1)
    relative = plan(warm, EXAMPLE.name, tmp_path / "relative.json", cwd=EXAMPLE.parent)
    assert relative.returncode == 0, relative.stderr
    cold = plan({**warm, "CADGRASP_WARM_S": "0"}, EXAMPLE.name, tmp_path / "cold.json", cwd=EXAMPLE.parent)
    assert cold.returncode == 0, cold.stderr
    assert stable(tmp_path / "relative.json") == stable(tmp_path / "cold.json")
    crash = plan(warm, CRASHES, tmp_path / "crash.json")
    assert crash.returncode == 2
    assert crash.stderr.strip() == f"cadgrasp: error: {CRASHES}: is a corrupt STEP file (the reader crashed on it)"
    missing = plan(warm, "no_such_part.step", tmp_path / "missing.json", cwd=tmp_path)
    cold = plan({**warm, "CADGRASP_WARM_S": "0"}, "no_such_part.step", tmp_path / "missing.json", cwd=tmp_path)
    assert missing.returncode == cold.returncode == 2 and missing.stderr == cold.stderr
    assert not (tmp_path / "crash.json").exists() and not (tmp_path / "missing.json").exists()
    assert len(warm_readers(warm)) == 1  # the crash was its fork's, not its own


def test_a_plan_stopped_by_its_time_limit_or_ctrl_c_leaves_the_warm_processes_idle(warm, tmp_path):
    assert plan(warm, EXAMPLE, tmp_path / "g.json").returncode == 0
    server, planner = both_warm(warm)
    stopped = plan(warm, HANGS, tmp_path / "h.json", "--time-limit", "5")
    assert stopped.returncode == 2 and "took longer than --time-limit 5 s" in stopped.stderr
    assert wait_until(lambda: children(server) == [] and children(planner) == [], timeout_s=5)
    interrupted = subprocess.Popen([sys.executable, "-m", "cadgrasp", "plan", str(HANGS), "-o", str(tmp_path / "i.json")],
                                   env=warm, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert wait_until(lambda: children(planner) != [], timeout_s=30)
    time.sleep(0.5)
    interrupted.send_signal(signal.SIGINT)
    _, stderr = interrupted.communicate(timeout=30)
    assert interrupted.returncode == 130 and stderr.strip() == "cadgrasp: interrupted"
    assert wait_until(lambda: children(server) == [] and children(planner) == [], timeout_s=5)
    assert warm_readers(warm) == [server] and warm_planners(warm) == [planner]
    assert sorted(os.listdir(tmp_path)) == ["g.json"]


def test_it_ends_when_idle_or_asked_and_none_is_left_when_turned_off(warm, tmp_path):
    off = {**warm, "CADGRASP_WARM_S": "0"}
    assert plan(off, EXAMPLE, tmp_path / "g.json").returncode == 0
    time.sleep(0.5)
    assert warm_readers(off) == [] and warm_planners(off) == []
    brief = {**warm, "CADGRASP_WARM_S": "1.5"}
    assert plan(brief, EXAMPLE, tmp_path / "g.json").returncode == 0
    both_warm(brief)
    assert wait_until(lambda: warm_readers(brief) == [] and warm_planners(brief) == [], timeout_s=10)
    assert plan(warm, EXAMPLE, tmp_path / "g.json").returncode == 0
    both_warm(warm)
    assert fresh("""
        import json
        from cadgrasp.runtime import warm
        print(json.dumps(dict(stopped=warm.stop(), again=warm.stop())))
    """, warm) == {"stopped": ["reader", "planner"], "again": []}
    assert warm_readers(warm) == [] and warm_planners(warm) == []


def test_a_reader_of_other_code_or_settings_is_not_used(warm, tmp_path):
    """Every file of the package and every CADGRASP_ setting makes the warm reader's name."""
    verdict = fresh(f"""
        import json, os, pathlib
        from cadgrasp.runtime import warm
        before = warm.address(warm.READER)
        os.environ["CADGRASP_DEBUG"] = "1"
        debug = warm.address(warm.READER)
        del os.environ["CADGRASP_DEBUG"]
        os.environ["CADGRASP_WARM_S"] = "30"
        idle = warm.address(warm.READER)
        module = pathlib.Path(warm.__file__).parents[1] / "core" / "physics.py"
        stat = module.stat()
        os.utime(module, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1))
        touched = warm.address(warm.READER)
        os.utime(module, ns=(stat.st_atime_ns, stat.st_mtime_ns))
        import sys, tempfile
        packages = pathlib.Path(tempfile.mkdtemp()) / "site-packages"
        packages.mkdir()
        sys.path.append(str(packages))
        with_folder = warm.address(warm.READER)
        os.utime(packages, ns=(1, 10 ** 18))  # what installing a package into it does
        installed = warm.address(warm.READER)
        sys.path.remove(str(packages))
        sys.path[0] = os.getcwd()  # as ``python -m`` runs: the folder it runs from comes first
        here = warm.address(warm.READER)
        os.chdir(tempfile.mkdtemp())
        sys.path[0] = os.getcwd()
        elsewhere = warm.address(warm.READER)
        print(json.dumps(dict(debug=debug != before, idle=idle == before, touched=touched != before,
                              back=warm.address(warm.READER) == before, abstract=before.startswith(b"\\0"),
                              kinds=warm.address(warm.PLANNER) != before, folder=with_folder != before,
                              installed=installed != with_folder, cwd=here == elsewhere)))
    """, warm)
    assert verdict == {"debug": True, "idle": True, "touched": True, "back": True, "abstract": True, "kinds": True,
                       "folder": True, "installed": True, "cwd": True}


@pytest.mark.parametrize("stalled", ["cadgrasp-reader", "cadgrasp-plan"])
def test_a_warm_process_that_does_not_answer_is_passed_over(warm, tmp_path, stalled):
    """A warm process that is stopped (SIGSTOP) accepts connections but forks nobody: the plan does
    that work itself after GREETING_S and writes the same file."""
    assert plan(warm, EXAMPLE, tmp_path / "g.json").returncode == 0
    both_warm(warm)
    (pid,) = warm_processes(warm, stalled)
    os.kill(pid, signal.SIGSTOP)
    try:
        started = time.monotonic()
        again = plan(warm, EXAMPLE, tmp_path / "again.json")
        took = time.monotonic() - started
    finally:
        os.kill(pid, signal.SIGCONT)
    assert again.returncode == 0, again.stderr
    assert stable(tmp_path / "again.json") == stable(tmp_path / "g.json")
    assert took >= 2.0  # it waited for the answer (GREETING_S) before doing the work itself


def test_a_crash_of_the_warm_planners_fork_is_reported_in_one_line(warm, tmp_path):
    """The warm planner sends its fork's wait status: a fork killed by a signal is a crash, told
    in one line, and the warm processes carry on."""
    assert plan(warm, EXAMPLE, tmp_path / "g.json").returncode == 0
    server, planner = both_warm(warm)
    crashing = subprocess.Popen([sys.executable, "-m", "cadgrasp", "plan", str(HANGS), "-o", str(tmp_path / "c.json")],
                                env=warm, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert wait_until(lambda: children(planner) != [], timeout_s=30)
    time.sleep(0.5)
    os.kill(children(planner)[0], signal.SIGSEGV)
    _, stderr = crashing.communicate(timeout=30)
    assert crashing.returncode == 2
    assert stderr.strip() == f"cadgrasp: error: {HANGS}: is a corrupt STEP file (the reader crashed on it)"
    assert wait_until(lambda: children(server) == [], timeout_s=5)
    assert warm_readers(warm) == [server] and warm_planners(warm) == [planner]
    assert plan(warm, EXAMPLE, tmp_path / "after.json").returncode == 0


def on_a_terminal(env: dict, part, output, columns: int = 100) -> str:
    """What ``plan`` prints to a terminal ``columns`` wide (a pseudo-terminal), colours and all."""
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, columns, 0, 0))
    process = subprocess.Popen([sys.executable, "-m", "cadgrasp", "plan", str(part), "-o", str(output)],
                               env={k: v for k, v in env.items() if k != "COLUMNS"}, stdin=slave, stdout=slave,
                               stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        try:
            chunk = os.read(master, 1 << 16)
        except OSError:  # the terminal's last writer has gone
            break
        if not chunk:
            break
        chunks.append(chunk)
    os.close(master)
    assert process.wait(timeout=60) == 0
    text = b"".join(chunks).decode()
    return text[:text.rindex("wrote ")]


def test_a_plan_through_the_warm_planner_prints_to_its_terminal_as_one_without(warm, tmp_path):
    cold = on_a_terminal({**warm, "CADGRASP_WARM_S": "0"}, EXAMPLE, tmp_path / "g.json")
    assert "\x1b[" in cold and "━" in cold  # rich saw a terminal: colours and box lines
    on_a_terminal(warm, EXAMPLE, tmp_path / "g.json")
    both_warm(warm)
    assert on_a_terminal(warm, EXAMPLE, tmp_path / "g.json") == cold
    assert on_a_terminal(warm, EXAMPLE, tmp_path / "g.json", columns=60) != cold  # the terminal's width counts


def test_a_plan_through_the_warm_planner_stamps_its_file_in_its_own_time_zone(warm, tmp_path):
    """The fork takes the plan's environment, time zone included (TZ is no CADGRASP_ setting, so
    both plans below go through the same warm planner)."""
    assert plan({**warm, "TZ": "UTC0"}, EXAMPLE, tmp_path / "g.json").returncode == 0
    both_warm(warm)
    stamps = {}
    for zone in ("UTC0", "JST-9"):
        assert plan({**warm, "TZ": zone}, EXAMPLE, tmp_path / f"{zone}.json").returncode == 0
        stamps[zone] = time.mktime(time.strptime(json.loads((tmp_path / f"{zone}.json").read_text())["export_time"]))
    assert len(warm_planners(warm)) == 1
    assert abs(stamps["JST-9"] - stamps["UTC0"] - 9 * 3600) < 120
