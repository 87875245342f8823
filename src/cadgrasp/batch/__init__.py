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

from cadgrasp.core.errors import EXIT_SOME_FAILED
from cadgrasp.batch.executors import default_jobs
from cadgrasp.batch.inputs import MANIFEST_COLUMNS, STEP_SUFFIXES, find_parts, output_paths, read_manifest
from cadgrasp.batch.run import run_batch, run_batch_from
from cadgrasp.batch.summary import SUMMARY_COLUMNS, BatchReport, PartRow, row_from_document
from cadgrasp.batch.task import document_of, plan_task, solid_documents_of

__all__ = ["EXIT_SOME_FAILED", "MANIFEST_COLUMNS", "STEP_SUFFIXES", "SUMMARY_COLUMNS", "BatchReport", "PartRow",
           "default_jobs", "document_of", "find_parts", "output_paths", "plan_task", "read_manifest",
           "row_from_document", "run_batch", "run_batch_from", "solid_documents_of"]
