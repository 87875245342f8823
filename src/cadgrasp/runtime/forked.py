"""Work in a forked process that dies with the process that forked it and sends back its outcome.

The forked process asks the kernel to kill it when its parent ends (a killed or timed-out parent
leaves nothing behind), leaves Ctrl-C to its parent, prints no warnings, and sends its result, or
the exception it raised, pickled through a pipe; before that it may send values the parent can use
early (``tell``). A fork is only safe while the forking process runs one thread (``safe``): a
native thread pool (a mesher's, a ray caster's) may hold a lock that the fork would inherit held.
Callers ask ``safe`` and fork before such pools start.
"""
from __future__ import annotations

import ctypes
import os
import pickle
import signal
import sys
import warnings
from dataclasses import dataclass

from cadgrasp.runtime import isolate

_PR_SET_PDEATHSIG = 1
LENGTH_BYTES = 8


def safe() -> bool:
    """True when this process may fork now: Linux, and no thread but this one (the count of
    ``/proc/self/task``; a native pool's threads count too)."""
    if not (sys.platform.startswith("linux") and hasattr(os, "fork")):
        return False
    try:
        return len(os.listdir("/proc/self/task")) == 1
    except OSError:
        return False


def usable_cores() -> int:
    """The CPUs this process may run on (containers, taskset)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


class Crashed(Exception):
    """The forked process ended without an outcome. ``status``: its wait status (None when it
    could not be had)."""

    def __init__(self, status: int | None):
        super().__init__("the forked process ended without an outcome"
                         + ("" if status is None else f" (wait status {status})"))
        self.status = status

    @property
    def by_signal(self) -> bool:
        return self.status is None or os.WIFSIGNALED(self.status)


@dataclass
class Forked:
    """A forked process at work: its pid and the read end of its outcome pipe."""

    pid: int
    read_end: int

    def __post_init__(self):
        self._final = None  # the outcome's frame, when ``told`` met it

    def told(self):
        """Wait for the next value the process ``tell``-s; None when it sent its outcome instead
        (``outcome`` then returns it)."""
        if self._final is None:
            frame = self._frame()
            if frame is not None and frame[0] == "told":
                return frame[1]
            self._final = frame if frame is not None else ("crashed", None)
        return None

    def outcome(self):
        """Wait for the outcome (values still ``tell``-ed are skipped): the value, or the process's
        exception raised here, or Crashed."""
        frame = self._final
        while frame is None:
            frame = self._frame() or ("crashed", None)
            if frame[0] == "told":
                frame = None
        self._final = frame
        status = None
        try:
            os.close(self.read_end)
        except OSError:
            pass
        try:
            _, status = os.waitpid(self.pid, 0)
        except ChildProcessError:
            pass
        kind, value = frame
        if kind == "crashed":
            raise Crashed(status)
        if kind == "error":
            raise value
        return value

    def _frame(self):
        """The next (kind, value) the process sent, or None when its pipe ended first."""
        return receive(self.read_end)

    def stop(self) -> None:
        """Kill the process unheard and reap it."""
        try:
            os.close(self.read_end)
        except OSError:
            pass
        kill(self.pid)


def fork(work, tells: bool = False, ends: tuple = ()) -> Forked:
    """Run ``work()`` in a forked process; ``Forked.outcome`` gives what it returned or raised.
    With ``tells``, ``work(tell)`` is run instead: ``tell(value)`` sends a value ahead (``Forked.told``).
    ``ends``: (the read end, the write end) of a pipe this process writes requests into: the forked
    process keeps only the read end (so it sees the pipe end when this process closes it), this
    process only the write end."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read_end)
        if ends:
            os.close(ends[1])
        serve(write_end, work, tells)
    if ends:
        os.close(ends[0])
    os.close(write_end)
    return Forked(pid, read_end)


def serve(write_end: int, work, tells: bool = False) -> None:
    """The forked process's whole life: die with the parent, run ``work()`` (``work(tell)`` with
    ``tells``), send the pickled outcome through ``write_end``, exit (without the interpreter's
    clean-up, which is the parent's)."""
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
        outcome = ("ok", work(lambda value: send(write_end, ("told", value))) if tells else work())
    except BaseException as error:  # noqa: BLE001 - every outcome goes to the parent
        outcome = ("error", error)
    try:
        send(write_end, outcome)
    except Exception as error:  # noqa: BLE001 - an unpicklable result or error
        send(write_end, ("error", RuntimeError(f"{type(error).__name__}: {error}")))
    os._exit(0)


def send(fd: int, value) -> None:
    """Write ``value`` to a pipe, pickled and framed (``receive`` reads it)."""
    write_all(fd, framed(value))


def framed(value) -> bytes:
    """``value`` pickled, after its length (``LENGTH_BYTES``, little-endian)."""
    data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    return len(data).to_bytes(LENGTH_BYTES, "little") + data


def receive(fd: int):
    """The next value ``send`` wrote to the pipe, or None when the pipe ended first."""
    header = read_exactly(fd, LENGTH_BYTES)
    size = int.from_bytes(header, "little") if len(header) == LENGTH_BYTES else 0
    data = read_exactly(fd, size) if size else b""
    if not size or len(data) < size:
        return None
    return pickle.loads(data)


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
