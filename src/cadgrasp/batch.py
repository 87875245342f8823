"""Batch planning: every part of a folder or list, one grasp file each, plus a summary table.

    from cadgrasp.batch import find_parts, run_batch
    report = run_batch(find_parts("catalogue/"), "out/", tools="my_tools.json", jobs=4)
    print(report.counts, report.exit_code)

Parts are planned in worker processes (``concurrent.futures.ProcessPoolExecutor``) or on a Dask
cluster (``scheduler=ADDRESS``). A worker only plans and returns the JSON-ready document; the
calling process writes every file, so a remote worker needs to read the part files (shared
file system) but never to write into the output folder. A part that cannot be planned, for any
reason, becomes an error row; it never stops the batch. Rows come back in input order whatever
order the workers finish in, so two runs give the same summary (apart from seconds).
"""
from __future__ import annotations

import contextlib
import csv
import glob
import io
import json
import os
import re
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field

from . import __version__
from .atomic import write_text_atomic
from .errors import EXIT_SOME_FAILED, CadGraspError, InputError

STEP_SUFFIXES = (".step", ".stp")
_GRASPS_SUFFIX = "_grasps.json"
MANIFEST_COLUMNS = ("path", "material", "density", "unit")
SUMMARY_COLUMNS = ("path", "solid", "output", "status", "error", "mass_g", "samples", "seconds", "best_tool",
                   "qualifying_tools", "resumed")


# --------------------------------------------------------------------------- one part

def plan_document(part_path, tools, spacing: float | None = None, options=None, **part_kwargs):
    """Plan one part and build its grasp file: ``(result, selection, document)``.

    The one definition of "what ``plan`` writes", shared by ``cadgrasp plan`` and the batch
    workers, so a batch file is byte-for-byte what ``plan`` would write (up to the export time).
    """
    from .pipeline import plan

    return _documented(plan(part_path, tools, spacing=spacing, options=options, **part_kwargs))


def solid_documents(part_path, tools, spacing: float | None = None, options=None, **part_kwargs) -> list:
    """``plan_document`` for each solid of a multi-solid file as its own part (``--per-solid``):
    ``[(name, result, selection, document)]`` in file order, ``name`` from ``solid_file_names``."""
    from .pipeline import plan_solids

    part_kwargs.pop("allow_assembly", None)  # each solid is a part of its own, never an assembly
    results = plan_solids(part_path, tools, spacing=spacing, options=options, **part_kwargs)
    names = solid_file_names([result.part.solid for result in results])
    return [(name, *_documented(result)) for name, result in zip(names, results)]


def _documented(result) -> tuple:
    from .export import to_document
    from .reach import select_in_pose
    from .selection import select_tools

    selection = select_tools(result)
    pose_selections = [select_in_pose(result, selection, entry) for entry in result.poses or []]
    return result, selection, to_document(result, selection=selection, pose_selections=pose_selections)


#: Characters kept from a product name in a file name; every other run becomes one underscore.
_UNSAFE_IN_FILE_NAME = re.compile(r"[^A-Za-z0-9._-]+")
_MAX_NAME_CHARS = 64


def solid_file_names(solids) -> list[str]:
    """One file-name-safe name per solid (``part.SolidOrigin``): its product name, or ``solid_<k>``
    (k from 1) when it has none; a name several solids share gets ``_1``, ``_2``... in file order.
    Unique whatever the case of the letters, so no two grasp files collide on any file system."""
    base = []
    for solid in solids:
        safe = _UNSAFE_IN_FILE_NAME.sub("_", solid.name or "").strip("._-")[:_MAX_NAME_CHARS]
        base.append(safe or f"solid_{solid.index + 1}")
    counts: dict[str, int] = {}
    for name in base:
        counts[name.lower()] = counts.get(name.lower(), 0) + 1
    seen: dict[str, int] = {}
    names = []
    for name in base:
        if counts[name.lower()] > 1:
            seen[name.lower()] = seen.get(name.lower(), 0) + 1
            name = f"{name}_{seen[name.lower()]}"
        names.append(name)
    if len({n.lower() for n in names}) < len(names):  # a product named like another's numbered copy
        names = [f"solid_{solid.index + 1}_{name}" for solid, name in zip(solids, names)]
    return names


def solid_output(output: str, name: str) -> str:
    """``<stem>_grasps.json`` -> ``<stem>_<name>_grasps.json``: the grasp file of one solid."""
    return output[:-len(_GRASPS_SUFFIX)] + f"_{name}" + _GRASPS_SUFFIX


def _one_line(error: BaseException) -> str:
    text = str(error) if isinstance(error, (CadGraspError, OSError, ValueError)) else \
        f"internal error: {type(error).__name__}: {error}"
    return " ".join(text.split()) or type(error).__name__


def document_of(part_path, tools, spacing, options, part_kwargs: dict) -> dict:
    """Only the grasp document of ``plan_document`` (what a child process can send back)."""
    return plan_document(part_path, tools, spacing=spacing, options=options, **part_kwargs)[2]


def solid_documents_of(part_path, tools, spacing, options, part_kwargs: dict) -> list:
    """Only ``[(name, document)]`` of ``solid_documents`` (what a child process can send back)."""
    return [(name, document) for name, _, _, document in
            solid_documents(part_path, tools, spacing=spacing, options=options, **part_kwargs)]


def plan_task(task: dict) -> dict:
    """Worker entry point (top level so it pickles for processes and Dask).

    The part is planned in a child of the worker (``isolate.run_isolated``): a native crash or the
    time limit (``task["time_limit_s"]``) ends the child, and the worker goes on with the next part.
    Catches every Exception: a corrupt part, an assembly, a bug tripped by one odd part - each is
    that part's error, not the batch's. Returns ``{"document", "seconds"}`` (``{"documents": [(name,
    document)], "seconds"}`` for ``task["per_solid"]``) or ``{"error", "seconds"}``.
    """
    from .isolate import run_isolated

    t0 = time.perf_counter()
    try:
        if task.get("per_solid"):
            planned = run_isolated(solid_documents_of, task["path"], task["tools"], task["spacing"], task["options"],
                                   task["part_kwargs"], time_limit_s=task.get("time_limit_s"), subject=task["path"])
            return {"documents": planned, "seconds": time.perf_counter() - t0}
        document = run_isolated(document_of, task["path"], task["tools"], task["spacing"], task["options"],
                                task["part_kwargs"], time_limit_s=task.get("time_limit_s"), subject=task["path"])
    except Exception as error:  # noqa: BLE001 - see the docstring
        return {"error": _one_line(error), "seconds": time.perf_counter() - t0}
    return {"document": document, "seconds": time.perf_counter() - t0}


# --------------------------------------------------------------------------- inputs

def find_parts(source) -> list[str]:
    """The part paths of a folder (recursive, .step/.stp in any case, sorted), a list file (one path
    a line, ``#`` comments, relative to the list's folder) or a single STEP file."""
    source = os.fspath(source)
    if os.path.isdir(source):
        found = []
        for folder, dirs, files in os.walk(source):
            dirs.sort()
            found += [os.path.join(folder, f) for f in files if f.lower().endswith(STEP_SUFFIXES)]
        # Sort whole relative paths, not walk order, so the order is the same on every file system.
        found.sort(key=lambda p: os.path.relpath(p, source).replace(os.sep, "/"))
        if not found:
            raise InputError("no .step / .stp files in this folder (searched recursively)", subject=source)
        return found
    if not os.path.isfile(source):
        raise InputError("no such folder or file", subject=source)
    if source.lower().endswith(STEP_SUFFIXES):
        return [source]
    base = os.path.dirname(source)
    try:
        with open(source, encoding="utf-8-sig") as handle:
            lines = handle.read().splitlines()
    except UnicodeDecodeError:
        raise InputError("is neither a folder, a STEP file nor a text list of part paths", subject=source) from None
    parts = []
    for line in lines:
        line = line.split("#", 1)[0].strip()
        if line:
            parts.append(line if os.path.isabs(line) else os.path.join(base, line))
    if not parts:
        raise InputError("lists no part paths", subject=source)
    return parts


def _key(path: str) -> str:
    return os.path.normcase(os.path.realpath(path))


def read_manifest(path) -> dict[str, dict]:
    """Per-part overrides from a CSV with columns path,material,density,unit (empty cell: the
    command-line value). Keys are resolved part paths; paths are relative to the manifest's folder."""
    from .part import resolve_density

    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8-sig", newline="") as handle:
            rows = list(csv.DictReader(handle))
            columns = [c.strip() for c in (rows and rows[0].keys() or [])]
    except OSError as error:
        raise InputError(f"cannot read the manifest: {error.strerror}", subject=path) from None
    unknown = sorted(set(columns) - set(MANIFEST_COLUMNS))
    if "path" not in columns or unknown:
        # A misspelt column would silently plan every part in steel: refuse it instead.
        raise InputError(f"manifest columns must be {','.join(MANIFEST_COLUMNS)} (path required)"
                         + (f"; unknown: {', '.join(unknown)}" if unknown else ""), subject=path)
    base = os.path.dirname(path)
    overrides = {}
    for line, row in enumerate(rows, start=2):
        row = {k.strip(): (v or "").strip() for k, v in row.items() if k is not None}
        if not row["path"]:
            continue
        where = f"{path}: line {line}"
        entry = {}
        material, density = row.get("material") or None, row.get("density") or None
        try:
            if density is not None:
                density = float(density)
            resolve_density(density, material)  # fail now, not after an hour of other parts
        except ValueError:
            raise InputError(f"density {row['density']!r} is not a number", subject=where) from None
        except InputError as error:
            raise InputError(error.message.replace("--density or --material", "density or material"),
                             subject=where) from None
        if material is not None or density is not None:
            # A row's material replaces the command line's density and vice versa.
            entry.update(material=material, density=density)
        if row.get("unit"):
            entry["unit"] = row["unit"]
        part = row["path"] if os.path.isabs(row["path"]) else os.path.join(base, row["path"])
        overrides[_key(part)] = entry
    return overrides


def output_paths(parts: list[str], out_dir: str, source: str | None = None) -> list[str]:
    """``OUT/<sub-folders>/<stem>_grasps.json``, mirroring the parts' folders below the input folder
    (or below the list's common folder) so two ``bracket.step`` in different folders do not clash."""
    if source is not None and os.path.isdir(source):
        root = source
    else:
        folders = [os.path.dirname(os.path.abspath(p)) for p in parts]
        try:
            root = os.path.commonpath(folders)
        except ValueError:  # different drives: no common folder, fall back to flat names
            root = None
    outputs, seen = [], {}
    for part in parts:
        rel = os.path.relpath(os.path.abspath(part), os.path.abspath(root)) if root else os.path.basename(part)
        stem, _ = os.path.splitext(rel)
        out = os.path.join(out_dir, stem + _GRASPS_SUFFIX)
        key = os.path.normcase(os.path.abspath(out))
        if key in seen:
            # plate.step and plate.STP (or a part listed twice) would overwrite each other's file.
            raise InputError(f"{part} and {seen[key]} would both be written to {out}; rename one or "
                             "remove the duplicate")
        seen[key] = part
        outputs.append(out)
    return outputs


# --------------------------------------------------------------------------- resume

def _tools_mtime(tools_source) -> float:
    """Newest modification time of the tool definition (file, folder, or the built-in catalogue)."""
    from importlib import resources

    if tools_source is None:
        folder = resources.files("cadgrasp.tools") / "catalogue"
        paths = [os.fspath(p) for p in folder.iterdir()]
    elif os.path.isdir(tools_source):
        paths = [os.path.join(tools_source, f) for f in os.listdir(tools_source)] + [tools_source]
    else:
        paths = [tools_source]
    return max((os.path.getmtime(p) for p in paths if os.path.exists(p)), default=0.0)


def _still_current(output: str, part: str, tools_mtime: float, task: dict) -> dict | None:
    """The existing grasp file, if it may be kept: newer than the part and the tools, and made with
    this run's tools, density and options (the mtimes alone miss ``--tools other.json``, a new
    manifest density or ``--safety 3``, which would otherwise be skipped silently)."""
    from .part import resolve_density

    try:
        if os.path.getmtime(output) <= max(os.path.getmtime(part), tools_mtime):
            return None
        with open(output, encoding="utf-8") as handle:
            document = json.load(handle)
        meta, run = document["meta"], document["meta"]["run"]
        options = task["options"]
        kwargs = task["part_kwargs"]
        wanted = {"density": resolve_density(kwargs.get("density"), kwargs.get("material")),
                  "height_map_resolution": options.resolution_mm, "safety_factor": options.safety_factor,
                  "acceleration": options.acceleration, "clustered": options.cluster,
                  "margin_cap": options.margin_cap_mm, "pre_grasp_distance": options.approach_mm,
                  "retreat_distance": options.retreat_mm}
        found = {"density": meta["density"], **{k: run[k] for k in wanted if k != "density"}}
        if found != wanted:
            return None
        if task["spacing"] is not None and abs(run["sample_spacing"] - task["spacing"]) > 1e-9:
            return None
        sets = document["point_sets"]
        if [sets[f"tool_{i}"]["tool"] for i in range(len(sets))] != \
                [t.model_dump(mode="json") for t in task["tools"]]:
            return None
        return document
    except (OSError, ValueError, KeyError, TypeError):  # missing, half-foreign or unreadable: redo it
        return None


def _earlier_solid_files(output: str, part: str) -> dict[str, dict]:
    """The per-solid grasp files of ``part`` already beside ``output`` (``solid_output`` names,
    made from this part): path -> document."""
    found = {}
    pattern = glob.escape(output[:-len(_GRASPS_SUFFIX)]) + "_*" + _GRASPS_SUFFIX
    for path in sorted(glob.glob(pattern)):
        try:
            with open(path, encoding="utf-8") as handle:
                document = json.load(handle)
            if "solid" in document["meta"] and _key(document["cad_file_path"]) == _key(part):
                found[path] = document
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return found


def _solid_files_current(output: str, part: str, tools_mtime: float, task: dict) -> list | None:
    """``[(name, path, document)]`` in solid order when every solid of ``part`` has a grasp file that
    ``_still_current`` keeps, else None."""
    found = []
    for path in _earlier_solid_files(output, part):
        document = _still_current(path, part, tools_mtime, task)
        if document is None:
            return None
        stem = os.path.basename(output)[:-len(_GRASPS_SUFFIX)]
        name = os.path.basename(path)[len(stem) + 1:-len(_GRASPS_SUFFIX)]  # solid_output's inverse
        found.append((document["meta"]["solid"]["index"], name, path, document))
    found.sort(key=lambda item: item[0])
    count = found[0][3]["meta"]["solid"]["count"] if found else 0
    if not found or [item[0] for item in found] != list(range(count)):
        return None
    return [(name, path, document) for _, name, path, document in found]


# --------------------------------------------------------------------------- rows and summaries

@dataclass
class PartRow:
    path: str
    output: str
    solid: str | None = None         # --per-solid: the solid's name in its file name (one row each)
    status: str = "error"            # "ok" or "error"
    error: str | None = None         # one line
    mass_g: float | None = None
    samples: int | None = None
    seconds: float | None = None     # this run's wall time in the worker; for a resumed part, the
                                     # planning time recorded in its grasp file
    best_tool: str | None = None
    qualifying_tools: int | None = None
    resumed: bool = False
    grasps: dict = field(default_factory=dict)   # tool name -> number of grasps


def row_from_document(row: PartRow, document: dict) -> PartRow:
    """Fill a row from a grasp file, so fresh and resumed parts are summarised by the same code."""
    meta, selection = document["meta"], document.get("tool_selection") or {}
    row.status, row.error = "ok", None
    row.mass_g = meta["mass"]
    row.samples = meta["run"]["n_samples"]
    row.best_tool = selection.get("recommended")
    row.qualifying_tools = sum(1 for t in selection.get("tools", []) if t["verdict"] == "qualifies")
    row.grasps = {s["tool_name"]: s["n_points"] for s in document["point_sets"].values()}
    return row


@dataclass
class BatchReport:
    rows: list[PartRow]
    tool_names: list[str]
    out_dir: str
    seconds: float = 0.0

    @property
    def counts(self) -> dict:
        ok = sum(r.status == "ok" for r in self.rows)
        return {"parts": len(self.rows), "ok": ok, "error": len(self.rows) - ok,
                "resumed": sum(r.resumed for r in self.rows)}

    @property
    def exit_code(self) -> int:
        return 0 if all(r.status == "ok" for r in self.rows) else EXIT_SOME_FAILED

    def summary_csv(self) -> str:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        # One column per tool (tool order of the tool file) so a spreadsheet can filter on it.
        writer.writerow([*SUMMARY_COLUMNS, *(f"grasps: {name}" for name in self.tool_names)])
        for row in self.rows:
            values = asdict(row)
            cells = ["" if values[c] is None else
                     (f"{values[c]:.3f}" if isinstance(values[c], float) else values[c]) for c in SUMMARY_COLUMNS]
            writer.writerow([*cells, *(row.grasps.get(name, "") for name in self.tool_names)])
        return buffer.getvalue()

    def summary_document(self) -> dict:
        return {"generator": f"cadgrasp {__version__}", "counts": self.counts, "tools": self.tool_names,
                "seconds": round(self.seconds, 3), "parts": [asdict(r) for r in self.rows]}

    def write_summaries(self) -> tuple[str, str]:
        csv_path = os.path.join(self.out_dir, "summary.csv")
        json_path = os.path.join(self.out_dir, "summary.json")
        write_text_atomic(csv_path, self.summary_csv(), suffix=".csv")
        write_text_atomic(json_path, json.dumps(self.summary_document(), indent=1, allow_nan=False) + "\n",
                          suffix=".json")
        return csv_path, json_path


# --------------------------------------------------------------------------- executors

def _process_context():
    import multiprocessing

    # Not fork: the caller may have threads running (rich's progress refresh, Embree's pool),
    # and a forked child can inherit a lock one of them held.
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    # The fork server imports OpenCASCADE and the planners once (seconds); every worker forked from
    # it starts with them loaded, which matters for the one-part pools that isolate a crash.
    context.set_forkserver_preload(["cadgrasp.pipeline", "cadgrasp.selection", "cadgrasp.export",
                                    "cadgrasp.cad.handle"])
    return context


def _ignore_interrupts() -> None:
    """Pool workers leave Ctrl-C to the batch process (no traceback per worker); the per-part child
    each one forks takes it again (``isolate``), so the part being planned stops and cleans up."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def _interruptible(pool: ProcessPoolExecutor):
    """The pool, shut down at once on Ctrl-C: queued parts dropped, the workers (which ignore the
    interrupt) killed, instead of waiting for every part in flight to finish."""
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


def _run_local(tasks: list[dict], jobs: int, deliver, worker=plan_task) -> None:
    """Plan ``tasks`` on ``jobs`` processes; ``deliver(task, outcome)`` as each finishes.

    At most 2 x jobs parts are in flight, so a crash (OpenCASCADE can segfault on a malformed
    file, which kills the worker and breaks the whole pool) only loses those. They are then
    re-planned one per fresh process, which pins the crash on the part that caused it; the rest
    of the batch continues on a new pool. ``worker`` is replaceable for tests only.
    """
    context = _process_context()
    pending = deque(tasks)
    while pending:
        suspects = []
        with _interruptible(ProcessPoolExecutor(max_workers=jobs, mp_context=context,
                                                initializer=_ignore_interrupts)) as pool:
            in_flight = {}
            while (pending or in_flight) and not suspects:
                while pending and len(in_flight) < 2 * jobs:
                    task = pending.popleft()
                    in_flight[pool.submit(worker, task)] = task
                done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for future in done:
                    task = in_flight.pop(future)
                    try:
                        deliver(task, future.result())
                    except BrokenProcessPool:
                        suspects.append(task)
                if suspects:  # the pool is dead: every part still in it failed with it
                    for future, task in in_flight.items():
                        try:
                            deliver(task, future.result())
                        except BrokenProcessPool:
                            suspects.append(task)
        for task in sorted(suspects, key=lambda t: t["index"]):
            with _interruptible(ProcessPoolExecutor(max_workers=1, mp_context=context,
                                                    initializer=_ignore_interrupts)) as solo:
                try:
                    deliver(task, solo.submit(worker, task).result())
                except BrokenProcessPool:
                    deliver(task, {"error": "the worker process crashed while planning this part "
                                            "(OpenCASCADE or a native library aborted)", "seconds": None})


def _run_dask(tasks: list[dict], scheduler, deliver) -> None:
    """Plan ``tasks`` on a Dask cluster: ``scheduler`` is an address or a ``distributed.Client``."""
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise InputError('--scheduler needs Dask: pip install "cadgrasp[batch]"') from None
    if isinstance(scheduler, Client):
        client = scheduler
    else:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError) as error:  # a wrong address is the user's to fix, not a bug
            raise InputError(f"cannot reach the Dask scheduler: {_one_line(error)}", subject=scheduler) from None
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
                outcome = {"error": f"the cluster could not plan this part: {_one_line(error)}", "seconds": None}
            deliver(task, outcome)
            future.release()  # drop the document from worker memory now it is here
    finally:
        if client is not scheduler:
            client.close()


def _plan_dask_task(task: dict, tools) -> dict:
    return plan_task({**task, "tools": tools})


def default_jobs() -> int:
    try:
        return len(os.sched_getaffinity(0))  # the CPUs this process may use (containers, taskset)
    except AttributeError:
        return os.cpu_count() or 1


# --------------------------------------------------------------------------- the batch

def run_batch(parts: list[str], out_dir, tools=None, spacing: float | None = None, options=None,
              part_kwargs: dict | None = None, manifest=None, jobs: int | None = None, scheduler=None,
              resume: bool = False, source: str | None = None, progress=None,
              time_limit_s: float | None = None, per_solid: bool = False) -> BatchReport:
    """Plan every part into ``out_dir`` and write ``summary.csv`` / ``summary.json`` there.

    ``tools``: a list of ToolSpec, a tool file/folder path, or None (built-in catalogue).
    ``part_kwargs``: load options for every part (density, material, unit, allow_assembly);
    ``manifest``: a CSV path or a ``read_manifest`` dict of per-part overrides.
    ``source``: the folder the parts were found in, so outputs mirror its sub-folders.
    ``time_limit_s``: seconds one part may take; a part that takes longer is an error row.
    ``per_solid``: plan each solid of a file as its own part, one grasp file and one row per solid
    (``solid_output``). ``progress(row)`` is called as each part is done (in completion order;
    with ``per_solid``, with the part's first row).
    """
    from .export import write_json
    from .part import resolve_density
    from .planners.base import PlanOptions
    from .tools import load_tools

    t_start = time.perf_counter()
    tools_source = tools if isinstance(tools, (str, os.PathLike)) or tools is None else None
    tool_list = list(load_tools(tools) if tools_source is not None or tools is None else tools)
    options = (options or PlanOptions()).validate()
    base_kwargs = dict(part_kwargs or {})
    resolve_density(base_kwargs.get("density"), base_kwargs.get("material"))  # a bad option fails now
    overrides = read_manifest(manifest) if isinstance(manifest, (str, os.PathLike)) else dict(manifest or {})
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    outputs = output_paths(parts, out_dir, source)
    tools_mtime = _tools_mtime(os.fspath(tools_source) if tools_source is not None else None) if resume else 0.0

    # One group of rows per part: one row, or with per_solid one row per solid once it is planned.
    groups = [[PartRow(path=p, output=o)] for p, o in zip(parts, outputs)]
    written: dict[str, str] = {}  # grasp file -> the part it belongs to, against clashes between parts
    tasks = []
    for i, (part, output) in enumerate(zip(parts, outputs)):
        task = {"index": i, "path": part, "tools": tool_list, "spacing": spacing, "options": options,
                "part_kwargs": {**base_kwargs, **overrides.get(_key(part), {})}, "time_limit_s": time_limit_s,
                "per_solid": per_solid}
        if per_solid:
            previous = _solid_files_current(output, part, tools_mtime, task) if resume else None
        else:
            kept = _still_current(output, part, tools_mtime, task) if resume else None
            previous = None if kept is None else [(None, output, kept)]
        if previous is not None:
            groups[i] = []
            for solid_name, path, document in previous:
                row = row_from_document(PartRow(path=part, output=path, solid=solid_name), document)
                row.resumed = True
                row.seconds = sum(document["meta"]["run"].get("timings_s", {}).values())
                groups[i].append(row)
                written[_key(path)] = part
            if progress:
                progress(groups[i][0])
        else:
            tasks.append(task)

    def deliver(task: dict, outcome: dict) -> None:
        part, output = task["path"], outputs[task["index"]]
        row = PartRow(path=part, output=output, seconds=outcome.get("seconds"))
        group = [row]
        planned = outcome.get("documents")
        if planned is None and "document" in outcome:
            planned = [(None, outcome["document"])]
        if planned is not None:
            files = [(name, output if name is None else solid_output(output, name), document)
                     for name, document in planned]
            clash = next((written[_key(path)] for _, path, _ in files
                          if written.get(_key(path), part) != part), None)
            if clash is not None:
                planned = None
                row.error = f"its grasp file would overwrite the one of {clash}; rename one of the parts"
        if planned is not None:
            group = []
            for name, path, document in files:
                os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
                write_json(document, path)
                written[_key(path)] = part
                group.append(row_from_document(PartRow(path=part, output=path, solid=name,
                                                       seconds=outcome.get("seconds")), document))
            keep = {_key(path) for _, path, _ in files}
        else:
            row.error = row.error or outcome["error"]
            keep = set()
        # A grasp file left from an earlier run would contradict this run's rows; a consumer reading
        # the folder must not pick up grasps for a part (or a solid) that no longer plans.
        stale = [output] + (list(_earlier_solid_files(output, part)) if task.get("per_solid") else [])
        for path in stale:
            if _key(path) not in keep and os.path.exists(path) and written.get(_key(path), part) == part:
                os.unlink(path)
        groups[task["index"]] = group
        if progress:
            progress(group[0])

    if tasks:
        if scheduler is not None:
            _run_dask(tasks, scheduler, deliver)
        else:
            _run_local(tasks, max(1, min(jobs or default_jobs(), len(tasks))), deliver)
    report = BatchReport(rows=[row for group in groups for row in group], tool_names=[t.name for t in tool_list],
                         out_dir=out_dir, seconds=time.perf_counter() - t_start)
    report.write_summaries()
    return report


def run_batch_from(source, out_dir, **kwargs) -> BatchReport:
    """``run_batch`` on the parts of a folder, list file or STEP file (see ``find_parts``)."""
    return run_batch(find_parts(source), out_dir, source=os.fspath(source), **kwargs)
