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

``cadgrasp plan`` asks for its child from the warm planner (``warm``) when there is one: a process
with the planners imported whose fork runs ``_child`` exactly as a forked child does, with the
plan's environment, folder and standard streams, on a pipe the plan passes to it. A plan that
finds none forks its child here and that child leaves the warm planner behind
(``leave_warm_planner``).
"""
from __future__ import annotations

import faulthandler
import io
import multiprocessing
import os
import resource
import select
import signal
import sys
import time
import traceback

from cadgrasp.runtime import forked
from cadgrasp.core.errors import CadGraspError, InputError

#: Stage names ``mark`` takes. A crash in READING is the input file's: OpenCASCADE died on it.
READING = "reading"
CRASH_WHILE_READING = "is a corrupt STEP file (the reader crashed on it)"

#: The child's end of the pipe to its parent, set only inside an isolated child.
_channel = None
#: True once this process has run native work itself (see the module docstring).
_worked_in_process = False
_fork_server = None
#: What a warm planner's fork sends first, before it is sent the plan.
_GREETING = "cadgrasp warm planner"
#: True in a child asked to leave the warm planner behind (``leave_warm_planner``).
_leave_warm = False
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
        _fork_server.set_forkserver_preload(["cadgrasp.planning.pipeline", "cadgrasp.cad.handle"])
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


def _child(conn, fn, args, kwargs, environment: dict, cwd: str, leave_warm: bool = False) -> None:
    global _channel, _leave_warm
    _channel, _leave_warm = conn, leave_warm
    # A fork server's child has the server's environment and folder; the work needs the caller's.
    if dict(os.environ) != environment:
        os.environ.clear()
        os.environ.update(environment)
        time.tzset()  # the local time the grasp file is stamped with is the caller's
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
                 outcome: Outcome | None = None, warm_child: bool = False, **kwargs):
    """``fn(*args, **kwargs)`` in a child process; its return value, or its exception re-raised here.

    ``subject`` names the part in errors. A child killed by a signal while ``mark``-ed READING raises
    InputError(CRASH_WHILE_READING); elsewhere ChildCrashed. Past ``time_limit_s`` seconds the child
    is killed and InputError says so. Inside a child (or where there is no fork) ``fn`` runs here.
    With ``warm_child`` the child is the warm planner's fork when there is one (its fork must
    start within ``warm.GREETING_S``), else a child forked here that leaves one behind.
    """
    context = _context()
    if _channel is not None or context is None:
        return fn(*args, **kwargs)
    if time_limit_s is not None and not time_limit_s > 0:
        raise InputError(f"--time-limit must be a positive number of seconds, got {time_limit_s}")
    started = time.perf_counter()
    deadline = None
    job = (fn, args, kwargs, dict(os.environ), os.getcwd())
    child = (_warm_planners_child(job) if warm_child else None) or _forked_child(context, job, leave_warm=warm_child)
    process, parent_end = child
    awaiting_warm = isinstance(process, _WarmChild)
    stage, stage_subject = None, subject
    try:
        while True:
            wait = None if deadline is None else max(0.0, deadline - time.perf_counter())
            if awaiting_warm and not parent_end.poll(_warm().GREETING_S):
                process.kill()  # the warm planner took the plan but does not start it: plan here
                parent_end.close()
                process, parent_end = _forked_child(context, job, leave_warm=False)
                awaiting_warm = False
                continue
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
                awaiting_warm = False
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
        if isinstance(error, KeyboardInterrupt) and not isinstance(process, _WarmChild):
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


def _forked_child(context, job: tuple, leave_warm: bool) -> tuple:
    """(the child process, the read end of its pipe) for ``job``, forked here."""
    parent_end, child_end = context.Pipe(duplex=False)
    process = context.Process(target=_child, args=(child_end, *job), kwargs={"leave_warm": leave_warm}, daemon=True)
    process.start()
    child_end.close()
    return process, parent_end


def _warm():
    from cadgrasp.runtime import warm

    return warm


def _warm_planners_child(job: tuple) -> tuple | None:
    """(_WarmChild, the read end of its pipe) for ``job``, run by the warm planner's fork; None when
    there is no warm planner or the job cannot travel (unpicklable, a closed standard stream)."""
    import multiprocessing.connection

    from cadgrasp.runtime import read_ahead

    warm = _warm()
    control = warm.connect(warm.PLANNER)
    if control is None:
        return None
    # Files sent to a socket nobody reads stay open in it: only a fork that has answered gets the
    # plan's streams (a caller waiting for their end would otherwise wait for the warm planner).
    if not (warm.answered(control) and forked.receive(control) == _GREETING):
        os.close(control)
        return None
    read_end, write_end = os.pipe()
    reader = read_ahead.warm_connection()  # the warm reader's fork readied here: the child asks it
    try:
        warm.send_with_files(control, job, [write_end, 0, 1, 2] + ([reader] if reader is not None else []))
    except Exception:  # noqa: BLE001 - any reason the job cannot go: the child is forked here
        for fd in (control, read_end):
            os.close(fd)
        return None
    finally:
        os.close(write_end)
    return _WarmChild(control), multiprocessing.connection.Connection(read_end, writable=False)


class _WarmChild:
    """The warm planner's fork that runs our child, seen as a ``multiprocessing.Process``: the warm
    planner ends it when we hang up, and sends its wait status when it ends."""

    def __init__(self, control: int):
        self._control, self.exitcode = control, None

    def is_alive(self) -> bool:
        self._status(0)
        return self.exitcode is None

    def join(self, timeout: float | None = None) -> None:
        self._status(timeout)

    def kill(self) -> None:
        if self._control is not None:
            os.close(self._control)
            self._control = None
            if self.exitcode is None:
                self.exitcode = -signal.SIGKILL

    def _status(self, timeout: float | None) -> None:
        if self._control is None or not select.select([self._control], [], [], timeout)[0]:
            return
        frame = forked.receive(self._control)
        os.close(self._control)
        self._control = None
        self.exitcode = os.waitstatus_to_exitcode(frame[1]) if frame and frame[0] == "exit" else -signal.SIGKILL


def leave_warm_planner() -> None:
    """In a child that ``run_isolated(warm_child=True)`` forked: fork the warm planner from here.
    Called once the planners are imported and before any native work (``pipeline.plan``)."""
    global _leave_warm
    if not _leave_warm:
        return
    _leave_warm = False
    warm = _warm()
    warm.leave_behind(warm.PLANNER, _answer_warm, ready=_forget_the_plan)


def _forget_the_plan() -> None:
    """The warm planner as it starts: no parent to talk to, no reader of its own, and every
    family's planner and the summary's tables imported for the plans to come."""
    global _channel
    from cadgrasp.runtime import read_ahead
    from cadgrasp.families import all_families

    _channel = None
    sys.stdout, sys.stderr = sys.__stdout__, sys.__stderr__
    read_ahead.forget()
    for family in all_families().values():
        family.prepare()
    import rich.table  # noqa: F401


def _answer_warm(connection: int) -> None:
    """A warm planner's fork: take the plan's pipe and standard streams, then be its child."""
    import multiprocessing.connection

    warm = _warm()
    forked.send(connection, _GREETING)
    job, files = warm.receive_with_files(connection)
    warm.obey_stop(job)
    if job is None or len(files) not in (4, 5):
        os._exit(0)
    write_end, *streams = files[:4]
    if len(files) == 5:
        from cadgrasp.runtime import read_ahead

        read_ahead.adopt(files[4])
    for number, fd in enumerate(streams):
        os.dup2(fd, number)
        os.close(fd)
    os.close(connection)
    _child(multiprocessing.connection.Connection(write_end, readable=False), *job)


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
