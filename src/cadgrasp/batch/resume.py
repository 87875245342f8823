"""``--resume``: which grasp files of an earlier run may be kept instead of planning their part again.

A file is kept when it is newer than its part and the tool definition and was made with this run's
tools, density, spacing and options; with ``--per-solid``, only when every solid of the part has one.
"""
from __future__ import annotations

import glob
import json
import os

from cadgrasp.io.file_names import GRASPS_SUFFIX, solid_name_of
from cadgrasp.batch.inputs import path_key


def tools_mtime(tools_source) -> float:
    """Newest modification time (s since the epoch) of the tool definition: a file, a folder, or
    the built-in catalogue (``None``)."""
    from importlib import resources

    if tools_source is None:
        folder = resources.files("cadgrasp.tools") / "catalogue"
        paths = [os.fspath(p) for p in folder.iterdir()]
    elif os.path.isdir(tools_source):
        paths = [os.path.join(tools_source, f) for f in os.listdir(tools_source)] + [tools_source]
    else:
        paths = [tools_source]
    return max((os.path.getmtime(p) for p in paths if os.path.exists(p)), default=0.0)


def kept_files(task: dict, output: str, newer_than: float) -> list | None:
    """``[(solid name or None, path, document)]``: the grasp files of the task's part that may be
    kept (one file, or with ``task["per_solid"]`` one per solid), else None. ``newer_than``:
    ``tools_mtime`` of this run's tools."""
    part = task["path"]
    if task.get("per_solid"):
        return solid_files_current(output, part, newer_than, task)
    kept = still_current(output, part, newer_than, task)
    return None if kept is None else [(None, output, kept)]


def still_current(output: str, part: str, newer_than: float, task: dict) -> dict | None:
    """The existing grasp file, if it may be kept: newer than the part and the tools, and made with
    this run's tools, density and options (the mtimes alone miss ``--tools other.json``, a new
    manifest density or ``--safety 3``, which would otherwise be skipped silently)."""
    try:
        if os.path.getmtime(output) <= max(os.path.getmtime(part), newer_than):
            return None
        with open(output, encoding="utf-8") as handle:
            document = json.load(handle)
        return document if _made_like(document, task) else None
    except (OSError, ValueError, KeyError, TypeError):  # missing, half-foreign or unreadable: redo it
        return None


def _made_like(document: dict, task: dict) -> bool:
    """Whether the grasp file records the task's density, options, sample spacing and tools.
    Raises KeyError/TypeError on a file without cadgrasp's ``meta.run`` layout."""
    from cadgrasp.part.model import resolve_density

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
        return False
    if task["spacing"] is not None and abs(run["sample_spacing"] - task["spacing"]) > 1e-9:
        return False
    sets = document["point_sets"]
    return [sets[f"tool_{i}"]["tool"] for i in range(len(sets))] == [t.model_dump(mode="json") for t in task["tools"]]


def earlier_solid_files(output: str, part: str) -> dict[str, dict]:
    """The per-solid grasp files of ``part`` already beside ``output`` (``solid_output`` names,
    made from this part): path -> document."""
    found = {}
    pattern = glob.escape(output[:-len(GRASPS_SUFFIX)]) + "_*" + GRASPS_SUFFIX
    for path in sorted(glob.glob(pattern)):
        try:
            with open(path, encoding="utf-8") as handle:
                document = json.load(handle)
            if "solid" in document["meta"] and path_key(document["cad_file_path"]) == path_key(part):
                found[path] = document
        except (OSError, ValueError, KeyError, TypeError):
            continue
    return found


def solid_files_current(output: str, part: str, newer_than: float, task: dict) -> list | None:
    """``[(name, path, document)]`` in solid order when every solid of ``part`` has a grasp file that
    ``still_current`` keeps, else None."""
    found = []
    for path in earlier_solid_files(output, part):
        document = still_current(path, part, newer_than, task)
        if document is None:
            return None
        found.append((document["meta"]["solid"]["index"], solid_name_of(output, path), path, document))
    found.sort(key=lambda item: item[0])
    count = found[0][3]["meta"]["solid"]["count"] if found else 0
    if not found or [item[0] for item in found] != list(range(count)):
        return None
    return [(name, path, document) for _, name, path, document in found]
