"""The domain's work in an isolated child process (``runtime.isolate``), its failures in the domain's words.

The child passes the domain's stage marks (``core.stages``) on to the parent, so a child that dies
is reported by what it was doing: a crash while ``READING`` is OpenCASCADE dying on the input
file, which is the file's fault (``CRASH_WHILE_READING``, exit 2 like any bad input); a crash
anywhere else is ours (``ChildCrashed``). A child past its time limit is the input's too: a
part that takes that long is refused, as the user asked.
"""
from __future__ import annotations

from cadgrasp.core import stages
from cadgrasp.core.errors import CadGraspError, InputError
from cadgrasp.runtime import isolate

CRASH_WHILE_READING = "is a corrupt STEP file (the reader crashed on it)"
#: What the fork server imports once, when children cannot be forked from the caller: the
#: reading and planning code, so each child starts with it.
PRELOAD = ["cadgrasp.planning.pipeline", "cadgrasp.cad.handle"]

Outcome = isolate.Outcome


class ChildCrashed(CadGraspError):
    """The child died from a signal outside the reader: a bug of ours or of a native library."""


class TimeLimitExceeded(InputError):
    """The child ran past its time limit and was stopped (the input's, like any bad input)."""


def run_isolated(fn, *args, time_limit_s: float | None = None, subject: str | None = None,
                 outcome: Outcome | None = None, **kwargs):
    """``fn(*args, **kwargs)`` in a child process (``isolate.run_isolated``); its return value, or
    its exception raised here. ``subject`` names the part in errors. A child killed while
    READING raises InputError(CRASH_WHILE_READING); elsewhere ChildCrashed. Past ``time_limit_s``
    seconds the child is killed and InputError says so."""
    if time_limit_s is not None and not time_limit_s > 0:
        raise InputError(f"--time-limit must be a positive number of seconds, got {time_limit_s}")
    isolate.preload(PRELOAD)
    try:
        return isolate.run_isolated(_listening, fn, args, kwargs, time_limit_s=time_limit_s, outcome=outcome)
    except isolate.TimedOut as late:
        raise TimeLimitExceeded(f"took longer than --time-limit {late.limit_s:g} s"
                         + (f" (while {late.stage})" if late.stage else "") + "; stopped", subject=subject) from None
    except isolate.Crashed as crash:
        raise crash_error(crash, subject) from None


def crash_error(crash: isolate.Crashed, subject: str | None = None) -> CadGraspError:
    """The domain's error for a child that died: the file's while it was being read, else ours.
    ``subject`` (the caller's name for the part) comes before the one the child marked."""
    subject = subject or crash.subject
    if crash.stage == stages.READING:
        return InputError(CRASH_WHILE_READING, subject=subject)
    where = f" while {crash.stage}" if crash.stage else ""
    return ChildCrashed(f"{subject + ': ' if subject else ''}the planner crashed "
                        f"({isolate.describe_exit(crash.exitcode)}{where})")


def _listening(fn, args: tuple, kwargs: dict):
    """In the child: the domain's stage marks go to the parent while ``fn`` runs."""
    previous = stages.listen(isolate.mark)
    try:
        return fn(*args, **kwargs)
    finally:
        stages.listen(previous)
