"""The service's planning: each plan in an isolated child, at most ``jobs`` at once, a bounded
queue, and a cache of the parts read.

Every request's plan runs in a child process (``batch.isolated.run_isolated``) with its time
limit: a crash or a runaway part ends the child, never the server. The server runs threads (the
web server's), so a child is never forked from it: children come from a fork server that has
imported OpenCASCADE and the planners and done no other work (``PRELOAD``), so a child starts with
them imported.

A part read once is kept (``PartCache``): the Part without its B-rep (mesh, mass properties,
and the mesh's caches the plan made: bounding sphere, convex hull, triangles), pickled once by the
child that read it, and its surface samples by spacing, keyed by the file's content hash and the
load options. A later plan of the same content gets them with its request and skips reading,
meshing and sampling; a spacing not sampled yet reads the file again. The pickles pass only
between the service's own processes; nothing of a request is unpickled.
"""
from __future__ import annotations

import dataclasses
import hashlib
import pickle
import threading
import time
from collections import OrderedDict
from contextlib import contextmanager

from cadgrasp.batch.isolated import PRELOAD as ISOLATED_PRELOAD
from cadgrasp.batch.isolated import run_isolated
from cadgrasp.core.errors import InputError
from cadgrasp.runtime import isolate

#: What the fork server imports once: the reading and planning code, every family's planner,
#: tool selection and the grasp document (``warmup`` also runs their first-call set-up).
PRELOAD = [*ISOLATED_PRELOAD, "cadgrasp.cli.serve.warmup"]


class Busy(Exception):
    """Every worker is busy and the queue is full."""


@dataclasses.dataclass
class PlanJob:
    """One plan asked for, as data (it travels to the child).

    ``source``: the file the child reads (an upload's private copy, or a path the server may
    read); ``name``: what the grasp file and the messages call the part (the client's path);
    ``load``: ``load_part``'s keyword arguments; ``spacing``: mm, None = the part's default;
    ``options``: PlanOptions; ``tools``: ToolSpecs; ``time_limit_s``: seconds the child may take."""

    source: str
    name: str
    load: dict
    spacing: float | None
    options: object
    tools: list
    time_limit_s: float


class PartCache:
    """The last ``size`` parts read: (the pickled Part without B-rep, {spacing mm: SurfaceSamples})
    by (content hash, load options). Thread-safe."""

    def __init__(self, size: int):
        self.size = size
        self._entries: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key):
        with self._lock:
            entry = self._entries.get(key)
            if entry is not None:
                self._entries.move_to_end(key)
            return entry

    def put(self, key, part: bytes | None, samples: dict) -> None:
        """Keep the pickled ``part`` (when given) and add ``samples`` to what the part had."""
        if self.size <= 0:
            return
        with self._lock:
            old_part, old_samples = self._entries.pop(key, (None, {}))
            part = part if part is not None else old_part
            if part is None:
                return
            self._entries[key] = (part, {**old_samples, **samples})
            while len(self._entries) > self.size:
                self._entries.popitem(last=False)

    def __len__(self) -> int:
        return len(self._entries)


class Planner:
    """Plans requests: ``jobs`` at once, up to ``queue`` more waiting (``Busy`` beyond)."""

    def __init__(self, jobs: int, queue: int, cache_parts: int):
        self.jobs, self.queue = jobs, queue
        self.cache = PartCache(cache_parts)
        self._slots = threading.BoundedSemaphore(jobs + queue)
        self._workers = threading.Semaphore(jobs)
        self._lock = threading.Lock()
        self.running = self.waiting = 0
        isolate.preload(PRELOAD)

    def start(self) -> float:
        """Start the fork server (its imports) and wait for a first child of it; the seconds it took."""
        t0 = time.perf_counter()
        isolate.use_fork_server()
        run_isolated(_ready)
        return time.perf_counter() - t0

    @contextmanager
    def admitted(self):
        """A place in the queue for one request; Busy when there is none."""
        if not self._slots.acquire(blocking=False):
            raise Busy
        try:
            yield
        finally:
            self._slots.release()

    def plan(self, job: PlanJob, content: bytes) -> str:
        """The grasp file's text for ``job`` (``content``: the part file's bytes, for the cache
        key), planned in a child once a worker is free. Raises what the plan raised there
        (InputError for the part's and the request's problems)."""
        key = (hashlib.sha256(content).hexdigest(), tuple(sorted(job.load.items())))
        with self._counted("waiting"):
            self._workers.acquire()
        try:
            with self._counted("running"):
                text, part, samples = run_isolated(plan_in_child, job, self.cache.get(key),
                                                   time_limit_s=job.time_limit_s, subject=job.name)
        finally:
            self._workers.release()
        self.cache.put(key, part, samples)
        return text

    @contextmanager
    def _counted(self, name: str):
        with self._lock:
            setattr(self, name, getattr(self, name) + 1)
        try:
            yield
        finally:
            with self._lock:
                setattr(self, name, getattr(self, name) - 1)


def _ready() -> bool:
    return True


def plan_in_child(job: PlanJob, cached: tuple | None) -> tuple:
    """In the child: (the grasp file's text, the pickled Part without B-rep when the file was read
    here else None, {spacing: SurfaceSamples} made here) for ``job``; ``cached``: what the cache
    holds of the part, or None."""
    from cadgrasp.io.grasp_file import grasp_json
    from cadgrasp.part.sampling import checked_spacing
    from cadgrasp.planning import pipeline

    t0 = time.perf_counter()
    if cached is not None:
        blob, known_samples = cached
        part = dataclasses.replace(pickle.loads(blob), path=job.name)
    else:
        part, known_samples = _read(job), {}
    spacing = checked_spacing(part, job.spacing)
    samples = known_samples.get(spacing)
    if samples is None and part.brep is None:  # sampling needs the B-rep, which the cache does not keep
        part = _read(job)
    load_time = time.perf_counter() - t0
    result = pipeline.plan_part(part, job.tools, spacing=spacing, options=job.options, samples=samples)
    result.timings = {"load": load_time, **result.timings}
    _, _, document = pipeline.documented(result)
    # Pickled after planning: the mesh's caches (bounding sphere, convex hull...) travel with it.
    new_part = pickle.dumps(dataclasses.replace(part, brep=None), pickle.HIGHEST_PROTOCOL) if cached is None else None
    return grasp_json(document), new_part, ({} if samples is not None else {spacing: result.samples})


def _read(job: PlanJob):
    """The Part of ``job``'s file, named as the client names it (its errors too)."""
    from cadgrasp.part.model import assemble, read_part

    try:
        reading = read_part(job.source, **job.load)
    except InputError as error:
        if error.subject == job.source:
            error.subject = job.name
        raise
    return assemble(dataclasses.replace(reading, path=job.name))
