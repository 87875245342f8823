"""File names: which files are STEP parts, and what their grasp files are called (``<stem>_grasps.json``
for a part, ``<stem>_<solid>_grasps.json`` for each solid of a multi-solid file with ``--per-solid``);
the one place ``plan``, ``batch``, ``--resume``, ``simulate`` and the STEP reader take them from.
"""
from __future__ import annotations

import os
import re

STEP_SUFFIXES = (".step", ".stp")   # compared with the lower-cased name
GRASPS_SUFFIX = "_grasps.json"

#: Characters kept from a product name in a file name; every other run becomes one underscore.
_UNSAFE_IN_FILE_NAME = re.compile(r"[^A-Za-z0-9._-]+")
_MAX_NAME_CHARS = 64


def grasps_path(part_path: str) -> str:
    """``PART.step`` -> ``PART_grasps.json`` (same folder): the grasp file of a part."""
    stem, _ = os.path.splitext(part_path)
    return stem + GRASPS_SUFFIX


def solid_output(output: str, name: str) -> str:
    """``<stem>_grasps.json`` -> ``<stem>_<name>_grasps.json``: the grasp file of one solid."""
    return output[:-len(GRASPS_SUFFIX)] + f"_{name}" + GRASPS_SUFFIX


def solid_name_of(output: str, path: str) -> str:
    """The solid name in ``path``, a ``solid_output(output, name)`` file: ``solid_output``'s inverse."""
    stem = os.path.basename(output)[:-len(GRASPS_SUFFIX)]
    return os.path.basename(path)[len(stem) + 1:-len(GRASPS_SUFFIX)]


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
