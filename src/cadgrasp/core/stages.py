"""Stage marks: the domain says what it is doing ("reading FILE"); whoever runs it may listen.

A crash report names the stage the work was in, so the work marks each stage it enters
(``mark``). The domain does not know who listens: the code that runs it in a child process
installs a listener there (``listen``) that passes the marks on to the parent, which then knows
that a process killed while ``READING`` died on the input file. Without a listener a mark costs
one test.
"""
from __future__ import annotations

from typing import Callable

#: The stage in which OpenCASCADE works on the input file: a crash here is the file's.
READING = "reading"

Listener = Callable[[str, "str | None"], None]

_listener: Listener | None = None


def listen(listener: Listener | None) -> Listener | None:
    """Send every later ``mark`` to ``listener(stage, subject)`` (None: to nobody); the listener
    that was installed before."""
    global _listener
    previous, _listener = _listener, listener
    return previous


def mark(stage: str, subject: str | None = None) -> None:
    """Enter ``stage`` (``READING`` or a few words: "sampling the surface") of the work on
    ``subject`` (the part's file name)."""
    if _listener is not None:
        _listener(stage, subject)
