"""The batch run: the tasks from the inputs, the parts ``--resume`` keeps, the rest planned by an
executor with each result written as it comes back, then the summaries.

Rows come back in input order whatever order the workers finish in, so two runs give the same
summary (apart from seconds). A grasp file left from an earlier run for a part (or a solid) that no
longer plans is removed, so the folder never contradicts the summary.
"""
from __future__ import annotations

import os
import time

from cadgrasp.io.file_names import solid_output
from cadgrasp.batch.executors import run_tasks
from cadgrasp.batch.inputs import find_parts, output_paths, path_key, read_manifest
from cadgrasp.batch.resume import earlier_solid_files, kept_files, tools_mtime
from cadgrasp.batch.summary import BatchReport, PartRow, row_from_document


def run_batch(parts: list[str], out_dir, tools=None, spacing: float | None = None, options=None,
              part_kwargs: dict | None = None, manifest=None, jobs: int | None = None, scheduler=None,
              resume: bool = False, source: str | None = None, progress=None,
              time_limit_s: float | None = None, per_solid: bool = False) -> BatchReport:
    """Plan every part into ``out_dir`` and write ``summary.csv`` / ``summary.json`` there.

    ``tools``: a list of ToolSpec, a tool file/folder path, or None (built-in catalogue).
    ``spacing``: sample spacing, mm (None: the part's default).
    ``part_kwargs``: load options for every part (density, material, unit, allow_assembly);
    ``manifest``: a CSV path or a ``read_manifest`` dict of per-part overrides.
    ``source``: the folder the parts were found in, so outputs mirror its sub-folders.
    ``time_limit_s``: seconds one part may take; a part that takes longer is an error row.
    ``per_solid``: plan each solid of a file as its own part, one grasp file and one row per solid
    (``file_names.solid_output``). ``progress(row)`` is called as each part is done (in completion
    order; with ``per_solid``, with the part's first row).
    """
    t_start = time.perf_counter()
    tool_list, tools_source = _tool_list(tools)
    tasks = _tasks(parts, tool_list, spacing, options, part_kwargs, manifest, time_limit_s, per_solid)
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    rows = _Rows(parts, output_paths(parts, out_dir, source), progress)
    if resume:
        tasks = rows.resume(tasks, tools_mtime(tools_source))
    run_tasks(tasks, rows.deliver, jobs=jobs, scheduler=scheduler)
    report = BatchReport(rows=rows.in_input_order(), tool_names=[t.name for t in tool_list], out_dir=out_dir,
                         seconds=time.perf_counter() - t_start)
    report.write_summaries()
    return report


def run_batch_from(source, out_dir, **kwargs) -> BatchReport:
    """``run_batch`` on the parts of a folder, list file or STEP file (see ``find_parts``)."""
    return run_batch(find_parts(source), out_dir, source=os.fspath(source), **kwargs)


def _tool_list(tools) -> tuple[list, str | None]:
    """The tools as a list of ToolSpec, and the file or folder they came from (None: the built-in
    catalogue, or a list given as it is), whose mtime ``--resume`` compares."""
    from cadgrasp.tools import load_tools

    if tools is None or isinstance(tools, (str, os.PathLike)):
        return list(load_tools(tools)), None if tools is None else os.fspath(tools)
    return list(tools), None


def _tasks(parts: list[str], tool_list: list, spacing, options, part_kwargs, manifest, time_limit_s,
           per_solid: bool) -> list[dict]:
    """One task per part, in input order (``task["index"]``), its load options the run's with the
    manifest's row over them. Every option is checked here, before any part is planned."""
    from cadgrasp.part.model import resolve_density
    from cadgrasp.families.planning import PlanOptions

    options = (options or PlanOptions()).validate()
    base_kwargs = dict(part_kwargs or {})
    resolve_density(base_kwargs.get("density"), base_kwargs.get("material"))  # a bad option fails now
    overrides = read_manifest(manifest) if isinstance(manifest, (str, os.PathLike)) else dict(manifest or {})
    return [{"index": i, "path": part, "tools": tool_list, "spacing": spacing, "options": options,
             "part_kwargs": {**base_kwargs, **overrides.get(path_key(part), {})}, "time_limit_s": time_limit_s,
             "per_solid": per_solid} for i, part in enumerate(parts)]


class _Rows:
    """The batch's rows while parts come back, one group per part (one row, or with ``per_solid``
    one per solid), and which part each grasp file written so far belongs to."""

    def __init__(self, parts: list[str], outputs: list[str], progress):
        self.outputs = outputs
        self.progress = progress
        self.groups = [[PartRow(path=p)] for p in parts]
        self.written: dict[str, str] = {}  # path_key(grasp file) -> its part, against clashes between parts

    def in_input_order(self) -> list[PartRow]:
        return [row for group in self.groups for row in group]

    def resume(self, tasks: list[dict], newer_than: float) -> list[dict]:
        """Keep the rows of the parts whose earlier grasp files are still current (``resume.kept_files``);
        the tasks left to plan."""
        left = []
        for task in tasks:
            files = kept_files(task, self.outputs[task["index"]], newer_than)
            if files is None:
                left.append(task)
                continue
            group = []
            for solid, path, document in files:
                row = row_from_document(PartRow(path=task["path"], output=path, solid=solid), document)
                row.resumed = True
                row.seconds = sum(document["meta"]["run"].get("timings_s", {}).values())
                group.append(row)
                self.written[path_key(path)] = task["path"]
            self._done(task, group)
        return left

    def deliver(self, task: dict, outcome: dict) -> None:
        """Write a planned part's grasp file(s) and fill its rows, or make it an error row
        (``outcome["error"]``, or a file another part already wrote)."""
        part, output, seconds = task["path"], self.outputs[task["index"]], outcome.get("seconds")
        files = _planned_files(outcome, output)
        clash = None if files is None else self._clash(files, part)
        if files is None or clash is not None:
            error = outcome["error"] if clash is None else \
                f"its grasp file would overwrite the one of {clash}; rename one of the parts"
            group, keep = [PartRow(path=part, seconds=seconds, error=error)], set()  # no file: no output
        else:
            group = [self._write(part, name, path, document, seconds) for name, path, document in files]
            keep = {path_key(path) for _, path, _ in files}
        self._remove_stale(task, output, keep)
        self._done(task, group)

    def _clash(self, files: list, part: str) -> str | None:
        """The other part that already wrote one of ``files``, if any."""
        return next((self.written[path_key(path)] for _, path, _ in files
                     if self.written.get(path_key(path), part) != part), None)

    def _write(self, part: str, solid: str | None, path: str, document: dict, seconds) -> PartRow:
        from cadgrasp.io.grasp_file import write_grasp_file

        os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
        write_grasp_file(document, path)
        self.written[path_key(path)] = part
        return row_from_document(PartRow(path=part, output=path, solid=solid, seconds=seconds), document)

    def _remove_stale(self, task: dict, output: str, keep: set[str]) -> None:
        """Remove this part's grasp files from an earlier run that this run did not write (``keep``:
        their ``path_key``); a consumer reading the folder must not pick up grasps for a part (or a
        solid) that no longer plans. Files another part wrote in this run are left alone."""
        part = task["path"]
        stale = [output] + (list(earlier_solid_files(output, part)) if task.get("per_solid") else [])
        for path in stale:
            if path_key(path) not in keep and os.path.exists(path) and self.written.get(path_key(path), part) == part:
                os.unlink(path)

    def _done(self, task: dict, group: list[PartRow]) -> None:
        self.groups[task["index"]] = group
        if self.progress:
            self.progress(group[0])


def _planned_files(outcome: dict, output: str) -> list | None:
    """``[(solid name or None, path, document)]`` of a worker's outcome (one document, or one per
    solid named by ``solid_output``); None for an error outcome."""
    planned = outcome.get("documents")
    if planned is None and "document" in outcome:
        planned = [(None, outcome["document"])]
    if planned is None:
        return None
    return [(name, output if name is None else solid_output(output, name), document) for name, document in planned]
