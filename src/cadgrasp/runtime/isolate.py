"""One piece of work in a child process: a native crash, a runaway input or a hang ends the child, not us.

A native library can die with a segmentation fault on malformed input, and no Python ``try``
catches that. ``run_isolated(fn, *args)`` runs ``fn`` in a child process and returns its (pickled)
result, or raises here the exception it raised. The work in the child reports each stage it
enters (``mark``), so a child killed by a signal is reported by what it was doing (``Crashed``
names the stage; what a stage means is the caller's to say). ``time_limit_s`` kills a child that
runs longer (``TimedOut``). Nothing the child meant to write is written: the caller writes the
result. What the child prints goes through the parent, which prints it as its own.

The child is forked from the caller when a fork is safe there (``forked.safe``: one thread; a
fork is a few milliseconds). A process that runs native thread pools (a mesher's, a ray caster's)
may hold their locks, and a child forked from it would inherit them held and could hang; the
child then comes from a fork server, which never runs the work itself and imports the modules
named by ``preload`` once.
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
from dataclasses import dataclass

from cadgrasp.runtime import forked

#: The child's end of the pipe to its parent, set only inside an isolated child.
_channel = None
#: Modules the fork server imports when it starts (``preload``).
_preload: list[str] = []
_fork_server = None
#: True in a process whose children all come from the fork server (``use_fork_server``).
_only_fork_server = False
#: Seconds an interrupted child gets to clean up before it is killed.
_INTERRUPT_GRACE_S = 2.0


class Crashed(Exception):
    """The child died without an outcome (a signal, or an exit of its own). ``stage`` and
    ``subject``: what it last ``mark``-ed (None when nothing); ``exitcode``: negative for a signal."""

    def __init__(self, exitcode: int | None, stage: str | None, subject: str | None):
        super().__init__(f"the child process ended ({describe_exit(exitcode)})"
                         + (f" while {stage}" if stage else ""))
        self.exitcode, self.stage, self.subject = exitcode, stage, subject

    def __reduce__(self):
        return (type(self), (self.exitcode, self.stage, self.subject))


class TimedOut(Exception):
    """The child ran longer than ``limit_s`` seconds and was killed; ``stage``: what it last
    ``mark``-ed (None when nothing)."""

    def __init__(self, limit_s: float, stage: str | None, subject: str | None):
        super().__init__(f"the child process ran longer than {limit_s:g} s" + (f" (while {stage})" if stage else ""))
        self.limit_s, self.stage, self.subject = limit_s, stage, subject

    def __reduce__(self):
        return (type(self), (self.limit_s, self.stage, self.subject))


def describe_exit(exitcode: int | None) -> str:
    """``SIGSEGV`` for a child killed by a signal, ``exit status N`` otherwise."""
    if exitcode is not None and exitcode < 0:
        try:
            return signal.Signals(-exitcode).name
        except ValueError:
            return f"signal {-exitcode}"
    return f"exit status {exitcode}"


def preload(modules: list[str]) -> None:
    """Modules the fork server imports once when it starts (its children then have them); set
    before the first child that needs the fork server."""
    _preload[:] = list(dict.fromkeys(_preload + list(modules)))


def use_fork_server() -> None:
    """From now on this process's children come from the fork server, which starts now (with the
    ``preload`` modules): for a process that is about to run threads of its own (a web server)."""
    global _only_fork_server
    _only_fork_server = True
    if _context() is not None:
        from multiprocessing import forkserver

        forkserver.ensure_running()


def inside_child() -> bool:
    return _channel is not None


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


@dataclass
class Outcome:
    """What ``run_isolated`` measured of the child: peak RSS (MB) and wall time (s)."""

    peak_rss_mb: float | None = None
    seconds: float = 0.0


def run_isolated(fn, *args, time_limit_s: float | None = None, outcome: Outcome | None = None, **kwargs):
    """``fn(*args, **kwargs)`` in a child process; its return value, or its exception raised here
    (with the child's traceback as a note).

    A child that dies without an outcome raises ``Crashed``; past ``time_limit_s`` seconds (counted
    from the child's start) it is killed and ``TimedOut`` is raised. Inside a child (or where
    there is no fork) ``fn`` runs here.
    """
    context = _context()
    if _channel is not None or context is None:
        return fn(*args, **kwargs)
    if time_limit_s is not None and not time_limit_s > 0:
        raise ValueError(f"the time limit must be a positive number of seconds, got {time_limit_s}")
    started = time.perf_counter()
    child = _Child(context, (fn, args, kwargs, dict(os.environ), os.getcwd()))
    try:
        message = child.final_message(time_limit_s)
    except BaseException as error:
        child.stop(grace=isinstance(error, KeyboardInterrupt))
        raise
    finally:
        child.close()
    child.join()
    if outcome is not None:
        outcome.seconds = time.perf_counter() - started
        outcome.peak_rss_mb = message[2] if message[0] == "ok" else None
    return _result(message)


class _Child:
    """A child process at work, and its end of the pipe from it."""

    def __init__(self, context, job: tuple):
        self._pipe, child_end = context.Pipe(duplex=False)
        self._process = context.Process(target=_child, args=(child_end, *job), daemon=True)
        self._process.start()
        child_end.close()
        self.stage = self.subject = None

    def final_message(self, time_limit_s: float | None) -> tuple:
        """Relay what the child says (stages, printed text) until it sends its outcome: ("ok",
        value, peak RSS MB) or ("error", exception, traceback text)."""
        deadline = None
        while True:
            message = self._next(deadline, time_limit_s)
            if message[0] == "started":
                deadline = None if time_limit_s is None else time.perf_counter() + time_limit_s
            elif message[0] == "stage":
                self.stage, self.subject = message[1], message[2]
            elif message[0] in ("stdout", "stderr"):
                stream = getattr(sys, message[0])
                stream.write(message[1])
                stream.flush()
            else:
                return message

    def _next(self, deadline: float | None, time_limit_s: float | None) -> tuple:
        """The child's next message; TimedOut past ``deadline``, Crashed when it died without one."""
        wait = None if deadline is None else max(0.0, deadline - time.perf_counter())
        if not self._pipe.poll(wait):
            self._process.kill()
            self._process.join()
            raise TimedOut(time_limit_s, self.stage, self.subject)
        try:
            return self._pipe.recv()
        except EOFError:  # the child died without a word: killed by a signal
            self._process.join()
            raise Crashed(self._process.exitcode, self.stage, self.subject) from None

    def stop(self, grace: bool) -> None:
        """End the child: with ``grace`` (it got the interrupt too) it may first remove its temp files."""
        if grace:
            self._process.join(_INTERRUPT_GRACE_S)
        if self._process.is_alive():
            self._process.kill()
        self._process.join()

    def close(self) -> None:
        self._pipe.close()

    def join(self) -> None:
        self._process.join()


def _result(message: tuple):
    """The value of an ("ok", ...) message; raises the exception of an ("error", ...) one."""
    if message[0] == "ok":
        return message[1]
    error, child_traceback = message[1], message[2]
    error.add_note("in the isolated child:\n" + child_traceback)
    raise error


def _context():
    """Where children come from: this process (fork) when that is safe, else the fork server;
    None where there is neither."""
    global _fork_server
    if "fork" not in multiprocessing.get_all_start_methods():
        return None
    if forked.safe() and not _only_fork_server:
        return multiprocessing.get_context("fork")
    if _fork_server is None:
        _fork_server = multiprocessing.get_context("forkserver")
        _fork_server.set_forkserver_preload(list(_preload))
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
    """The child's whole life: the caller's environment and folder, streams to the parent, the
    work, its outcome sent, exit."""
    global _channel
    _channel = conn
    _take_callers_place(environment, cwd)
    sys.stdout, sys.stderr = _Forward("stdout", sys.stdout), _Forward("stderr", sys.stderr)
    conn.send(("started",))  # the time limit counts from here, not from the fork server's start-up
    # A batch worker ignores Ctrl-C and leaves it to its parts: the part being worked on stops here.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    if not os.environ.get("CADGRASP_DEBUG"):
        faulthandler.disable()  # the parent reports a crash in one line; a dump of every thread is noise
    try:
        message = ("ok", fn(*args, **kwargs), _peak_rss_mb())
    except BaseException as error:  # noqa: BLE001 - every outcome goes back to the parent
        # An interrupt reaches the parent too (one process group), which reports it once.
        message = ("error", error, traceback.format_exc())
    try:
        conn.send(message)
    except Exception as error:  # noqa: BLE001 - an unpicklable result or exception
        conn.send(("error", RuntimeError(f"{type(error).__name__}: {error}"), traceback.format_exc()))
    conn.close()
    os._exit(0)


def _take_callers_place(environment: dict, cwd: str) -> None:
    """A fork server's child has the server's environment and folder; the work needs the caller's."""
    if dict(os.environ) != environment:
        os.environ.clear()
        os.environ.update(environment)
        time.tzset()  # the local time a result is stamped with is the caller's
    if os.getcwd() != cwd:
        os.chdir(cwd)
