"""Where a batch's parts are planned: local worker processes (with Ctrl-C and worker crashes
handled) or a Dask cluster. Each outcome comes back to the calling process through
``deliver(task, outcome)``, which writes the files; workers never write into the output folder."""
from __future__ import annotations

import contextlib
import os
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from cadgrasp.core.errors import InputError
from cadgrasp.batch.task import one_line, plan_task

#: Parts in flight per local worker: enough to keep each busy, few enough that a crash loses little.
_IN_FLIGHT_PER_JOB = 2
_CRASHED = {"error": "the worker process crashed while planning this part "
                     "(OpenCASCADE or a native library aborted)", "seconds": None}


def default_jobs() -> int:
    """The CPUs this process may use (containers, taskset), else the machine's."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def run_tasks(tasks: list[dict], deliver, jobs: int | None = None, scheduler=None) -> None:
    """Plan ``tasks`` on the Dask ``scheduler`` if given, else on ``jobs`` local processes (default:
    ``default_jobs``, never more than there are tasks)."""
    if not tasks:
        return
    if scheduler is not None:
        run_dask(tasks, scheduler, deliver)
    else:
        run_local(tasks, max(1, min(jobs or default_jobs(), len(tasks))), deliver)


# --------------------------------------------------------------------------- local processes

def _process_context():
    import multiprocessing

    # Not fork: the caller may have threads running (rich's progress refresh, Embree's pool),
    # and a forked child can inherit a lock one of them held.
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    # The fork server imports OpenCASCADE and the planners once (seconds); every worker forked from
    # it starts with them loaded, which matters for the one-part pools that isolate a crash.
    context.set_forkserver_preload(["cadgrasp.planning.pipeline", "cadgrasp.planning.selection", "cadgrasp.export",
                                    "cadgrasp.cad.handle"])
    return context


def _ignore_interrupts() -> None:
    """Pool workers leave Ctrl-C to the batch process (no traceback per worker); the per-part child
    each one forks takes it again (``runtime.isolate``), so the part being planned stops and cleans up."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _interruptible(context, workers: int):
    """A pool of ``workers`` processes, shut down at once on Ctrl-C: queued parts dropped, the
    workers (which ignore the interrupt) killed, instead of waiting for every part in flight."""
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_ignore_interrupts)
    interrupted = False
    try:
        yield pool
    except KeyboardInterrupt:
        interrupted = True
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.kill()
        raise
    finally:
        if not interrupted:
            pool.shutdown(wait=True)


def run_local(tasks: list[dict], jobs: int, deliver, worker=plan_task) -> None:
    """Plan ``tasks`` on ``jobs`` processes; ``deliver(task, outcome)`` as each finishes.

    At most 2 x jobs parts are in flight, so a crash (OpenCASCADE can segfault on a malformed
    file, which kills the worker and breaks the whole pool) only loses those. They are then
    re-planned one per fresh process, which pins the crash on the part that caused it; the rest
    of the batch continues on a new pool. ``worker`` is replaceable for tests only.
    """
    context = _process_context()
    pending = deque(tasks)
    while pending:
        with _interruptible(context, jobs) as pool:
            suspects = _plan_until_broken(pool, pending, _IN_FLIGHT_PER_JOB * jobs, deliver, worker)
        for task in sorted(suspects, key=lambda t: t["index"]):
            _plan_alone(context, task, deliver, worker)


def _plan_until_broken(pool, pending: deque, in_flight_max: int, deliver, worker) -> list[dict]:
    """Feed ``pending`` to ``pool`` until it is empty or the pool breaks; the tasks the broken pool
    took with it (the suspects of the crash), else []."""
    suspects = []
    in_flight = {}
    while (pending or in_flight) and not suspects:
        while pending and len(in_flight) < in_flight_max:
            task = pending.popleft()
            in_flight[pool.submit(worker, task)] = task
        done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
        suspects += _deliver_finished([(future, in_flight.pop(future)) for future in done], deliver)
        if suspects:  # the pool is dead: every part still in it failed with it
            suspects += _deliver_finished(list(in_flight.items()), deliver)
    return suspects


def _deliver_finished(finished: list, deliver) -> list[dict]:
    """``deliver`` each ``(future, task)`` that has an outcome; the tasks whose pool broke instead."""
    broken = []
    for future, task in finished:
        try:
            deliver(task, future.result())
        except BrokenProcessPool:
            broken.append(task)
    return broken


def _plan_alone(context, task: dict, deliver, worker) -> None:
    """Plan one suspect of a crash in a fresh one-process pool: its outcome, or the crash pinned on it."""
    with _interruptible(context, 1) as solo:
        try:
            deliver(task, solo.submit(worker, task).result())
        except BrokenProcessPool:
            deliver(task, dict(_CRASHED))


# --------------------------------------------------------------------------- Dask

def run_dask(tasks: list[dict], scheduler, deliver) -> None:
    """Plan ``tasks`` on a Dask cluster: ``scheduler`` is an address or a ``distributed.Client``."""
    client = _client(scheduler)
    from dask.distributed import as_completed

    try:
        # The tool list goes to the cluster once, not once per part ([...]: scatter it as one object).
        tools = client.scatter([tasks[0]["tools"]], broadcast=True)[0] if tasks else None
        futures = {}
        for task in tasks:
            light = {k: v for k, v in task.items() if k != "tools"}
            futures[client.submit(_plan_dask_task, light, tools, pure=False)] = task
        for future in as_completed(futures):
            task = futures[future]
            try:
                outcome = future.result()
            except Exception as error:  # noqa: BLE001 - e.g. KilledWorker: the part crashed its workers
                outcome = {"error": f"the cluster could not plan this part: {one_line(error)}", "seconds": None}
            deliver(task, outcome)
            future.release()  # drop the document from worker memory now it is here
    finally:
        if client is not scheduler:
            client.close()


def _client(scheduler):
    """The ``distributed.Client`` given, or one connected to the scheduler's address (closed by the caller)."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError('--scheduler needs Dask: pip install "cadgrasp[batch]"') from None
    if isinstance(scheduler, Client):
        return scheduler
    try:
        return Client(scheduler, timeout="20s")
    except (OSError, TimeoutError) as error:  # a wrong address is the user's to fix, not a bug
        raise InputError(f"cannot reach the Dask scheduler: {one_line(error)}", subject=scheduler) from None


def _plan_dask_task(task: dict, tools) -> dict:
    return plan_task({**task, "tools": tools})
