"""Where trials run: in this process, or spread over worker processes (one ``PartWorld`` per worker
and part, kept while that part's trials last).

A trial's outcome depends only on the part, the options and the trial's own inputs, not on the
trials run before it in the same world (checked by tests/test_sim.py), so trials split into chunks
by index give the same results in the same order however the chunks are spread over workers.

A chunk carries everything its worker needs (``SimPart``: mesh arrays, mass properties and the
part's convex hulls, computed once in the parent), so workers never read the STEP file, never run
the convex decomposition again, and need no shared disk cache.
"""
from __future__ import annotations

import hashlib
import os
import signal
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Callable

import numpy as np


@dataclass
class SimPart:
    """What the simulation needs of a ``Part``, without its B-rep handle (so it pickles).
    vertices (V, 3) float mm, faces (T, 3) int, mass g, centre_of_mass (3,) mm, inertia (3, 3) g*mm^2."""

    path: str
    vertices: np.ndarray
    faces: np.ndarray
    mass: float
    centre_of_mass: np.ndarray
    inertia: np.ndarray
    hulls: list | None = None            # convex pieces (m, part frame), None = decompose on first use
    hull_warnings: list = field(default_factory=list)
    _mesh: object = field(default=None, repr=False, compare=False)

    @classmethod
    def of(cls, part) -> "SimPart":
        return cls(part.path, np.asarray(part.mesh.vertices, float), np.asarray(part.mesh.faces, np.int64),
                   float(part.mass), np.asarray(part.centre_of_mass, float), np.asarray(part.inertia, float))

    @property
    def mesh(self):
        if self._mesh is None:
            import trimesh

            self._mesh = trimesh.Trimesh(self.vertices, self.faces, process=False)
        return self._mesh

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_mesh"] = None  # rebuilt from the arrays where it is used
        return state

    def key(self) -> str:
        digest = hashlib.sha1()
        for array in (self.vertices, self.faces, self.centre_of_mass, self.inertia, np.array([self.mass])):
            digest.update(np.ascontiguousarray(array).tobytes())
        return digest.hexdigest()


@dataclass
class Chunk:
    """Trials ``start .. start + n`` of one kind (ours, random, noisy) of one tool on one part:
    ``simulation.run_trials(world, caster, *arrays)`` (the family's adapter, ``trial.Simulation``)."""

    part: SimPart
    part_key: str
    options: object                      # world.SimOptions
    friction: float
    simulation: object                   # trial.Simulation
    arrays: tuple
    tag: tuple                           # (tool key, kind, start), for the caller


@dataclass
class Done:
    chunk: Chunk
    trials: list
    seconds: float                       # wall time of the chunk in its worker
    cpu_seconds: float                   # CPU time of the chunk in its worker


_WORLDS: dict = {}                       # worker-side: part key -> (PartWorld, RayCaster)


def _world(chunk: Chunk):
    from cadgrasp.geometry.raycast import RayCaster
    from cadgrasp.sim.world import PartWorld

    key = (chunk.part_key, chunk.options, chunk.friction)
    if key not in _WORLDS:
        for world, _ in _WORLDS.values():
            world.close()
        _WORLDS.clear()
        world = PartWorld(chunk.part, chunk.options, friction=chunk.friction, hulls=chunk.part.hulls)
        _WORLDS[key] = (world, RayCaster(chunk.part.mesh))
    return _WORLDS[key]


def run_chunk(chunk: Chunk) -> Done:
    t0, c0 = time.perf_counter(), time.process_time()
    world, caster = _world(chunk)
    trials = chunk.simulation.run_trials(world, caster, *chunk.arrays)
    return Done(chunk, trials, time.perf_counter() - t0, time.process_time() - c0)


def _ignore_sigint() -> None:
    # Ctrl-C is the parent's to handle: it stops handing out chunks and writes what is done.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def chunks_of(n: int, size: int) -> list[tuple[int, int]]:
    """(start, stop) index ranges covering ``n`` trials, ``size`` at a time."""
    return [(s, min(s + size, n)) for s in range(0, n, size)]


class Runner:
    """Runs chunks on ``jobs`` processes (1 = here, no pool). Use as a context manager."""

    def __init__(self, jobs: int = 1):
        self.jobs = max(1, int(jobs))
        self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self, cancel: bool = False) -> None:
        """End the pool; ``cancel``: at once, its workers stopped mid-chunk (Ctrl-C)."""
        if self._pool is not None:
            # A worker that is not waited for stays blocked on handing back its last result, and
            # lives on after us: on cancel the workers are terminated.
            workers = list((getattr(self._pool, "_processes", None) or {}).values())
            self._pool.shutdown(wait=not cancel, cancel_futures=True)
            if cancel:
                for worker in workers:
                    worker.terminate()
                for worker in workers:
                    worker.join(5.0)
            self._pool = None
        for world, _ in _WORLDS.values():
            world.close()
        _WORLDS.clear()

    def _executor(self, chunks: list[Chunk]):
        if self._pool is None:
            import multiprocessing

            # Not fork: the parent has threads (rich's progress refresh, Embree's pool) whose locks a
            # forked child could inherit held.
            method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
            context = multiprocessing.get_context(method)
            if method == "forkserver":
                adapters = sorted({type(c.simulation).__module__ for c in chunks})
                context.set_forkserver_preload(["cadgrasp.sim.runner", "cadgrasp.geometry.raycast", *adapters])
            me = multiprocessing.current_process()
            if me.daemon:
                # A part's isolated child (batch.isolated.run_isolated) is daemonic, which multiprocessing takes
                # to mean "no children"; its pool is its own and ends with it (``close``; on Ctrl-C
                # the workers are terminated).
                me._config["daemon"] = False
            self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=context, initializer=_ignore_sigint)
        return self._pool

    def run(self, chunks: list[Chunk], on_done: Callable[[Done], None]) -> None:
        """Run every chunk, calling ``on_done`` in the parent as each finishes (in completion order).
        A KeyboardInterrupt stops the run: pending chunks are cancelled and the interrupt re-raised
        once ``on_done`` has seen every chunk that had finished."""
        if self.jobs == 1 or len(chunks) <= 1:
            for chunk in chunks:
                on_done(run_chunk(chunk))
            return
        pool = self._executor(chunks)
        pending = {pool.submit(run_chunk, c) for c in chunks}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    on_done(future.result())
        except KeyboardInterrupt:
            for future in pending:
                future.cancel()
            for future in pending:
                if future.done() and not future.cancelled() and future.exception() is None:
                    on_done(future.result())
            self.close(cancel=True)
            raise


def default_jobs() -> int:
    """Worker processes by default: the cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)
