"""Writing and reading a grasp file (what ``cadgrasp plan`` writes): the one writer, and the one
reader for simulate, render, view and export.

A grasp file is checked before anything uses it: valid JSON, cadgrasp's layout, the published
schema (``io/grasps.schema.json``). Every problem is one InputError line naming the file and,
for a schema error, the JSON path. A file in the thesis's own layout (``point_sets`` whose entries
carry only the thesis's ``specifications``: no native ``tool`` block, no ranks or scores) is refused
with a line saying so: its specifications have no force rating, so neither a simulation nor a
ranking can be rebuilt from it.
"""
from __future__ import annotations

import json

from cadgrasp.core.errors import InputError
from cadgrasp.io.json_file import check_schema, load_json


def load_schema() -> dict:
    """The published JSON Schema of a grasp file (``io/grasps.schema.json``)."""
    from importlib import resources

    return json.loads((resources.files("cadgrasp.io") / "grasps.schema.json").read_text(encoding="utf-8"))


def grasp_json(document: dict) -> str:
    """A grasp document as the text of its file: JSON, one space of indent, no NaN, a final newline."""
    return json.dumps(document, indent=1, allow_nan=False) + "\n"


def write_grasp_file(document: dict, path: str) -> str:
    """Write a grasp document as its file's text (``grasp_json``) atomically: the file is there
    whole or not at all (``atomic.write_text_atomic``). Returns the path."""
    from cadgrasp.io.atomic import write_text_atomic

    return write_text_atomic(path, grasp_json(document), suffix=".json")


def _load(path: str):
    return load_json(path, "grasp file")


def thesis_layout(document) -> bool:
    """True for a file in the thesis's own layout: point sets with ``specifications`` and neither
    cadgrasp's ``tool`` block nor its ``tool_name``/``family``."""
    if not isinstance(document, dict) or "schema_version" in document:
        return False
    sets = document.get("point_sets")
    return isinstance(sets, dict) and bool(sets) and all(
        isinstance(e, dict) and "specifications" in e and "tool" not in e and "tool_name" not in e
        for e in sets.values())


def read_grasp_file(path: str, need_tools: bool = False) -> dict:
    """The grasp file as a dict, checked against the schema; InputError (one line) otherwise.

    ``need_tools``: every point set must carry its native ``tool`` block (what simulate runs).
    """
    path = str(path)
    document = _load(path)
    if thesis_layout(document):
        raise InputError("is in the thesis's own layout (point sets with only `specifications`: no native "
                         "`tool` block, no ranks or scores, no force rating); re-plan the part with "
                         "`cadgrasp plan` to get a file cadgrasp can use", subject=path)
    check_schema(document, load_schema(), "grasp file", path)
    if need_tools:
        missing = [key for key, entry in document["point_sets"].items() if not isinstance(entry.get("tool"), dict)]
        if missing:
            raise InputError(f"point set{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                             f"{'have' if len(missing) > 1 else 'has'} no native `tool` block (the tool's "
                             "size and force), which a simulation needs; re-plan the part with "
                             "`cadgrasp plan`", subject=path)
    return document
