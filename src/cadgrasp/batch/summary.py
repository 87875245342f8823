"""The batch's rows (one per part, or per solid with ``--per-solid``) and its ``summary.csv`` /
``summary.json``, the same for fresh and resumed parts."""
from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import asdict, dataclass, field

from cadgrasp import __version__
from cadgrasp.io.atomic import write_text_atomic
from cadgrasp.core.errors import EXIT_SOME_FAILED
from cadgrasp.core.numbers import clean_tree

SUMMARY_COLUMNS = ("path", "solid", "output", "status", "error", "mass_g", "samples", "seconds", "best_tool",
                   "qualifying_tools", "resumed")


@dataclass
class PartRow:
    path: str
    output: str | None = None        # the grasp file written (or kept); None while none is: an error row
    solid: str | None = None         # --per-solid: the solid's name in its file name (one row each)
    status: str = "error"            # "ok" or "error"
    error: str | None = None         # one line
    mass_g: float | None = None
    samples: int | None = None
    seconds: float | None = None     # this run's wall time in the worker; for a resumed part, the
                                     # planning time recorded in its grasp file
    best_tool: str | None = None
    qualifying_tools: int | None = None
    resumed: bool = False
    grasps: dict = field(default_factory=dict)   # tool name -> number of grasps


def row_from_document(row: PartRow, document: dict) -> PartRow:
    """Fill a row from a grasp file, so fresh and resumed parts are summarised by the same code."""
    meta, selection = document["meta"], document.get("tool_selection") or {}
    row.status, row.error = "ok", None
    row.mass_g = meta["mass"]
    row.samples = meta["run"]["n_samples"]
    row.best_tool = selection.get("recommended")
    row.qualifying_tools = sum(1 for t in selection.get("tools", []) if t["verdict"] == "qualifies")
    row.grasps = {s["tool_name"]: s["n_points"] for s in document["point_sets"].values()}
    return row


@dataclass
class BatchReport:
    rows: list[PartRow]
    tool_names: list[str]
    out_dir: str
    seconds: float = 0.0             # the whole batch, wall time

    @property
    def counts(self) -> dict:
        ok = sum(r.status == "ok" for r in self.rows)
        return {"parts": len(self.rows), "ok": ok, "error": len(self.rows) - ok,
                "resumed": sum(r.resumed for r in self.rows)}

    @property
    def exit_code(self) -> int:
        return 0 if all(r.status == "ok" for r in self.rows) else EXIT_SOME_FAILED

    def summary_csv(self) -> str:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        # One column per tool (tool order of the tool file) so a spreadsheet can filter on it.
        writer.writerow([*SUMMARY_COLUMNS, *(f"grasps: {name}" for name in self.tool_names)])
        for row in self.rows:
            values = asdict(row)
            cells = ["" if values[c] is None else
                     (f"{values[c]:.3f}" if isinstance(values[c], float) else values[c]) for c in SUMMARY_COLUMNS]
            writer.writerow([*cells, *(row.grasps.get(name, "") for name in self.tool_names)])
        return buffer.getvalue()

    def summary_document(self) -> dict:
        return {"generator": f"cadgrasp {__version__}", "counts": self.counts, "tools": self.tool_names,
                "seconds": round(self.seconds, 3), "parts": [clean_tree(asdict(r)) for r in self.rows]}

    def write_summaries(self) -> tuple[str, str]:
        csv_path = os.path.join(self.out_dir, "summary.csv")
        json_path = os.path.join(self.out_dir, "summary.json")
        write_text_atomic(csv_path, self.summary_csv(), suffix=".csv")
        write_text_atomic(json_path, json.dumps(self.summary_document(), indent=1, allow_nan=False) + "\n",
                          suffix=".json")
        return csv_path, json_path
