"""``cadgrasp plan`` reads the part in a second process while its child imports the planners.

A fresh ``plan`` child imports OpenCASCADE (about 0.6 s of CPU) and the mesh, ray-casting and
planning libraries (about as much again), then reads, tessellates and samples the part: all on
one core. ``start`` forks a reader (``runtime.forked``) that imports only OpenCASCADE and numpy,
reads the file (``part.model.read_part``) and samples its surface, while the child goes on
importing; the child then takes the part (``ReadAhead.part``) and passes the samples into the
pipeline (``plan_part(..., samples=...)``). The reader runs the same domain functions the child
would, so the grasps do not depend on whether it ran (``tests/test_read_ahead.py``).

It starts only where it pays and is safe: on Linux with two usable cores, in a process that runs
one thread (a fork is safe) and has imported neither OpenCASCADE nor the mesh library (a process
that has, reads faster itself). The reader dies with the process that forked it, so a killed or
timed-out plan leaves no reader behind.

``beside`` is the other use of the second core: once the part is read, the pipeline may plan some
tool families in a forked process while this one plans the rest.
"""
from __future__ import annotations

import dataclasses
import os
import sys

from cadgrasp.batch.isolated import CRASH_WHILE_READING
from cadgrasp.core import stages
from cadgrasp.core.errors import InputError
from cadgrasp.runtime import forked


def pays() -> bool:
    """True when reading ahead would start here (see the module docstring)."""
    return (forked.safe() and forked.usable_cores() >= 2
            and "OCP" not in sys.modules and "trimesh" not in sys.modules)


def start(path, spacing: float | None = None, **load_arguments) -> "ReadAhead | None":
    """A reader of ``path`` (``load_part``'s arguments; ``spacing`` mm for the samples, None = the
    default) when reading ahead pays, else None."""
    if not pays():
        return None
    from cadgrasp.part.model import load_arguments as with_defaults

    arguments = with_defaults(**load_arguments)
    path = os.fspath(path)
    return ReadAhead(path, arguments, forked.fork(lambda tell: _read(path, arguments, spacing, tell), tells=True))


@dataclasses.dataclass
class ReadAhead:
    """A reader at work on the part ``path`` (read with ``load_part``'s ``arguments``): it tells
    the part's PartReading first, then returns its samples ({spacing mm: SurfaceSamples})."""

    path: str
    arguments: dict
    reader: forked.Forked

    def part(self):
        """The Part the reader read; raises what reading the file raised, InputError when the
        reader crashed on it."""
        from cadgrasp.part.model import assemble

        stages.mark(stages.READING, self.path)
        reading = self._heard(self.reader.told)
        if reading is None:  # the reader sent its outcome instead of a part: it raised
            self._heard(self.reader.outcome)
            raise InputError("the reader sent no part", subject=self.path)
        return assemble(reading)

    def samples(self, spacing: float):
        """The part's SurfaceSamples at ``spacing`` mm: the reader's (waiting for them); raises what
        sampling raised there. At a spacing the reader did not sample at, the part is read and
        sampled here (the reader's spacing is the part's default, which the plan asks for)."""
        made = self._heard(self.reader.outcome).get(spacing)
        if made is None:
            from cadgrasp.part.model import read_part
            from cadgrasp.part.sampling import sample_surface

            made = sample_surface(read_part(self.path, **self.arguments), spacing)
        return made

    def stop(self) -> None:
        self.reader.stop()

    def _heard(self, ask):
        """``ask()``; a reader that died without a word crashed in OpenCASCADE, on the file."""
        try:
            return ask()
        except forked.Crashed as crash:
            if crash.by_signal:
                raise InputError(CRASH_WHILE_READING, subject=self.path) from None
            raise InputError(f"the reader ended with exit status {os.waitstatus_to_exitcode(crash.status)}",
                             subject=self.path) from None


def _read(path: str, arguments: dict, spacing: float | None, tell) -> dict:
    """The reader: ``tell`` the part's PartReading (without the B-rep) as soon as it is
    tessellated, then return its samples by spacing.

    A second process, forked before any OpenCASCADE thread pool starts (the mesher's), weighs the
    part (``handle.mass_properties``) and surveys its faces (``sampling.face_survey``) while this
    one tessellates it, and then samples a share of the curved faces (``sampling.sampling_shares``)
    while this one samples the rest: the spacing and the centre of mass it needs come from the mesh
    and the weighing."""
    from cadgrasp.part.model import open_part, read_solid

    handle, rho = open_part(path, arguments["density"], arguments["material"], arguments["unit"],
                            arguments["allow_assembly"])
    request_read, request_write = os.pipe()
    sampler = forked.fork(lambda tell_ahead: _survey_and_sample(handle, request_read, tell_ahead), tells=True,
                          ends=(request_read, request_write))
    try:
        reading = read_solid(path, handle, rho, arguments["linear_deflection"], arguments["angular_deflection"],
                             weighed=lambda: _heard_first(sampler, path, "mass properties"))
    except BaseException:
        os.close(request_write)
        sampler.stop()
        raise
    tell(dataclasses.replace(reading, brep=None))  # OpenCASCADE objects do not travel
    try:
        return _sampled_with(sampler, request_write, reading, spacing)
    except forked.Crashed:
        raise InputError(CRASH_WHILE_READING, subject=path) from None
    finally:
        os.close(request_write)


def _sampled_with(sampler: forked.Forked, request_end: int, reading, spacing: float | None) -> dict:
    """{spacing: SurfaceSamples} of the reading, its faces shared with ``sampler``."""
    from cadgrasp.part.sampling import checked_spacing, face_samples, join_samples, sampling_shares

    survey = _heard_first(sampler, reading.path, "face survey")
    spacing = checked_spacing(reading, spacing)
    here, there = sampling_shares(survey, spacing)
    forked.send(request_end, (spacing, reading.centre_of_mass, there))
    blocks = face_samples(reading, survey, spacing, here)
    blocks.update(sampler.outcome())
    return {spacing: join_samples(blocks, spacing)}


def _heard_first(sampler: forked.Forked, path: str, what: str):
    """The next value ``sampler`` tells (``what`` it is, for the error when it sends none): its
    error raised here when it failed, InputError when it crashed (OpenCASCADE on the file)."""
    value = sampler.told()
    if value is None:  # it sent its outcome instead: the outcome says how it failed
        try:
            sampler.outcome()
        except forked.Crashed:
            raise InputError(CRASH_WHILE_READING, subject=path) from None
        raise RuntimeError(f"the second reader sent no {what}")
    return value


def _survey_and_sample(handle, request_end: int, tell) -> dict:
    """The reader's second process: the solid's mass properties and the face survey, each told as
    soon as made (the reader tessellates meanwhile), then the samples of the faces the reader asks
    for (curved faces only: this process has no mesh)."""
    from types import SimpleNamespace

    from cadgrasp.part.sampling import face_samples, face_survey

    tell(handle.mass_properties())
    survey = face_survey(handle)
    tell(survey)
    request = forked.receive(request_end)
    if request is None:  # the reader ended without asking
        os._exit(0)
    spacing, centre_of_mass, faces = request
    return face_samples(SimpleNamespace(brep=handle, centre_of_mass=centre_of_mass), survey, spacing, faces)


def beside(work):
    """``pipeline.Beside``: ``work()`` in a forked process when a fork is safe now and a second
    core is there for it, else None. The forked process's crash hands its work back (None)."""
    if not (forked.safe() and forked.usable_cores() >= 2):
        return None
    second = forked.fork(work)

    def result():
        try:
            return second.outcome()
        except forked.Crashed:
            return None

    return result
