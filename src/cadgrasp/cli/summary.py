"""What ``cadgrasp plan`` prints for a part: its grasps per tool, the tool selection, the resting poses.

Two layouts. The compact one fits 80 columns: short columns whose cells never wrap (a tool name
wraps only when nothing else fits), with the rejection counts and the verdicts' reasons as
lines below each table, wrapped between their clauses. The wide one (``--wide``, and the default on
terminals of ``WIDE_COLUMNS`` or more) puts everything into the tables.
"""
from __future__ import annotations

import re
import sys

import numpy as np

from cadgrasp.cli.common import WIDE_COLUMNS
from cadgrasp.core.numbers import clean

#: Indent of a wrapped line's continuation.
INDENT = "    "
#: Poses the summary describes (the file lists them all).
SHOWN_POSES = 3

SELECTION_COLUMNS = ("rank", "tool", "grasps", "best safety factor", "best margin mm", "verdict")


def wrap(pieces: list[str], width: int, first: str = "", indent: str = INDENT) -> list[str]:
    """``pieces`` (each ends with its own separator, e.g. ``", "``) joined into lines of at most
    ``width`` characters, broken only between pieces; continuation lines start with ``indent``.
    A piece longer than a line stands alone on its line."""
    lines, line = [], first
    for piece in pieces:
        if line.strip() and len(line + piece.rstrip()) > width:
            lines.append(line.rstrip())
            line, piece = indent, piece.lstrip()
        line += piece
    lines.append(line.rstrip())
    return lines


def _print_lines(console, lines: list[str]) -> None:
    for line in lines:
        console.print(line, overflow="ignore", crop=False, soft_wrap=True)


def _joined(clauses: list[str], separator: str = ", ") -> list[str]:
    return [c + separator for c in clauses[:-1]] + clauses[-1:]


def _cell(value, fmt: str, none: str = "-") -> str:
    if value is None:
        return none
    return format(value if isinstance(value, (int, np.integer)) else clean(value), fmt)


def print_summary(result, output: str, selection: dict | None = None, document: dict | None = None,
                  console=None, wide: bool | None = None) -> None:
    """The part, its grasps per tool, the selection and the poses. ``wide`` None: from the console's
    width (``WIDE_COLUMNS``)."""
    from rich.console import Console

    console = console or Console(file=sys.stdout, highlight=False)
    wide = console.width >= WIDE_COLUMNS if wide is None else wide
    for warning in result.part.warnings:
        _print_lines(console, wrap(_joined(f"warning: {warning}".split(", ")), console.width))
    _print_lines(console, wrap(_joined(_part_clauses(result)), console.width))
    print_grasps(console, result.grasp_sets, wide)
    if selection is not None:
        print_selection(console, selection, wide)
    if document is not None and document.get("poses") is not None:
        print_poses(console, document)
    timing = [f"{k} {v:.2f} s" for k, v in result.timings.items()]
    pieces = _joined([" (" + timing[0]] + timing[1:-1] + [timing[-1] + ")"]) if len(timing) > 1 else \
        [f" ({timing[0]})"] if timing else []
    _print_lines(console, wrap(pieces, console.width, first=f"wrote {output}"))


def _part_clauses(result) -> list[str]:
    part = result.part
    which = part.path if part.solid is None else \
        f"{part.path} solid {part.solid.index + 1} of {part.solid.count}" + \
        (f" ({part.solid.name})" if part.solid.name else "")
    size = " x ".join(f"{clean(v):.1f}" for v in part.extent)
    return [f"{which}: {size} mm", f"{part.mass:.1f} g",
            f"{len(result.samples)} samples at {result.samples.spacing:.2f} mm"]


def _table(*headers: str, title: str | None = None):
    """A table whose cells do not wrap, but for the tool's name (when nothing else fits) and the
    last column of a wide table (rejection counts, verdicts with their reasons)."""
    from rich.table import Table

    table = Table(title=title)
    for header in headers:
        table.add_column(header, no_wrap=header not in ("tool", "verdict", "rejected (samples)"))
    return table


def print_grasps(console, grasp_sets, wide: bool) -> None:
    """Per tool: grasps, best score and peel torque; the samples each filter removed (a column when
    wide, else lines below the table)."""
    headers = ("tool", "family", "grasps", "best score", "best N*m")
    table = _table(*headers, *(("rejected (samples)",) if wide else ()))
    below = []
    for grasp_set in grasp_sets:
        counts = [f"{k} {v}" for k, v in sorted(grasp_set.rejected.items()) if v]
        best = (_cell(grasp_set.score[0], ".3f"), _cell(grasp_set.torque_nm[0], ".3g")) if len(grasp_set) \
            else ("-", "-")
        cells = [grasp_set.tool.name, grasp_set.tool.family, str(len(grasp_set)), *best]
        table.add_row(*cells, *((", ".join(counts),) if wide else ()))
        if counts and not wide:
            below.extend(wrap(_joined(counts), console.width, first=f"  {grasp_set.tool.name}: "))
    console.print(table)
    if below:
        console.print("samples rejected, per filter:")
        _print_lines(console, below)


def selection_cells(selection: dict) -> list[tuple[str, ...]]:
    """The tool-selection table as text cells (one tuple of ``SELECTION_COLUMNS`` per tool):
    qualifying tools ranked first, then each rejected tool with its reason."""
    rows = []
    for row in selection["tools"]:
        if row["best_force_safety_factor"] is None and row["grasps"]:
            sf = "not rated"
        else:
            sf = _cell(row["best_force_safety_factor"], ".2f")
        verdict = row["verdict"] if row["reason"] is None else f"{row['verdict']}: {row['reason']}"
        rows.append((_cell(row["rank"], "d"), row["tool"], str(row["grasps"]), sf,
                     _cell(row["best_margin_mm"], ".1f"), verdict))
    return rows


def print_selection(console, selection: dict, wide: bool = True) -> None:
    """The ranked tools; when not wide, without the verdict column (a rejected tool has no rank),
    and each rejected tool's reason a line below the table."""
    if wide:
        table = _table(*SELECTION_COLUMNS, title="tool selection")
        for cells in selection_cells(selection):
            table.add_row(*cells)
        console.print(table)
    else:
        table = _table("rank", "tool", "grasps", "best SF", "margin mm", title="tool selection")
        reasons = []
        for row, cells in zip(selection["tools"], selection_cells(selection)):
            table.add_row(*cells[:5])
            if row["reason"] is not None:
                reasons.extend(wrap(_words(f"{row['verdict']}, {row['reason']}"), console.width,
                                    first=f"  {row['tool']}: "))
        console.print(table)
        _print_lines(console, reasons)
    _print_lines(console, wrap(_words(selection["summary"]), console.width, indent=""))


def _words(text: str) -> list[str]:
    """``text`` as wrap pieces, one a word; ``S = 2`` stays one piece."""
    return [word + " " for word in re.split(r"(?<!=) (?!=)", text)]


def _axis_name(up) -> str:
    """``+Z`` for a part axis, else the rounded vector."""
    for i, name in enumerate("XYZ"):
        if abs(abs(up[i]) - 1.0) < 1e-6:
            return ("+" if up[i] > 0 else "-") + name
    return "(" + ", ".join(f"{clean(c, 2):.2f}" for c in up) + ")"


def print_poses(console, document: dict) -> None:
    """For the most probable poses: the best tool and grasp as the part lies; then the tools that
    qualify in some poses only."""
    poses = document["poses"]
    if not poses:
        console.print("resting poses: none")
        return
    console.print(f"as it lies ({len(poses)} resting pose{'s' if len(poses) != 1 else ''}; picked from above):")
    for pose in poses[:SHOWN_POSES]:
        _print_lines(console, wrap(_pose_pieces(document, pose), console.width, first="  "))
    overall = [r["tool"] for r in document.get("tool_selection", {}).get("tools", []) if r["rank"] is not None]
    for tool in overall:
        ids = [pose["id"] for pose in poses
               if any(r["tool"] == tool and r["rank"] is not None for r in pose["tool_selection"]["tools"])]
        if len(ids) < len(poses):
            _print_lines(console, wrap(_words(f"{tool} {_where(ids, len(poses))}"), console.width, first="  "))


def _where(ids: list[int], n_poses: int) -> str:
    """Where a tool that qualifies for the part qualifies as it lies."""
    if not ids:
        return f"qualifies in none of the {n_poses} poses (no qualifying grasp is reachable from above)"
    which = f"pose {ids[0]}" if len(ids) == 1 else "poses " + ", ".join(map(str, ids))
    return f"qualifies only in {which} (of {n_poses})"


def _pose_pieces(document: dict, pose: dict) -> list[str]:
    chance = "given" if pose["probability"] is None else f"{pose['probability']:.0%}"
    head = f"pose {pose['id']} ({chance}, part {_axis_name(pose['up'])} up): "
    selection = pose["tool_selection"]
    if selection["recommended"] is None:
        return [head, "no tool can pick it from above"]
    row = next(r for r in selection["tools"] if r["rank"] == 1)
    key = f"tool_{row['tool_index']}"
    point = document["point_sets"][key]["points"][f"point_{row['best_grasp']}"]
    return [head, f"{row['tool']} ", f"{key}.point_{row['best_grasp']}, ", f"score {point['score']:.3f} ",
            f"({len(pose['reachable'][key])} of its grasps reachable)"]
