"""Reading tool files: native or thesis-template format, one tool or a list, a file or a folder.

Every problem is reported with its file and JSON path, all of them at once, as one InputError.
"""
from __future__ import annotations

import json
import os
from importlib import resources

from pydantic import ValidationError

from ..errors import InputError
from .base import ToolSpec
from .registry import FAMILIES
from .template import MissingField, TemplateTool


def _json_path(prefix: str, loc) -> str:
    path = prefix
    for part in loc:
        path += f"[{part}]" if isinstance(part, int) else f".{part}"
    return path


def _problems(error: ValidationError, prefix: str) -> list[str]:
    return [f"{_json_path(prefix, e['loc'])}: {e['msg']}" for e in error.errors()]


def parse_tool(entry, prefix: str = "$") -> ToolSpec:
    """One tool from a JSON object in either format. Raises ValueError with every problem found."""
    if not isinstance(entry, dict):
        raise ValueError(f"{prefix}: a tool must be a JSON object, got {type(entry).__name__}")
    kind = entry.get("type")
    if kind not in FAMILIES:
        known = ", ".join(sorted(FAMILIES))
        raise ValueError(f"{prefix}.type: unknown tool type {kind!r} (known: {known})")
    family = FAMILIES[kind]
    if "specification" in entry:
        try:
            TemplateTool.model_validate(entry)
            fields = family.from_template(entry)
        except ValidationError as error:
            raise ValueError("; ".join(_problems(error, prefix))) from None
        except MissingField as error:
            raise ValueError(f"{prefix}.{error.path}: {error}") from None
    else:
        fields = entry
    try:
        return family.model_validate(fields)
    except ValidationError as error:
        raise ValueError("; ".join(_problems(error, prefix))) from None


def parse_tools(data, source: str) -> list[ToolSpec]:
    entries, prefix = (data, "$") if isinstance(data, list) else ([data], None)
    if not entries:
        raise InputError("holds an empty list of tools", subject=source)
    tools, problems = [], []
    for i, entry in enumerate(entries):
        try:
            tools.append(parse_tool(entry, f"$[{i}]" if prefix else "$"))
        except ValueError as error:
            problems.append(str(error))
    if problems:
        raise InputError("invalid tool file: " + "; ".join(problems), subject=source)
    return tools


def _read_json(path: str):
    try:
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    except json.JSONDecodeError as error:
        raise InputError(f"is not valid JSON (line {error.lineno}, column {error.colno}: {error.msg})",
                         subject=path) from None
    except UnicodeDecodeError:
        raise InputError("is not a UTF-8 JSON text file", subject=path) from None


def builtin_catalogue() -> list[ToolSpec]:
    """The tools that ship with cadgrasp (``cadgrasp tools`` lists them)."""
    folder = resources.files("cadgrasp.tools") / "catalogue"
    tools = []
    for item in sorted(folder.iterdir(), key=lambda p: p.name):
        if item.name.endswith(".json"):
            tools.extend(parse_tools(json.loads(item.read_text(encoding="utf-8")), f"catalogue/{item.name}"))
    return tools


def load_tools(path: str | os.PathLike | None = None) -> list[ToolSpec]:
    """Tools from a file (one tool or a list) or a folder of such files; None gives the catalogue."""
    if path is None:
        tools = builtin_catalogue()
    else:
        path = os.fspath(path)
        if not os.path.exists(path):
            raise InputError("tool file not found", subject=path)
        if os.path.isdir(path):
            files = sorted(f for f in os.listdir(path) if f.lower().endswith(".json"))
            if not files:
                raise InputError("is a folder with no .json tool files", subject=path)
            tools, problems = [], []
            for name in files:
                try:
                    tools.extend(parse_tools(_read_json(os.path.join(path, name)), os.path.join(path, name)))
                except InputError as error:
                    problems.append(str(error))
            if problems:
                raise InputError("; ".join(problems))
        else:
            tools = parse_tools(_read_json(path), path)
    names = [t.name for t in tools]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise InputError(f"tool names must be unique; repeated: {', '.join(duplicates)}",
                         subject=None if path is None else os.fspath(path))
    return tools
