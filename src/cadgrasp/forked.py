"""Work in a forked process that dies with the process that forked it and sends back one outcome.

The part's reader (``read_ahead``) and a plan's second planner (``pipeline``) run this way. The
forked process asks the kernel to kill it when its parent ends (a killed or timed-out plan leaves
nothing behind), leaves Ctrl-C to its parent, prints no warnings, and sends its result, or the exception it raised,
pickled through a pipe. A fork is only safe before the forking process has started native thread
pools (OpenCASCADE's mesher, Embree): callers fork before those.
"""
from __future__ import annotations

import ctypes
import os
import pickle
import signal
import warnings
from dataclasses import dataclass

from . import isolate

_PR_SET_PDEATHSIG = 1


class Crashed(Exception):
    """The forked process ended without an outcome. ``status``: its wait status, None when it is
    not this process's child (a sibling cannot see it)."""

    def __init__(self, status: int | None):
        super().__init__("the forked process ended without an outcome"
                         + ("" if status is None else f" (wait status {status})"))
        self.status = status

    @property
    def by_signal(self) -> bool:
        return self.status is None or os.WIFSIGNALED(self.status)


@dataclass
class Forked:
    """A forked process at work: its pid, the read end of its outcome pipe, and whether this process
    forked it (and so reaps it)."""

    pid: int
    read_end: int
    ours: bool = True

    def outcome(self):
        """Wait for the outcome: the value, or the process's exception raised here, or Crashed."""
        chunks = []
        status = None
        try:
            while chunk := os.read(self.read_end, 1 << 20):
                chunks.append(chunk)
        finally:
            os.close(self.read_end)
            if self.ours:
                _, status = os.waitpid(self.pid, 0)
        if not chunks:
            raise Crashed(status)
        kind, value = pickle.loads(b"".join(chunks))
        if kind == "error":
            raise value
        return value

    def stop(self) -> None:
        """Kill the process unheard (and reap it when it is this process's child)."""
        try:
            os.close(self.read_end)
        except OSError:
            pass
        kill(self.pid)


def fork(work) -> Forked:
    """Run ``work()`` in a forked process; ``Forked.outcome`` gives what it returned or raised."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read_end)
        serve(write_end, work)
    os.close(write_end)
    return Forked(pid, read_end)


def serve(write_end: int, work) -> None:
    """The forked process's whole life: die with the parent, run ``work()``, send the pickled
    outcome through ``write_end``, exit (without the interpreter's clean-up, which is the parent's)."""
    try:
        parent = os.getppid()
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        if os.getppid() != parent:  # the parent went before the death signal was asked for
            os._exit(0)
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent takes Ctrl-C; this one dies with it
        isolate.detach()
        # Its streams are the command's: a warning printed here (NumPy's overflow on a file's absurd
        # numbers) would land in the middle of the command's output. What it has to say is its outcome.
        warnings.simplefilter("ignore")
        outcome = ("ok", work())
    except BaseException as error:  # noqa: BLE001 - every outcome goes to the parent
        outcome = ("error", error)
    try:
        data = pickle.dumps(outcome, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as error:  # noqa: BLE001 - an unpicklable result or error
        data = pickle.dumps(("error", RuntimeError(f"{type(error).__name__}: {error}")))
    write_all(write_end, data)
    os._exit(0)


def write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def read_exactly(fd: int, size: int) -> bytes:
    """``size`` bytes from ``fd``, or fewer when it ends first."""
    chunks, left = [], size
    while left:
        chunk = os.read(fd, left)
        if not chunk:
            break
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def kill(pid: int) -> None:
    """Kill a process, and reap it when it is this process's child."""
    try:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError):
        pass
