"""Shared fixtures: analytic parts written to STEP by cadgrasp's own builders, and the real parts."""
from __future__ import annotations

import contextlib
import io
import os
import pty
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from cadgrasp.cad import shapes

SHARED_CAD = Path(__file__).resolve().parents[1].parent / "shared" / "cad"


class Running:
    """A ``cadgrasp`` process started by ``cli.start``: its output is read as it comes, line by line, so a
    test can wait for the line that says the command is where the test wants it (never a fixed sleep)."""

    def __init__(self, process: subprocess.Popen, terminal: int | None = None):
        self.process = process
        self.lines = {"stdout": [], "stderr": []}
        self._changed = threading.Condition()
        self._readers = [threading.Thread(target=self._read, args=("stdout",), daemon=True),
                         threading.Thread(target=self._read_terminal, args=(terminal,), daemon=True)
                         if terminal is not None else threading.Thread(target=self._read, args=("stderr",), daemon=True)]
        for reader in self._readers:
            reader.start()

    @property
    def pid(self) -> int:
        return self.process.pid

    def _read(self, name: str) -> None:
        for line in getattr(self.process, name):
            with self._changed:
                self.lines[name].append(line)
                self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    def _read_terminal(self, fd: int) -> None:
        """stderr from a pseudo-terminal: a progress display redraws with carriage returns, each a line here."""
        pending = ""
        while True:
            try:
                data = os.read(fd, 4096)
            except OSError:  # EIO: the command closed the terminal
                data = b""
            if not data:
                break
            parts = re.split(r"(?<=[\r\n])", pending + data.decode(errors="replace"))
            pending = parts.pop()
            with self._changed:
                self.lines["stderr"].extend(parts)
                self._changed.notify_all()
        os.close(fd)
        with self._changed:
            self.lines["stderr"] += [pending] if pending else []
            self._changed.notify_all()

    def wait_for(self, pattern: str, stream: str = "stdout", timeout: float = 120) -> str:
        """The first line of ``stream`` matching the regular expression ``pattern``, waiting up to
        ``timeout`` s for it; fails with the output so far when the process ends or the time is up."""
        deadline = time.monotonic() + timeout
        seen = 0
        with self._changed:
            while True:
                for line in self.lines[stream][seen:]:
                    if re.search(pattern, line):
                        return line
                seen = len(self.lines[stream])
                left = deadline - time.monotonic()
                ended = self.process.poll() is not None and not any(r.is_alive() for r in self._readers)
                if ended or left <= 0:
                    self.kill()
                    raise AssertionError(f"no line matching {pattern!r} on {stream} "
                                         f"({'the command ended' if ended else f'after {timeout} s'}):\n"
                                         f"stdout: {''.join(self.lines['stdout'])}\n"
                                         f"stderr: {''.join(self.lines['stderr'])}")
                self._changed.wait(min(left, 1.0))

    def signal(self, number: int = signal.SIGINT) -> None:
        """Send ``number`` to the command's whole process group, as a terminal's Ctrl-C does."""
        os.killpg(self.process.pid, number)

    def kill(self) -> None:
        if self.process.poll() is None:
            try:
                os.killpg(self.process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def finish(self, timeout: float = 300) -> subprocess.CompletedProcess:
        """Wait for the command to end (killed after ``timeout`` s); exit code and all its output."""
        try:
            self.process.wait(timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise
        finally:
            for reader in self._readers:
                reader.join(timeout=10)
        return subprocess.CompletedProcess(self.process.args, self.process.returncode,
                                           "".join(self.lines["stdout"]), "".join(self.lines["stderr"]))


class Cli:
    """Runs ``python -m cadgrasp ARGS`` as a user would; arguments may be paths or numbers."""

    def __init__(self):
        self.started: list[Running] = []

    @staticmethod
    def argv(args) -> list[str]:
        return [sys.executable, "-m", "cadgrasp", *map(str, args)]

    @staticmethod
    def environment(env: dict | None) -> dict | None:
        return None if env is None else {**os.environ, **env}

    def __call__(self, *args, timeout: float = 600, env: dict | None = None, cwd=None) -> subprocess.CompletedProcess:
        """A fresh process, run to its end within ``timeout`` s; ``env`` adds to this process's
        environment. Exit code, stdout and stderr as text."""
        return subprocess.run(self.argv(args), capture_output=True, text=True, timeout=timeout,
                              env=self.environment(env), cwd=cwd)

    def start(self, *args, env: dict | None = None, cwd=None, terminal: bool = False) -> Running:
        """The command started in its own session (a signal reaches its process group), not waited for.
        ``terminal``: its stderr is a pseudo-terminal, as when a user runs it (progress bars show there)."""
        master = slave = None
        if terminal:
            master, slave = pty.openpty()
        process = subprocess.Popen(self.argv(args), stdout=subprocess.PIPE, stderr=slave or subprocess.PIPE,
                                   text=True, start_new_session=True, env=self.environment(env), cwd=cwd)
        if slave is not None:
            os.close(slave)
        self.started.append(Running(process, master))
        return self.started[-1]

    @staticmethod
    def inline(*args) -> subprocess.CompletedProcess:
        """The command in this process (``cadgrasp.cli.main.main``), for commands that load no part
        (``tools``, ``export``): no interpreter start-up, the same exit code and output."""
        from cadgrasp.cli.main import main

        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main([str(arg) for arg in args])
            except SystemExit as exit_:  # argparse's own errors and --help
                code = exit_.code if isinstance(exit_.code, int) else 2
        return subprocess.CompletedProcess(["cadgrasp", *map(str, args)], code, out.getvalue(), err.getvalue())


@pytest.fixture(scope="session")
def cli():
    """``cli(*args)`` runs ``python -m cadgrasp`` in a fresh process and returns its exit code, stdout and
    stderr; ``cli.start(*args)`` starts it for a test that signals it (``wait_for`` a line first);
    ``cli.inline(*args)`` runs it in this process. A started command still running at the end is killed."""
    runner = Cli()
    yield runner
    for running in runner.started:
        running.kill()


def run_cli(*args, timeout: float = 600) -> subprocess.CompletedProcess:
    """The ``cli`` fixture's runner, for code that cannot take a fixture."""
    return Cli()(*args, timeout=timeout)


@pytest.fixture(autouse=True, scope="session")
def private_cache(tmp_path_factory):
    """Simulation hulls (V-HACD) go to a temporary cache for the session, never the user's; child
    processes inherit it through the environment."""
    folder = tmp_path_factory.mktemp("cadgrasp-cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("CADGRASP_CACHE", os.fspath(folder))
        yield folder


def real_parts() -> list[Path]:
    """Every STEP file of ../shared/cad (empty if the folder is absent)."""
    if not SHARED_CAD.is_dir():
        return []
    return sorted(p for p in SHARED_CAD.iterdir() if p.suffix.lower() in (".step", ".stp"))


@pytest.fixture
def write_part(tmp_path):
    """write_part(shape, name="part", unit="MM") -> path of a STEP file holding ``shape``."""

    def _write(shape, name: str = "part", unit: str = "MM") -> str:
        return shapes.write_step(shape, os.fspath(tmp_path / f"{name}.step"), unit)

    return _write
