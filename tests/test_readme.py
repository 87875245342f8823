"""The README's example numbers are what ``plan`` gives for the bundled example part."""
from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_table_script():
    spec = importlib.util.spec_from_file_location("readme_table", ROOT / "examples" / "readme_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_readme_example_table_is_what_plan_prints():
    script = _readme_table_script()
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    start, end = script.readme_block(text)
    shown, planned = text[start:end], script.example_table()
    assert shown == planned, "README.md is out of date: python examples/readme_table.py --write"
    # The table is the plan's own: one row per catalogue tool, a header and the summary line.
    from cadgrasp.tools import load_tools

    assert len(planned.splitlines()) == len(load_tools()) + 2
