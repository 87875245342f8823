"""The grasp service (``cadgrasp serve``): the same grasp file as ``plan``, bad input answered
with the command's one-line message, crashes and runaway parts contained, many requests at once,
a private socket, and a clean stop on SIGTERM.

Each server is a real ``cadgrasp serve`` process; the tests wait for its ready line, never for a
fixed time."""
from __future__ import annotations

import json
import os
import signal
import stat
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

httpx = pytest.importorskip("httpx")
pytest.importorskip("fastapi")
pytest.importorskip("uvicorn")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "mounting_plate.step"
CUPS = ROOT / "src" / "cadgrasp" / "tools" / "catalogue" / "suction_cups.json"
CRASHES = sorted((ROOT / "tests" / "data" / "crash_corpus").glob("*.step"))[0]
READY_S = 300  # a loaded machine imports slowly
VOLATILE = ("export_time",)


class Server:
    """A ``cadgrasp serve`` process (started by the ``cli`` fixture) and an HTTP client on its socket."""

    def __init__(self, cli, *args, env: dict | None = None):
        self.running = cli.start("serve", *args, env=env)
        self.process = self.running.process
        self.ready = self.running.wait_for(r"^cadgrasp serve: listening on unix:", timeout=READY_S)
        self.socket = self.ready.split("listening on unix:", 1)[1].split(" ", 1)[0]
        self.client = httpx.Client(transport=httpx.HTTPTransport(uds=self.socket), base_url="http://cadgrasp",
                                   timeout=600)

    def plan(self, part: Path = EXAMPLE, name: str | None = None, tools: Path | None = CUPS, **options):
        files = [("part", (name or str(part), part.read_bytes()))]
        if tools is not None:
            files.append(("tool_file", (str(tools), tools.read_bytes())))
        return self.client.post("/plan", files=files, data={"options": json.dumps(options)})

    def terminate(self) -> None:
        """SIGTERM to the server alone (not its group: its plans' children are its to end)."""
        self.process.send_signal(signal.SIGTERM)
        self.terminated = True

    def stop(self) -> int:
        """The server stopped (by SIGTERM, unless it was sent already: a second one while it stops
        ends it at once); its exit code."""
        self.client.close()
        if not getattr(self, "terminated", False):
            self.terminate()
        return self.running.finish(60).returncode


@pytest.fixture(scope="module")
def server(cli, tmp_path_factory):
    folder = tmp_path_factory.mktemp("serve")
    running = Server(cli, "--socket", folder / "cadgrasp.sock", "--jobs", "2", "--queue", "32")
    yield running
    assert running.stop() == 0


def without_volatile(text: str) -> dict:
    document = json.loads(text)
    for key in VOLATILE:
        document.pop(key)
    document["meta"]["run"].pop("timings_s")
    return document


def test_the_socket_is_private_and_the_service_describes_itself(server, cli):
    assert stat.S_IMODE(os.stat(server.socket).st_mode) == 0o700
    health = server.client.get("/health").json()
    assert health["status"] == "ok" and health["workers"] == 2 and health["queue"] == 32
    assert server.client.get("/tools").json() == json.loads(cli.inline("tools", "--json").stdout)
    assert "/plan" in server.client.get("/openapi.json").json()["paths"]


def test_a_plan_is_the_grasp_file_plan_writes_and_the_second_comes_from_the_cache(server, cli, tmp_path):
    local = cli("plan", EXAMPLE, "-o", tmp_path / "local.json", "--tools", CUPS, "--material", "aluminium", "--quiet")
    assert local.returncode == 0, local.stderr
    expected = without_volatile((tmp_path / "local.json").read_text())
    first = server.plan(material="aluminium")
    assert first.status_code == 200, first.text
    assert without_volatile(first.text) == expected
    cached_before = server.client.get("/health").json()["cached_parts"]
    again = server.plan(material="aluminium")
    assert again.status_code == 200 and without_volatile(again.text) == expected
    assert server.client.get("/health").json()["cached_parts"] == cached_before >= 1
    # The text is the file's, byte for byte once the timings and the time stamp are set aside.
    for text in (first.text, (tmp_path / "local.json").read_text()):
        assert text.endswith("}\n") and text.startswith('{\n "schema_version"')


def test_plan_through_the_server_writes_the_same_files(server, cli, tmp_path):
    args = ["plan", EXAMPLE, "--tools", CUPS, "--density", "2.7", "--export", "csv", "--quiet"]
    local = cli(*args, "-o", tmp_path / "local.json")
    served = cli(*args, "-o", tmp_path / "served.json", "--server", f"unix:{server.socket}")
    assert local.returncode == served.returncode == 0, served.stderr
    assert without_volatile((tmp_path / "served.json").read_text()) == \
        without_volatile((tmp_path / "local.json").read_text())
    assert (tmp_path / "served.csv").read_text() == (tmp_path / "local.csv").read_text()


def test_bad_input_is_answered_with_the_commands_one_line_message(server, cli, tmp_path):
    corrupt = tmp_path / "corrupt.step"
    corrupt.write_text("ISO-10303-21;\nHEADER;\nthis is no STEP file\n")
    local = cli("plan", corrupt, "-o", tmp_path / "g.json", "--tools", CUPS)
    assert local.returncode == 2
    answer = server.plan(corrupt)
    assert answer.status_code == 400
    assert "cadgrasp: error: " + answer.json()["detail"] == local.stderr.strip()
    bad_option = server.plan(poses="sideways")
    assert bad_option.status_code == 400 and "--poses" in bad_option.json()["detail"]
    bad_tool = server.client.post("/plan", files=[("part", ("p.step", EXAMPLE.read_bytes()))],
                                  data={"tool": ["No Such Cup"]})
    assert bad_tool.status_code == 400 and "No Such Cup" in bad_tool.json()["detail"]
    served = cli("plan", corrupt, "-o", tmp_path / "g.json", "--tools", CUPS, "--server", f"unix:{server.socket}")
    assert served.returncode == 2 and served.stderr == local.stderr and not (tmp_path / "g.json").exists()


def test_a_reader_crash_is_the_files_and_the_server_keeps_serving(server):
    answer = server.plan(CRASHES, name="crash.step")
    assert answer.status_code == 400
    assert answer.json() == {"detail": "crash.step: is a corrupt STEP file (the reader crashed on it)"}
    assert server.client.get("/health").json()["status"] == "ok"
    assert server.plan().status_code == 200


def test_a_plan_over_its_time_limit_is_stopped_with_504(server):
    answer = server.plan(time_limit=0.05)
    assert answer.status_code == 504
    assert answer.json()["detail"].startswith(f"{EXAMPLE}: took longer than --time-limit 0.05 s")
    assert server.plan().status_code == 200


@pytest.mark.slow
def test_twenty_requests_at_once_are_all_answered(server):
    assert server.plan().status_code == 200  # the part is cached: the test is of the service, not the planner
    with ThreadPoolExecutor(max_workers=20) as pool:
        answers = list(pool.map(lambda _: server.plan(), range(20)))
    assert [a.status_code for a in answers] == [200] * 20
    assert len({json.dumps(without_volatile(a.text)) for a in answers}) == 1


@pytest.mark.slow
def test_sigterm_lets_the_plan_in_flight_finish_and_a_full_queue_answers_503(cli, tmp_path):
    """A server with one worker and no queue, its socket in $XDG_RUNTIME_DIR by default: a second
    request while one runs is refused with 503; SIGTERM then stops the server once the first is
    answered, and it removes its socket."""
    runtime = tmp_path / "run"
    runtime.mkdir(mode=0o700)
    marker = f"CADGRASP_SERVE_TEST={os.getpid()}-{time.monotonic_ns()}"
    server = Server(cli, "--jobs", "1", "--queue", "0",
                    env={"XDG_RUNTIME_DIR": str(runtime), marker.split("=")[0]: marker.split("=")[1]})
    assert server.socket == str(runtime / "cadgrasp.sock")
    in_flight = {}
    thread = threading.Thread(target=lambda: in_flight.update(answer=server.plan(tools=None)))
    thread.start()
    deadline = time.monotonic() + READY_S
    while server.client.get("/health").json()["running"] < 1:
        assert time.monotonic() < deadline and thread.is_alive()
        time.sleep(0.01)
    busy = server.plan()
    assert busy.status_code == 503 and busy.json()["detail"].startswith("busy: 1 plans running")
    server.terminate()
    thread.join(600)
    assert in_flight["answer"].status_code == 200
    assert server.stop() == 0
    assert server.running.wait_for("^cadgrasp serve: stopped", timeout=10).strip() == "cadgrasp serve: stopped by SIGTERM"
    assert not (runtime / "cadgrasp.sock").exists()
    deadline = time.monotonic() + 10  # its fork server notices the end of the service
    while (left := processes_with(marker.encode())) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert left == []


def processes_with(marker: bytes) -> list[str]:
    """Pids of the processes with ``marker`` (NAME=VALUE) in their environment."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            if marker in Path("/proc", pid, "environ").read_bytes().split(b"\0") and \
                    Path("/proc", pid, "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
                found.append(pid)
        except OSError:
            continue
    return found


def test_the_documented_defaults_are_the_commands():
    from cadgrasp.cli import serve

    text = (ROOT / "docs" / "service.md").read_text()
    for option, value in (("--queue N", serve.DEFAULT_QUEUE), ("--time-limit S", serve.DEFAULT_TIME_LIMIT_S),
                          ("--max-upload-mb MB", serve.DEFAULT_MAX_UPLOAD_MB),
                          ("--cache-parts N", serve.DEFAULT_CACHE_PARTS)):
        assert f"| `{option}` | {value:g} |" in text, option
