"""Tool families: one subpackage each, owning the family's spec, planner, thinning rule, verdict
wording, drawing and simulation adapter (see ``base.Family``). The rest of cadgrasp asks the family.

A family is one folder here and one line in ``BUILT_IN``; code outside cadgrasp may also
``register`` a Family at run time. Family modules are imported on first use, so a command that
needs only the tool specs does not load the planners.
"""
from __future__ import annotations

import importlib

from cadgrasp.families.base import DBSCAN, FOOTPRINT, Family

#: The registry: tool ``type`` -> the module whose ``FAMILY`` implements it.
BUILT_IN = {
    "suction": "cadgrasp.families.suction",
    "sponge": "cadgrasp.families.sponge",
    "gripper": "cadgrasp.families.gripper",
    "suction_array": "cadgrasp.families.suction_array",
}

_registered: dict[str, Family] = {}

__all__ = ["BUILT_IN", "DBSCAN", "FOOTPRINT", "Family", "all_families", "family", "register", "unregister"]


def register(new: Family) -> Family:
    """Add (or replace) a family under its ``name``."""
    _registered[new.name] = new
    return new


def unregister(name: str) -> None:
    """Remove a family added with ``register`` (a built-in one comes back on next use)."""
    _registered.pop(name, None)


def all_families() -> dict[str, Family]:
    """Every family by name: the built-in ones in ``BUILT_IN`` order, then the registered ones."""
    for name, module in BUILT_IN.items():
        if name not in _registered:
            _registered[name] = importlib.import_module(module).FAMILY
    ordered = {name: _registered[name] for name in BUILT_IN}
    return {**ordered, **_registered}


def family(name: str) -> Family:
    """The family of a tool ``type`` (KeyError when none has that name)."""
    if name not in _registered and name in BUILT_IN:
        return all_families()[name]
    return _registered[name]
