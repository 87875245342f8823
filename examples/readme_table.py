"""The README's example tool-selection table, made from what ``cadgrasp plan`` prints for the example part.

    python examples/readme_table.py            # print the table
    python examples/readme_table.py --write    # put it into README.md
    python examples/readme_table.py --check    # exit 1 when README.md shows something else

The part and options are the README's first command: ``cadgrasp plan examples/mounting_plate.step
--material aluminium`` with the built-in catalogue. The cells are the ones ``plan`` puts into its
tool-selection table (``cli.summary.selection_cells``), laid out as plain text; the block in the
README is the fenced one after the ``MARKER`` comment. ``tests/test_readme.py`` runs ``--check``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
README = HERE.parent / "README.md"
PART = HERE / "mounting_plate.step"
MATERIAL = "aluminium"
MARKER = "<!-- examples/readme_table.py writes the block below; tests/test_readme.py checks it -->"
_NUMERIC = {"grasps", "best safety factor", "best margin mm"}


def example_table() -> str:
    """The plain-text selection table and its summary line for the example part."""
    from cadgrasp.cli.summary import SELECTION_COLUMNS, selection_cells
    from cadgrasp.planning.pipeline import plan
    from cadgrasp.planning.selection import select_tools

    selection = select_tools(plan(str(PART), material=MATERIAL))
    rows = [SELECTION_COLUMNS, *selection_cells(selection)]
    widths = [max(len(row[i]) for row in rows) for i in range(len(SELECTION_COLUMNS))]
    lines = []
    for row in rows:
        cells = [cell.rjust(w) if name in _NUMERIC else cell.ljust(w)
                 for cell, w, name in zip(row, widths, SELECTION_COLUMNS)]
        lines.append("  ".join(cells).rstrip())
    return "\n".join(lines + [selection["summary"]])


def readme_block(text: str) -> tuple[int, int]:
    """Start and end offsets of the table inside the fenced block after the marker."""
    at = text.index(MARKER)
    start = text.index("```\n", at) + 4
    return start, text.index("\n```", start)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    action = parser.add_mutually_exclusive_group()
    action.add_argument("--write", action="store_true", help="replace the table in README.md")
    action.add_argument("--check", action="store_true", help="exit 1 if README.md differs")
    args = parser.parse_args()
    table = example_table()
    if not (args.write or args.check):
        print(table)
        return 0
    text = README.read_text(encoding="utf-8")
    start, end = readme_block(text)
    if args.write:
        README.write_text(text[:start] + table + text[end:], encoding="utf-8")
        return 0
    if text[start:end] != table:
        print("README.md's example table is out of date; run python examples/readme_table.py --write\n"
              f"README:\n{text[start:end]}\nplan:\n{table}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
