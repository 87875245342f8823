"""Read the part in a second process while this one imports the planners.

Before a ``plan`` process does any work it imports OpenCASCADE (about 0.7 s of CPU) and then the
mesh, ray-casting and planning libraries (about as much again), one after the other, and then reads,
tessellates and samples the part on one core. ``start`` forks a reader that imports only
OpenCASCADE and numpy, reads the file (``part.read_part``) and samples its surface, while this
process goes on importing; ``part.load_part`` then ``claim``-s the reader's result instead of
reading the file itself. The reader computes exactly what ``load_part`` and ``sample_surface``
would here, so the grasps do not depend on whether it ran.

It starts only where it pays and is safe: on Linux (the reader asks the kernel to kill it when
this process ends, so a killed or timed-out plan leaves no reader behind), with two usable cores,
in a process that has imported neither OpenCASCADE nor the mesh library yet (a warm process, such as a
batch worker, reads faster itself) and has done no native work (``isolate``: a fork then is safe).
"""
from __future__ import annotations

import ctypes
import os
import pickle
import signal
import sys

from . import isolate
from .errors import InputError

_PR_SET_PDEATHSIG = 1
#: The reader that ``start`` forked: (the arguments it reads with, its pid, the pipe's read end).
_pending: tuple | None = None


def pays() -> bool:
    """True when reading ahead would start here (see the module docstring)."""
    return (sys.platform.startswith("linux") and hasattr(os, "fork") and len(os.sched_getaffinity(0)) >= 2
            and "OCP" not in sys.modules and "trimesh" not in sys.modules and not isolate.worked_in_process())


def start(path, spacing: float | None = None, **load_arguments) -> bool:
    """Fork a reader of ``path`` (``load_part``'s arguments; ``spacing`` mm for the samples, None =
    the default) when it pays; True when one started."""
    global _pending
    if _pending is not None or not pays():
        return False
    from .part import load_arguments as with_defaults

    arguments = (os.fspath(path), with_defaults(**load_arguments))
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the reader
        os.close(read_end)
        _serve(write_end, arguments, spacing)
    os.close(write_end)
    _pending = (arguments, pid, read_end)
    return True


def _serve(write_end: int, arguments: tuple, spacing: float | None) -> None:
    """The reader's whole life: read, sample, send the pickled outcome, exit."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # the planner takes Ctrl-C; we die with it
        isolate.detach()
        outcome = ("ok", _read(*arguments, spacing))
    except BaseException as error:  # noqa: BLE001 - every outcome goes to the planner
        outcome = ("error", error)
    try:
        data = pickle.dumps(outcome, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as error:  # noqa: BLE001 - an unpicklable error
        data = pickle.dumps(("error", RuntimeError(f"{type(error).__name__}: {error}")))
    view = memoryview(data)
    while view:
        view = view[os.write(write_end, view):]
    os._exit(0)


def _read(path: str, arguments: dict, spacing: float | None):
    from .part import read_part
    from .sampling import sample_surface

    reading = read_part(path, **arguments)
    samples = {}
    try:
        made = sample_surface(reading, spacing)
        samples[made.spacing] = made
    except Exception:  # noqa: BLE001 - the planner samples again and meets the same error there
        pass
    reading.brep = None  # OpenCASCADE objects do not travel; the samples hold all that needs them
    return reading, samples


def reading(path) -> bool:
    """True while a reader started by ``start`` reads ``path`` (its result not yet claimed)."""
    return _pending is not None and _pending[0][0] == os.fspath(path)


def claim(path: str, arguments: dict):
    """The reader's (PartReading, samples by spacing) for ``load_part(path, **arguments)``
    (``arguments`` as ``part.load_arguments`` fills them), or None
    when no reader reads that; re-raises what the reader raised. A reader of anything else is stopped."""
    global _pending
    if _pending is None:
        return None
    (read_path, read_arguments), pid, read_end = _pending
    _pending = None
    if (read_path, read_arguments) != (path, arguments):
        os.close(read_end)
        _stop(pid)
        return None
    isolate.mark(isolate.READING, path)
    chunks = []
    try:
        while chunk := os.read(read_end, 1 << 20):
            chunks.append(chunk)
    finally:
        os.close(read_end)
        _, status = os.waitpid(pid, 0)
    if not chunks:  # the reader died without a word: OpenCASCADE crashed on the file
        if os.WIFSIGNALED(status):
            raise InputError(isolate.CRASH_WHILE_READING, subject=path)
        raise InputError(f"the reader ended with exit status {os.waitstatus_to_exitcode(status)}", subject=path)
    kind, value = pickle.loads(b"".join(chunks))
    if kind == "error":
        raise value
    return value


def _stop(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except (ProcessLookupError, ChildProcessError):
        pass
