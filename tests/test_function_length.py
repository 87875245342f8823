"""Functions read as named phases: none in src/ is longer than LIMIT lines, except the ones in KNOWN.

KNOWN holds the functions that were longer when this test came, each to be split; it may only shrink.
An entry that is gone (split, renamed) is fine; a new long function, or one that grows past the limit,
fails with its place and length.
"""
from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "cadgrasp"
#: Lines from a function's ``def`` to its last line (``end_lineno - lineno``).
LIMIT = 60
#: "path under src/cadgrasp:qualified name" of the functions still over the limit.
KNOWN: set[str] = set()  # every function the test first found over the limit is split


def function_lengths(tree: ast.AST, prefix: str = ""):
    """(qualified name, lines) of every function and method in ``tree``, nested ones as ``outer.inner``."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield prefix + node.name, node.end_lineno - node.lineno
            yield from function_lengths(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from function_lengths(node, f"{prefix}{node.name}.")
        else:
            yield from function_lengths(node, prefix)


def long_functions(root: Path = SRC, limit: int = LIMIT) -> dict[str, int]:
    """{"path:qualified name": lines} of every function under ``root`` longer than ``limit`` lines."""
    found = {}
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for name, lines in function_lengths(tree):
            if lines > limit:
                found[f"{path.relative_to(root).as_posix()}:{name}"] = lines
    return found


def test_no_new_function_over_the_limit():
    new = {name: lines for name, lines in long_functions().items() if name not in KNOWN}
    assert not new, (f"functions over {LIMIT} lines (split them into named phases): "
                     + ", ".join(f"src/cadgrasp/{name} ({lines} lines)" for name, lines in sorted(new.items())))


def test_the_measure_sees_methods_nested_functions_and_lengths(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(LIMIT))
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "m.py").write_text(
        f"def short():\n    return 1\n\n\ndef exactly():\n{body}\n\n\n"
        f"class C:\n    def method(self):\n        def inner():\n{body.replace('    ', '            ')}\n"
        f"            return 0\n        return inner\n", encoding="utf-8")
    # exactly() spans LIMIT lines after its def: at the limit, not over it; inner() is one longer.
    assert long_functions(tmp_path) == {"pkg/m.py:C.method": LIMIT + 3, "pkg/m.py:C.method.inner": LIMIT + 1}
