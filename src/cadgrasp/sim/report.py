"""Tabulate a part's trials per part and tool like the thesis's Tables 4.2 / 4.3: one tool's summary
row, the trial-weighted totals, the summary CSV and the printed table. The trials themselves run in
``part_trials.py``."""
from __future__ import annotations

import csv
import io

from cadgrasp.core.numbers import clean
from cadgrasp.sim.trial import KINDS


def _rate(trials, attr: str):
    if not trials:
        return None
    return clean(100.0 * sum(getattr(t, attr) == "success" for t in trials) / len(trials))


def summary_row(part_name: str, tool, ours: list, rand: list, noisy: list, seconds: float, cpu_seconds: float,
                no_grasps: str | None = None, incomplete: bool = False) -> dict:
    """One tool's row: N and lift / +perturb success % of each kind of trial (``trial.Trial`` lists),
    the failure codes of ours, wall and worker CPU seconds; ``no_grasps`` (why the planner gave none)
    and ``incomplete`` (Ctrl-C stopped its trials) only when they apply."""
    codes = {}
    for t in ours:
        codes[t.code] = codes.get(t.code, 0) + 1
    n_trials = len(ours) + len(rand) + len(noisy)
    row = {"part": part_name, "tool": tool.name, "family": tool.family,
           "n_ours": len(ours), "ours_lift_pct": _rate(ours, "lift_code"), "ours_perturb_pct": _rate(ours, "code"),
           "n_random": len(rand), "random_lift_pct": _rate(rand, "lift_code"),
           "random_perturb_pct": _rate(rand, "code"),
           "n_noisy": len(noisy), "noisy_lift_pct": _rate(noisy, "lift_code"),
           "noisy_perturb_pct": _rate(noisy, "code"),
           "ours_failures": {k: v for k, v in sorted(codes.items()) if k != "success"},
           "seconds": round(seconds, 3), "trials_per_s": round(n_trials / seconds, 1) if seconds > 0 else None,
           "cpu_seconds": round(cpu_seconds, 3)}
    if no_grasps is not None:
        row["no_grasps"] = no_grasps
    if incomplete:
        row["incomplete"] = True
    return row


def totals(summary: list[dict]) -> dict:
    """Trial-weighted success over every row (rows whose planner found no grasp add nothing to 'ours')."""
    out = {}
    for kind in KINDS:
        n = sum(r[f"n_{kind}"] for r in summary)
        for phase in ("lift", "perturb"):
            ok = sum(r[f"n_{kind}"] * (r[f"{kind}_{phase}_pct"] or 0) / 100.0 for r in summary)
            out[f"{kind}_{phase}_pct"] = None if n == 0 else clean(100.0 * ok / n)
        out[f"n_{kind}"] = n
    return out


SUMMARY_COLUMNS = ["part", "tool", "family", "n_ours", "ours_lift_pct", "ours_perturb_pct", "n_random",
                   "random_lift_pct", "random_perturb_pct", "n_noisy", "noisy_lift_pct", "noisy_perturb_pct",
                   "ours_failures", "seconds", "cpu_seconds", "trials_per_s", "no_grasps", "incomplete"]


def cell(value) -> str:
    """A summary value as the CSV and the tables show it: blank for None, floats to 0.1, failure counts
    as ``code:n``."""
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.1f}"
    if isinstance(value, dict):
        return " ".join(f"{k}:{v}" for k, v in value.items())
    return str(value)


def summary_csv(summary: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(SUMMARY_COLUMNS)
    for row in summary:
        writer.writerow([cell(row.get(c)) for c in SUMMARY_COLUMNS])
    return buffer.getvalue()


def _pct(value) -> str:
    return "-" if value is None else f"{value:.1f}"


def print_table(summary: list[dict], console=None, wide: bool = True) -> None:
    """The per-part, per-tool table. ``wide``: every column; else tool, lift % of ours / random /
    noisy and N ours (fits 80 columns). A kind of trial that ran nowhere (no random baseline for a
    part as it lies, ``--no-noise``) has no columns. A tool with no grasp shows "-" and the
    planner's reason below the table."""
    from rich.console import Console
    from rich.table import Table

    console = console or Console(highlight=False)
    t = totals(summary)
    several = len({r["part"] for r in summary}) > 1
    ran = [kind for kind in ("random", "noisy") if t[f"n_{kind}"]]
    if wide:
        table = Table("part", "tool", title="success % (lift, then lift and lateral push)")
        headers = ["N", "lift %", "+push %"] + [h for kind in ran for h in _WIDE_HEADERS[kind]]
        for header in headers:
            table.add_column(header, no_wrap=True)
        table.add_column("failures of ours")
        for r in summary + [{**t, "part": "all", "tool": "", "ours_failures": {}}]:
            failures = cell(r["ours_failures"]) or ("no grasps" if r.get("no_grasps") else "")
            table.add_row(r["part"], r["tool"], *_wide_cells(r, ran), failures)
    else:
        table = Table("tool", title="success % at lift")
        for header in ["ours lift %"] + [f"{kind} lift %" for kind in ran] + ["N"]:
            table.add_column(header, no_wrap=True)
        for r in summary + [{**t, "part": "all", "tool": "all"}]:
            name = r["tool"] if not several or r["tool"] == "all" else f"{r['part']}: {r['tool']}"
            table.add_row(name, _pct(r["ours_lift_pct"]), *(_pct(r[f"{kind}_lift_pct"]) for kind in ran),
                          str(r["n_ours"]))
    console.print(table)
    for r in summary:
        if r.get("no_grasps"):
            console.print(f"- {r['part'] + ': ' if several else ''}{r['tool']}: no grasps ({r['no_grasps']})")


_WIDE_HEADERS = {"random": ("N rand", "random %", "+push %"), "noisy": ("noisy %", "+push %")}


def _wide_cells(r: dict, ran: list[str]) -> list[str]:
    cells = [str(r["n_ours"]), _pct(r["ours_lift_pct"]), _pct(r["ours_perturb_pct"])]
    if "random" in ran:
        cells += [str(r["n_random"]), _pct(r["random_lift_pct"]), _pct(r["random_perturb_pct"])]
    if "noisy" in ran:
        cells += [_pct(r["noisy_lift_pct"]), _pct(r["noisy_perturb_pct"])]
    return cells
