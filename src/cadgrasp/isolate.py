"""One part's work in a child process: a native crash, a runaway part or a hang ends the child, not us.

OpenCASCADE can die with a segmentation fault on a malformed STEP file (inside ``TransferRoots``),
and no Python ``try`` catches that. ``run_isolated(fn, *args)`` runs ``fn`` in a child process and
returns its (pickled) result; the child reports each stage it enters (``mark``), so a child killed
by a signal is reported by what it was doing: a crash while reading the part is the part's fault
("is a corrupt STEP file (the reader crashed on it)"), anything else is ours. ``time_limit_s``
kills the child when it runs longer, and nothing the child meant to write is written: the caller
writes the result.

The child is forked from the caller when the caller has done no native work yet (the CLI forks
before it loads anything; a fork is a few milliseconds). A process that has already planned in
itself may hold thread pools (OpenMP, OpenCASCADE's mesher) whose locks a forked child inherits
locked, and would hang; from such a process the child comes from a fork server instead, which
never plans.
"""
from __future__ import annotations

import faulthandler
import io
import multiprocessing
import os
import resource
import signal
import sys
import time
import traceback

from .errors import CadGraspError, InputError

#: Stage names ``mark`` takes. A crash in READING is the input file's: OpenCASCADE died on it.
READING = "reading"
CRASH_WHILE_READING = "is a corrupt STEP file (the reader crashed on it)"

#: The child's end of the pipe to its parent, set only inside an isolated child.
_channel = None
#: True once this process has run native work itself (see the module docstring).
_worked_in_process = False
_fork_server = None
#: Seconds an interrupted child gets to clean up before it is killed.
_INTERRUPT_GRACE_S = 2.0


class ChildCrashed(CadGraspError):
    """The child died from a signal outside the reader: a bug of ours or of a native library."""


def inside_child() -> bool:
    return _channel is not None


def note_native_work() -> None:
    """Called where native work starts (loading a part), so later children are not forked from here."""
    global _worked_in_process
    if _channel is None:
        _worked_in_process = True


def worked_in_process() -> bool:
    """True once this process has run native work (a fork from it could hang)."""
    return _worked_in_process


def detach() -> None:
    """In a process forked from an isolated child: talk to no parent (stages, output go nowhere
    but this process's own streams)."""
    global _channel
    _channel = None
    sys.stdout, sys.stderr = sys.__stdout__, sys.__stderr__


def mark(stage: str, subject: str | None = None) -> None:
    """Tell the parent which stage the child is in (no-op outside a child)."""
    if _channel is not None:
        _channel.send(("stage", stage, subject))


def _context():
    global _fork_server
    if "fork" not in multiprocessing.get_all_start_methods():
        return None
    if not _worked_in_process:
        return multiprocessing.get_context("fork")
    if _fork_server is None:
        _fork_server = multiprocessing.get_context("forkserver")
        _fork_server.set_forkserver_preload(["cadgrasp.pipeline", "cadgrasp.cad.handle"])
    return _fork_server


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: kB


class _Forward(io.TextIOBase):
    """The child's stdout or stderr: text goes to the parent, which prints it as its own (so it
    streams, lands where the parent's output goes, and a closed pipe is the parent's to handle)."""

    def __init__(self, name: str, original):
        self.name, self._original = name, original

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        if text:
            _channel.send((self.name, text))
        return len(text)

    def isatty(self) -> bool:  # rich and friends size their output by the real terminal
        return bool(getattr(self._original, "isatty", lambda: False)())

    def fileno(self) -> int:
        return self._original.fileno()


def _child(conn, fn, args, kwargs, environment: dict, cwd: str) -> None:
    global _channel
    _channel = conn
    # A fork server's child has the server's environment and folder; the work needs the caller's.
    if dict(os.environ) != environment:
        os.environ.clear()
        os.environ.update(environment)
    if os.getcwd() != cwd:
        os.chdir(cwd)
    sys.stdout, sys.stderr = _Forward("stdout", sys.stdout), _Forward("stderr", sys.stderr)
    conn.send(("started",))  # the time limit counts from here, not from the fork server's start-up
    # A batch worker ignores Ctrl-C and leaves it to its parts: the part being planned stops here.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    if not os.environ.get("CADGRASP_DEBUG"):
        faulthandler.disable()  # the parent reports a crash in one line; a dump of every thread is noise
    try:
        result = fn(*args, **kwargs)
        message = ("ok", result, _peak_rss_mb())
    except BaseException as error:  # noqa: BLE001 - every outcome goes back to the parent
        # An interrupt reaches the parent too (one process group), which reports it once.
        message = ("error", error, traceback.format_exc())
    try:
        conn.send(message)
    except Exception as error:  # noqa: BLE001 - an unpicklable result or exception
        conn.send(("error", RuntimeError(f"{type(error).__name__}: {error}"), traceback.format_exc()))
    conn.close()
    os._exit(0)


class Outcome:
    """What ``run_isolated`` measured of the child: peak RSS (MB) and wall time (s)."""

    peak_rss_mb: float | None = None
    seconds: float = 0.0


def run_isolated(fn, *args, time_limit_s: float | None = None, subject: str | None = None,
                 outcome: Outcome | None = None, **kwargs):
    """``fn(*args, **kwargs)`` in a child process; its return value, or its exception re-raised here.

    ``subject`` names the part in errors. A child killed by a signal while ``mark``-ed READING raises
    InputError(CRASH_WHILE_READING); elsewhere ChildCrashed. Past ``time_limit_s`` seconds the child
    is killed and InputError says so. Inside a child (or where there is no fork) ``fn`` runs here.
    """
    context = _context()
    if _channel is not None or context is None:
        return fn(*args, **kwargs)
    if time_limit_s is not None and not time_limit_s > 0:
        raise InputError(f"--time-limit must be a positive number of seconds, got {time_limit_s}")
    started = time.perf_counter()
    deadline = None
    parent_end, child_end = context.Pipe(duplex=False)
    process = context.Process(target=_child, args=(child_end, fn, args, kwargs, dict(os.environ), os.getcwd()), daemon=True)
    stage, stage_subject = None, subject
    process.start()
    child_end.close()
    try:
        while True:
            wait = None if deadline is None else max(0.0, deadline - time.perf_counter())
            if not parent_end.poll(wait):
                process.kill()
                process.join()
                raise InputError(f"took longer than --time-limit {time_limit_s:g} s"
                                 + (f" (while {stage})" if stage else "") + "; stopped", subject=subject)
            try:
                message = parent_end.recv()
            except EOFError:  # the child died without a word: killed by a signal
                process.join()
                raise _crash(process.exitcode, stage, stage_subject or subject) from None
            if message[0] == "started":
                deadline = None if time_limit_s is None else time.perf_counter() + time_limit_s
                continue
            if message[0] == "stage":
                stage, stage_subject = message[1], message[2] or subject
                continue
            if message[0] in ("stdout", "stderr"):
                stream = getattr(sys, message[0])
                stream.write(message[1])
                stream.flush()
                continue
            break
    except BaseException as error:
        if isinstance(error, KeyboardInterrupt):
            process.join(_INTERRUPT_GRACE_S)  # the child got the interrupt too: let it remove its temp files
        if process.is_alive():
            process.kill()
        process.join()
        raise
    finally:
        parent_end.close()
    process.join()
    if outcome is not None:
        outcome.seconds = time.perf_counter() - started
        outcome.peak_rss_mb = message[2] if message[0] == "ok" else None
    if message[0] == "ok":
        return message[1]
    error, child_traceback = message[1], message[2]
    if not isinstance(error, CadGraspError):
        error.add_note("in the isolated child:\n" + child_traceback)
    raise error


def _crash(exitcode: int | None, stage: str | None, subject: str | None) -> CadGraspError:
    if exitcode is not None and exitcode < 0:
        try:
            how = signal.Signals(-exitcode).name
        except ValueError:
            how = f"signal {-exitcode}"
    else:
        how = f"exit status {exitcode}"
    if stage == READING:
        return InputError(CRASH_WHILE_READING, subject=subject)
    where = f" while {stage}" if stage else ""
    return ChildCrashed(f"{subject + ': ' if subject else ''}the planner crashed ({how}{where})")
