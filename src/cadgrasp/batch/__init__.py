"""Batch planning: every part of a folder or list, one grasp file each, plus a summary table.

    from cadgrasp.batch import find_parts, run_batch
    report = run_batch(find_parts("catalogue/"), "out/", tools="my_tools.json", jobs=4)
    print(report.counts, report.exit_code)

Parts are planned in worker processes (``concurrent.futures.ProcessPoolExecutor``) or on a Dask
cluster (``scheduler=ADDRESS``). A worker only plans and returns the JSON-ready document; the
calling process writes every file, so a remote worker needs to read the part files (shared
file system) but never to write into the output folder. A part that cannot be planned, for any
reason, becomes an error row; it never stops the batch.

One module per job: ``inputs`` (parts, manifests, output paths), ``resume`` (which earlier files
are kept), ``task`` (what a worker does with one part), ``executors`` (local processes, Dask),
``summary`` (rows, summary.csv / summary.json) and ``run`` (``run_batch``, tying them together).
The single-part step, shared with ``cadgrasp plan``, is ``pipeline.plan_document``.
"""
from __future__ import annotations

#: The public names, each imported from its module on first use: ``cadgrasp.batch.isolated``,
#: which every command's process imports before it starts its work, then pulls in nothing else.
_PUBLIC = {
    "EXIT_SOME_FAILED": "cadgrasp.core.errors", "default_jobs": "cadgrasp.batch.executors",
    **dict.fromkeys(["MANIFEST_COLUMNS", "STEP_SUFFIXES", "find_parts", "output_paths", "read_manifest"],
                    "cadgrasp.batch.inputs"),
    **dict.fromkeys(["run_batch", "run_batch_from"], "cadgrasp.batch.run"),
    **dict.fromkeys(["SUMMARY_COLUMNS", "BatchReport", "PartRow", "row_from_document"], "cadgrasp.batch.summary"),
    **dict.fromkeys(["document_of", "plan_task", "solid_documents_of"], "cadgrasp.batch.task"),
}

__all__ = sorted(_PUBLIC)


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'cadgrasp.batch' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value
    return value
