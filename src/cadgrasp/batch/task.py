"""What a batch worker does with one part: plan it in a child process and send back its grasp
document(s) or a one-line error. Top-level functions, so they pickle for processes and Dask."""
from __future__ import annotations

import time

from cadgrasp.core.errors import CadGraspError


def one_line(error: BaseException) -> str:
    """The error as one line: its message for the user's errors, ``internal error: ...`` for a bug."""
    text = str(error) if isinstance(error, (CadGraspError, OSError, ValueError)) else \
        f"internal error: {type(error).__name__}: {error}"
    return " ".join(text.split()) or type(error).__name__


def document_of(part_path, tools, spacing, options, part_kwargs: dict) -> dict:
    """Only the grasp document of ``pipeline.plan_document`` (what a child process can send back)."""
    from cadgrasp.planning.pipeline import plan_document

    return plan_document(part_path, tools, spacing=spacing, options=options, **part_kwargs)[2]


def solid_documents_of(part_path, tools, spacing, options, part_kwargs: dict) -> list:
    """Only ``[(name, document)]`` of ``pipeline.solid_documents`` (what a child process can send back)."""
    from cadgrasp.planning.pipeline import solid_documents

    return [(name, document) for name, _, _, document in
            solid_documents(part_path, tools, spacing=spacing, options=options, **part_kwargs)]


def plan_task(task: dict) -> dict:
    """Worker entry point (top level so it pickles for processes and Dask).

    The part is planned in a child of the worker (``batch.isolated.run_isolated``): a native crash or the
    time limit (``task["time_limit_s"]``, s) ends the child, and the worker goes on with the next part.
    Catches every Exception: a corrupt part, an assembly, a bug tripped by one odd part - each is
    that part's error, not the batch's. Returns ``{"document", "seconds"}`` (``{"documents": [(name,
    document)], "seconds"}`` for ``task["per_solid"]``) or ``{"error", "seconds"}``; seconds of wall time.
    """
    from cadgrasp.batch.isolated import run_isolated

    t0 = time.perf_counter()
    planner, key = (solid_documents_of, "documents") if task.get("per_solid") else (document_of, "document")
    try:
        planned = run_isolated(planner, task["path"], task["tools"], task["spacing"], task["options"],
                               task["part_kwargs"], time_limit_s=task.get("time_limit_s"), subject=task["path"])
    except Exception as error:  # noqa: BLE001 - see the docstring
        return {"error": one_line(error), "seconds": time.perf_counter() - t0}
    return {key: planned, "seconds": time.perf_counter() - t0}
