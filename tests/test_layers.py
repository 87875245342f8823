"""The package's layers, read from its imports: a folder is a layer and imports only the layers below it.

``LAYERS`` lists the domain from the bottom up; a module may import its own layer and any layer
listed before it. ``runtime`` (child processes) imports nothing of cadgrasp but itself, and only
the application layers (``APPLICATION``) import it. ``OCP`` is imported in ``cad`` only. Imports
under ``if TYPE_CHECKING:`` are annotations, not dependencies, and are not counted.
"""
from __future__ import annotations

import ast
import pathlib
import sys

SRC = pathlib.Path(__file__).resolve().parents[1] / "src" / "cadgrasp"

#: Bottom up: each layer may import the ones before it.
LAYERS = ["core", "io", "cad", "part", "geometry", "sim", "families", "tools", "export", "planning", "cell",
          "viewer", "trials", "batch", "cli"]
#: Layers that run the domain in processes and so may import ``runtime``.
APPLICATION = {"batch", "cli"}
#: Modules at the package's top level, which belong to no layer.
TOP = {"__init__", "__main__"}

#: Imports that still cross a line, each to be removed (an empty table is the goal, and reached:
#: ``test_the_known_crossings_still_exist`` keeps it from growing back unnoticed).
KNOWN: set[tuple[str, str]] = set()


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def imports_of(path: pathlib.Path) -> list[tuple[str, int]]:
    """(imported module, line) for every import in ``path``, relative ones resolved."""
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    package = list(parts[:-1])
    tree = ast.parse(path.read_text())
    skip = _type_checking_lines(tree)
    found = []
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.append((module, node.lineno))
            if module == "cadgrasp":  # from cadgrasp import x: x is the layer
                found += [(f"cadgrasp.{alias.name}", node.lineno) for alias in node.names
                          if (SRC / alias.name).is_dir() or (SRC / f"{alias.name}.py").exists()]
    return found


def _modules():
    for path in sorted(SRC.rglob("*.py")):
        parts = path.relative_to(SRC.parent).with_suffix("").parts
        yield ".".join(parts), path


def crossings() -> set[tuple[str, str]]:
    """(importing module, imported module) for every import that crosses a line."""
    bad = set()
    for module, path in _modules():
        own = _layer(module)
        for imported, _ in imports_of(path):
            if imported.split(".")[0] == "OCP" and own != "cad":
                bad.add((module, imported))
            if not imported.startswith("cadgrasp.") or own in TOP:
                continue
            target = _layer(imported)
            if target in TOP or target == own:
                continue
            if own == "runtime" or (target == "runtime" and own not in APPLICATION):
                bad.add((module, imported))
            elif target != "runtime" and (own not in LAYERS or target not in LAYERS
                                          or LAYERS.index(target) > LAYERS.index(own)):
                bad.add((module, imported))
    return bad


def test_every_folder_is_a_known_layer():
    folders = {p.name for p in SRC.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert folders == set(LAYERS) | {"runtime"}


def test_no_import_crosses_a_line():
    assert crossings() - KNOWN == set()


def test_the_known_crossings_still_exist():
    """A crossing that is gone leaves the table, so the table only shrinks."""
    assert KNOWN - crossings() == set()


def test_the_check_sees_a_crossing(tmp_path, monkeypatch):
    """The check itself: a core module importing the planning layer is caught."""
    fake = tmp_path / "cadgrasp"
    (fake / "core").mkdir(parents=True)
    (fake / "planning").mkdir()
    for folder in ("core", "planning"):
        (fake / folder / "__init__.py").write_text("")
    (fake / "core" / "bad.py").write_text("from cadgrasp.planning import pipeline\n")
    (fake / "planning" / "good.py").write_text("from ..core import bad\n")
    monkeypatch.setattr(sys.modules[__name__], "SRC", fake)
    assert crossings() == {("cadgrasp.core.bad", "cadgrasp.planning")}
