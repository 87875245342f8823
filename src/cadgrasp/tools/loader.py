"""Reading tool files: native or thesis-template format, one tool or a list, a file or a folder.

Every problem is reported with its file and JSON path, all of them at once, as one InputError.
"""
from __future__ import annotations

import difflib
import json
import os
import sys
import typing
from importlib import resources

from pydantic import BaseModel, ValidationError

from cadgrasp.core.errors import InputError
from cadgrasp.families.spec import FREE_TEXT_KEYS, ToolSpec
from cadgrasp.tools.registry import FAMILIES
from cadgrasp.families.template import MissingField, TemplateTool


def _json_path(prefix: str, loc) -> str:
    path = prefix
    for part in loc:
        path += f"[{part}]" if isinstance(part, int) else f".{part}"
    return path


def _submodel(annotation) -> type[BaseModel] | None:
    """The pydantic model an annotation holds (``Model``, ``Model | None``), if any."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = _submodel(arg)
        if found is not None:
            return found
    return None


def _known_keys(model: type[BaseModel], loc) -> list[str]:
    """The keys the object at ``loc`` (a path of keys below ``model``) declares."""
    for key in loc:
        field = model.model_fields.get(key) if isinstance(key, str) else None
        inner = _submodel(field.annotation) if field is not None else None
        if inner is None:
            return []
        model = inner
    return list(model.model_fields)


def _unknown_key(model: type[BaseModel], loc) -> str:
    """'unknown field' with the closest declared key of the same object, when one is close."""
    close = difflib.get_close_matches(str(loc[-1]), _known_keys(model, loc[:-1]), n=1, cutoff=0.6)
    return "unknown field" + (f"; did you mean `{close[0]}`?" if close else "")


def _problems(error: ValidationError, prefix: str, model: type[BaseModel]) -> list[str]:
    return [f"{_json_path(prefix, e['loc'])}: "
            f"{_unknown_key(model, e['loc']) if e['type'] == 'extra_forbidden' else e['msg']}"
            for e in error.errors()]


def parse_tool(entry, prefix: str = "$") -> ToolSpec:
    """One tool from a JSON object in either format. Raises ValueError with every problem found."""
    if not isinstance(entry, dict):
        raise ValueError(f"{prefix}: a tool must be a JSON object, got {type(entry).__name__}")
    kind = entry.get("type")
    if kind not in FAMILIES:
        known = ", ".join(sorted(FAMILIES))
        raise ValueError(f"{prefix}.type: unknown tool type {kind!r} (known: {known})")
    family = FAMILIES[kind]
    if _is_template_entry(entry):
        try:
            TemplateTool.model_validate(entry)
            fields = {**family.from_template(entry),
                      **{key: entry[key] for key in FREE_TEXT_KEYS if entry.get(key) is not None}}
        except ValidationError as error:
            raise ValueError("; ".join(_problems(error, prefix, TemplateTool))) from None
        except MissingField as error:
            raise ValueError(f"{prefix}.{error.path}: {error}") from None
    else:
        fields = entry
    try:
        return family.model_validate(fields)
    except ValidationError as error:
        raise ValueError("; ".join(_problems(error, prefix, family))) from None


def _is_template_entry(entry: dict) -> bool:
    """True for an entry in the thesis's layout: it has ``specification``, or an object under a key a
    typo away from it (so the error names the typo against the template's keys, not the native ones)."""
    objects = [key for key, value in entry.items() if isinstance(value, dict)]
    return "specification" in entry or bool(difflib.get_close_matches("specification", objects, n=1, cutoff=0.8))


def _leaves(value):
    if isinstance(value, dict):
        for item in value.values():
            yield from _leaves(item)
    elif isinstance(value, list):
        for item in value:
            yield from _leaves(item)
    else:
        yield value


def is_description_template(data) -> bool:
    """True for the thesis's ``example_tool.json``: template entries whose every value is a string
    describing the field ("Tool type ('suction', 'sponge', 'gripper')"), not a tool."""
    entries = data if isinstance(data, list) else [data]
    return bool(entries) and all(isinstance(e, dict) and isinstance(e.get("specification"), dict)
                                 and all(isinstance(v, str) for v in _leaves(e)) for e in entries)


#: Why a description template is not a tool file (the error alone, the warning in a folder).
TEMPLATE_ITSELF = "is the tool-file template itself (its values describe the fields), not a tool"


def parse_tools(data, source: str) -> list[ToolSpec]:
    if is_description_template(data):
        raise InputError(TEMPLATE_ITSELF + "; copy it and give each field a number", subject=source)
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
    with open(path, "rb") as handle:
        return json_of(handle.read(), path)


def json_of(content: bytes, source: str):
    """The JSON value of a tool file's ``content``; InputError naming ``source`` when it is none."""
    try:
        return json.loads(content.decode("utf-8"))
    except json.JSONDecodeError as error:
        raise InputError(f"is not valid JSON (line {error.lineno}, column {error.colno}: {error.msg})",
                         subject=source) from None
    except UnicodeDecodeError:
        raise InputError("is not a UTF-8 JSON text file", subject=source) from None


def builtin_catalogue() -> list[ToolSpec]:
    """The tools that ship with cadgrasp (``cadgrasp tools`` lists them)."""
    folder = resources.files("cadgrasp.tools") / "catalogue"
    tools = []
    for item in sorted(folder.iterdir(), key=lambda p: p.name):
        if item.name.endswith(".json"):
            tools.extend(parse_tools(json.loads(item.read_text(encoding="utf-8")), f"catalogue/{item.name}"))
    return tools


def _warn(message: str) -> None:
    print(f"cadgrasp: warning: {message}", file=sys.stderr)


def load_tools(path: str | os.PathLike | None = None, warn=_warn) -> list[ToolSpec]:
    """Tools from a file (one tool or a list) or a folder of such files; None gives the catalogue.

    In a folder, a description template (the thesis keeps ``example_tool.json`` beside its tools) is
    skipped with ``warn(message)``; given alone it is an error.
    """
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
            tools = _folder_tools([(os.path.join(path, name), _read_json) for name in files], path, warn)
        else:
            tools = parse_tools(_read_json(path), path)
    return unique_names(tools, path)


def tools_of_files(files: list[tuple[str, bytes]], folder: str | None = None, warn=_warn) -> list[ToolSpec]:
    """``load_tools`` of tool files given by content: ``[(source, content)]``, the sources as
    ``load_tools`` would name them; with ``folder``, they are the ``.json`` files of that folder
    (in order), else one file."""
    if folder is None:
        if len(files) != 1:
            raise InputError(f"expected one tool file, got {len(files)}")
        source, content = files[0]
        return unique_names(parse_tools(json_of(content, source), source), source)
    if not files:
        raise InputError("is a folder with no .json tool files", subject=folder)
    contents = dict(files)
    return unique_names(_folder_tools([(source, lambda file: json_of(contents[file], file)) for source, _ in files],
                                      folder, warn), folder)


def _folder_tools(files: list, folder: str, warn) -> list[ToolSpec]:
    """The tools of a folder's files, ``[(file, read)]`` with ``read(file)`` its JSON value: a
    description template skipped with ``warn``, every file's problems reported at once."""
    tools, problems = [], []
    for file, read in files:
        try:
            data = read(file)
            if is_description_template(data):
                warn(f"{file}: skipped: {TEMPLATE_ITSELF}")
                continue
            tools.extend(parse_tools(data, file))
        except InputError as error:
            problems.append(str(error))
    if problems:
        raise InputError("; ".join(problems))
    if not tools:
        raise InputError("is a folder with no tools (only the tool-file template)", subject=folder)
    return tools


def unique_names(tools: list[ToolSpec], source: str | None) -> list[ToolSpec]:
    """``tools``, checked to have unique names (InputError naming ``source`` otherwise)."""
    names = [t.name for t in tools]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise InputError(f"tool names must be unique; repeated: {', '.join(duplicates)}", subject=source)
    return tools
