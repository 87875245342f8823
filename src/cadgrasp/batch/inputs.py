"""Batch inputs: the parts of a folder, list file or STEP file, per-part manifest overrides, and
the grasp file each part is written to."""
from __future__ import annotations

import csv
import os

from cadgrasp.core.errors import InputError
from cadgrasp.io.file_names import GRASPS_SUFFIX, STEP_SUFFIXES

MANIFEST_COLUMNS = ("path", "material", "density", "unit")


def find_parts(source) -> list[str]:
    """The part paths of a folder (recursive, .step/.stp in any case, sorted), a list file (one path
    a line, ``#`` comments, relative to the list's folder) or a single STEP file."""
    source = os.fspath(source)
    if os.path.isdir(source):
        return _parts_in_folder(source)
    if not os.path.isfile(source):
        raise InputError("no such folder or file", subject=source)
    if source.lower().endswith(STEP_SUFFIXES):
        return [source]
    return _parts_in_list(source)


def _parts_in_folder(source: str) -> list[str]:
    found = []
    for folder, dirs, files in os.walk(source):
        dirs.sort()
        found += [os.path.join(folder, f) for f in files if f.lower().endswith(STEP_SUFFIXES)]
    # Sort whole relative paths, not walk order, so the order is the same on every file system.
    found.sort(key=lambda p: os.path.relpath(p, source).replace(os.sep, "/"))
    if not found:
        raise InputError("no .step / .stp files in this folder (searched recursively)", subject=source)
    return found


def _parts_in_list(source: str) -> list[str]:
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


def path_key(path: str) -> str:
    """One key per file whatever the spelling of its path (links, ``..``, case on Windows)."""
    return os.path.normcase(os.path.realpath(path))


def read_manifest(path) -> dict[str, dict]:
    """Per-part overrides from a CSV with columns path,material,density,unit (empty cell: the
    command-line value). Keys are ``path_key`` of the part paths; paths are relative to the
    manifest's folder. Values: ``{"material", "density" (kg/m^3)}`` and/or ``{"unit"}``."""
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
        part = row["path"] if os.path.isabs(row["path"]) else os.path.join(base, row["path"])
        overrides[path_key(part)] = _manifest_entry(row, where=f"{path}: line {line}")
    return overrides


def _manifest_entry(row: dict, where: str) -> dict:
    """One manifest row's overrides, its material or density checked now (not after an hour of
    other parts); ``where`` names the file and line in the error."""
    from cadgrasp.part.model import resolve_density

    entry = {}
    material, density = row.get("material") or None, row.get("density") or None
    try:
        if density is not None:
            density = float(density)
        resolve_density(density, material)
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
    return entry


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
        out = os.path.join(out_dir, stem + GRASPS_SUFFIX)
        key = os.path.normcase(os.path.abspath(out))
        if key in seen:
            # plate.step and plate.STP (or a part listed twice) would overwrite each other's file.
            raise InputError(f"{part} and {seen[key]} would both be written to {out}; rename one or "
                             "remove the duplicate")
        seen[key] = part
        outputs.append(out)
    return outputs
