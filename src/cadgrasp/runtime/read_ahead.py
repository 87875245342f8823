"""Read the part in a second process while this one imports the planners.

Before a ``plan`` process does any work it imports OpenCASCADE (about 0.6 s of CPU) and then the
mesh, ray-casting and planning libraries (about as much again), one after the other, and then reads,
tessellates and samples the part on one core. ``start`` forks a reader that imports only
OpenCASCADE and numpy, reads the file (``part.read_part``) and samples its surface, while this
process goes on importing; ``part.load_part`` then ``claim``-s the reader's result instead of
reading the file itself. The reader computes exactly what ``load_part`` and ``sample_surface``
would here, so the grasps do not depend on whether it ran.

The command can start the reader earlier still (``start_early``, before it parses its arguments):
the reader then imports OpenCASCADE beside the parsing and waits for ``start`` to name the part.

It starts only where it pays and is safe: on Linux (the reader is ``forked``: it dies with this
process, so a killed or timed-out plan leaves no reader behind), with two usable cores,
in a process that has imported neither OpenCASCADE nor the mesh library yet (a warm process, such as a
batch worker, reads faster itself) and has done no native work (``isolate``: a fork then is safe).
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import sys

from cadgrasp.runtime import forked, isolate, warm
from cadgrasp.core.errors import InputError

#: What a warm reader's fork tells first, before it is asked for a part.
_GREETING = "cadgrasp warm reader"
#: The reader that ``start`` forked or asked, with the arguments it reads with: (arguments, Forked).
_pending: tuple | None = None
#: The reader that ``start_early`` forked or connected to, not asked yet: (its Forked, the end to
#: write the request to, the pid of the process that started it, whether it is a warm reader's
#: fork). A process forked after it (the plan's child) inherits it.
_early: tuple | None = None


def pays() -> bool:
    """True when reading ahead would start here (see the module docstring)."""
    return (sys.platform.startswith("linux") and hasattr(os, "fork") and len(os.sched_getaffinity(0)) >= 2
            and "OCP" not in sys.modules and "trimesh" not in sys.modules and not isolate.worked_in_process())


def start(path, spacing: float | None = None, **load_arguments) -> bool:
    """Have a reader read ``path`` (``load_part``'s arguments; ``spacing`` mm for the samples, None =
    the default): the one ``start_early`` readied, else a warm reader's fork, else a new one when
    it pays; True when one reads."""
    global _pending, _early
    if _pending is not None:
        return False
    from cadgrasp.part.model import load_arguments as with_defaults

    arguments = (os.fspath(path), with_defaults(**load_arguments))
    if _early is None:
        _connect_warm()  # a process that cannot fork a reader (a warm planner's fork) can ask one
    if _early is not None:
        reader, request_end, forker, from_warm = _early
        _early = None
        if not from_warm or _greeted(reader):
            forked.send(request_end, (arguments, spacing, os.getcwd()))
            os.close(request_end)
            _pending = (arguments, forked.Forked(reader.pid, reader.read_end,
                                                 ours=not from_warm and forker == os.getpid()))
            return True
        os.close(request_end)  # a warm reader that does not answer: a reader of our own instead
        reader.stop()
    if not pays():
        return False
    _pending = (arguments, forked.fork(lambda tell: _read(arguments, spacing, tell), tells=True))
    return True


def start_early() -> bool:
    """Have a reader ready for the part a later ``start`` names (here or in a process forked from
    here): a warm reader's fork (``warm``), else a reader forked now that imports
    OpenCASCADE meanwhile (and leaves a warm reader behind); True when one is. ``stop_early`` ends it."""
    global _early
    if _early is not None or _pending is not None or not pays():
        return False
    if _connect_warm():
        return True
    request_read, request_write = os.pipe()
    reader = forked.fork(lambda tell: _read(*_await_request(request_read, leave_warm=True), tell), tells=True,
                         ends=(request_read, request_write))
    _early = (reader, request_write, os.getpid(), False)
    return True


def _connect_warm() -> bool:
    """Ready a warm reader's fork as the early reader; True when there is one to ask."""
    connection = warm.connect(warm.READER)
    if connection is None:
        return False
    adopt(connection)
    return True


def warm_connection() -> int | None:
    """The connection to the warm reader's fork that ``start_early`` readied and nobody asked yet,
    for another process to ``adopt`` (None when there is none)."""
    return _early[0].read_end if _early is not None and _early[3] else None


def adopt(connection: int) -> None:
    """Take the warm reader's fork behind ``connection`` (``warm_connection`` of another process)
    as this process's early reader."""
    global _early
    _early = (forked.Forked(None, connection, ours=False), os.dup(connection), os.getpid(), True)


def forget() -> None:
    """Let go of every reader, unheard (the warm planner as it starts: its forks ask their own)."""
    global _pending, _early
    _pending = _early = None


def stop_early() -> None:
    """End the reader ``start_early`` forked from this process, whether or not it was asked and has
    answered (a reader a child asked has answered it or lost it)."""
    global _early
    if _early is None:
        return
    reader, request_end, forker, _ = _early
    _early = None
    if forker != os.getpid():  # inherited: the process that forked it ends it
        return
    os.close(request_end)
    reader.stop()


def _await_request(request_end: int, leave_warm: bool = False) -> tuple:
    """An early reader, with OpenCASCADE and the reading modules imported while the command parses
    its arguments (and, with ``leave_warm``, a warm reader forked from it then), waits here for
    (the arguments, spacing); it exits when none comes."""
    from cadgrasp import cad
    from cadgrasp.part import model as part, sampling  # noqa: F401 - what reading needs, imported while nobody waits

    if leave_warm:
        warm.leave_behind(warm.READER, _answer_warm)
    request = forked.receive(request_end)
    if request is None:
        os._exit(0)  # the command ended (or planned nothing) without asking
    os.close(request_end)
    return _requested(request)


def _answer_warm(connection: int) -> None:
    """A warm reader's fork: greet the plan, then read what it asks, as an early reader does."""
    def work(tell):
        tell(_GREETING)
        request = forked.receive(connection)
        if request is None:
            os._exit(0)  # the plan ended without asking
        warm.obey_stop(request)
        return _read(*_requested(request), tell)

    forked.serve(connection, work, tells=True)


def _greeted(reader: "forked.Forked") -> bool:
    return warm.answered(reader.read_end) and reader.told() == _GREETING


def _requested(request: tuple) -> tuple:
    """(arguments, spacing) of a request, read from the folder of the plan that sent it (its paths
    may be relative to it)."""
    arguments, spacing, folder = request
    if os.getcwd() != folder:
        os.chdir(folder)
    return arguments, spacing


def _read(arguments: tuple, spacing: float | None, tell):
    """Read the part: ``tell`` its PartReading (without the B-rep) as soon as it is tessellated,
    then return its samples by spacing.

    A second process, forked before any OpenCASCADE thread pool starts (the mesher's), surveys the
    faces (``sampling.face_survey``) while this one weighs and tessellates the part, and then
    samples a share of the curved faces (``sampling.sampling_shares``) while this one samples the
    rest: the spacing and the centre of mass it needs come from the mesh and the weighing."""
    from cadgrasp.part.model import open_part, read_solid

    path, load_arguments = arguments
    handle, rho = open_part(path, load_arguments["density"], load_arguments["material"], load_arguments["unit"],
                            load_arguments["allow_assembly"])
    request_read, request_write = os.pipe()
    sampler = forked.fork(lambda tell_survey: _survey_and_sample(handle, request_read, tell_survey), tells=True,
                          ends=(request_read, request_write))
    try:
        reading = read_solid(path, handle, rho, load_arguments["linear_deflection"],
                             load_arguments["angular_deflection"])
    except BaseException:
        os.close(request_write)
        sampler.stop()
        raise
    tell(dataclasses.replace(reading, brep=None))  # OpenCASCADE objects do not travel
    try:
        return _sampled_with(sampler, request_write, reading, spacing)
    except forked.Crashed:
        raise InputError(isolate.CRASH_WHILE_READING, subject=path) from None
    except Exception:  # noqa: BLE001 - the planner samples again and meets the same error there
        return {}
    finally:
        os.close(request_write)


def _sampled_with(sampler: "forked.Forked", request_end: int, reading, spacing: float | None) -> dict:
    """{spacing: SurfaceSamples} of the reading, its faces shared with ``sampler``."""
    from cadgrasp.part.sampling import checked_spacing, face_samples, join_samples, sampling_shares

    survey = sampler.told()
    if survey is None:  # the survey failed: its outcome says how
        sampler.outcome()
        raise RuntimeError("the face survey sent nothing")
    spacing = checked_spacing(reading, spacing)
    here, there = sampling_shares(survey, spacing)
    forked.send(request_end, (spacing, reading.centre_of_mass, there))
    blocks = face_samples(reading, survey, spacing, here)
    blocks.update(sampler.outcome())
    return {spacing: join_samples(blocks, spacing)}


def _survey_and_sample(handle, request_end: int, tell_survey) -> dict:
    """The reader's second process: the face survey, told as soon as made, then the samples of the
    faces the reader asks for (curved faces only: this process has no mesh)."""
    from types import SimpleNamespace

    from cadgrasp.part.sampling import face_samples, face_survey

    survey = face_survey(handle)
    tell_survey(survey)
    request = forked.receive(request_end)
    if request is None:  # the reader ended without asking
        os._exit(0)
    spacing, centre_of_mass, faces = request
    return face_samples(SimpleNamespace(brep=handle, centre_of_mass=centre_of_mass), survey, spacing, faces)


def reading(path) -> bool:
    """True while a reader started by ``start`` reads ``path`` (its result not yet claimed)."""
    return _pending is not None and _pending[0][0] == os.fspath(path)


def claim(path: str, arguments: dict):
    """The reader's (PartReading, SamplesAhead) for ``load_part(path, **arguments)`` (``arguments``
    as ``part.load_arguments`` fills them), or None when no reader reads that; re-raises what the
    reader raised. The PartReading comes as soon as the part is tessellated; the samples when first
    asked for. A reader of anything else is stopped."""
    global _pending
    if _pending is None:
        return None
    read_arguments, reader = _pending
    _pending = None
    if read_arguments != (path, arguments):
        reader.stop()
        return None
    isolate.mark(isolate.READING, path)
    with _crash_is_the_files(path):
        reading = reader.told()
        if reading is None:  # the reader sent its outcome instead of a part: it raised
            reader.outcome()
            raise InputError("the reader sent no part", subject=path)
    return reading, SamplesAhead(reader, path)


class SamplesAhead:
    """The samples a reader makes after it sent the part: SurfaceSamples by spacing (mm), a mapping
    that waits for the reader when first asked (``sampling.sample_surface`` asks)."""

    def __init__(self, reader: "forked.Forked", path: str):
        self._reader, self._path, self._samples = reader, path, None

    def _arrived(self) -> dict:
        if self._samples is None:
            with _crash_is_the_files(self._path):
                self._samples = self._reader.outcome()
        return self._samples

    def get(self, spacing, default=None):
        return self._arrived().get(spacing, default)

    def __bool__(self) -> bool:
        return bool(self._arrived())


@contextlib.contextmanager
def _crash_is_the_files(path: str):
    """A reader that died without a word crashed in OpenCASCADE, on the file: InputError says so."""
    try:
        yield
    except forked.Crashed as crash:
        if crash.by_signal:
            raise InputError(isolate.CRASH_WHILE_READING, subject=path) from None
        raise InputError(f"the reader ended with exit status {os.waitstatus_to_exitcode(crash.status)}",
                         subject=path) from None
