"""Run the trials of one part's grasp file (ours, the random baseline, ours with pose noise) and
tabulate them per part and tool like the thesis's Tables 4.2 / 4.3."""
from __future__ import annotations

import csv
import io
import os
import time
from dataclasses import dataclass, field

import numpy as np

from ..families import family
from ..frames import matrices_from_quaternions
from ..raycast import RayCaster
from ..tools import parse_tool
from . import baseline, runner
from .world import SimOptions, part_hulls

#: The part's friction coefficient in PyBullet: Bullet multiplies the two bodies' coefficients, so
#: when a tool holds the part by friction the part's is 1 and the tool's own coefficient is the grip's.
PART_FRICTION, PART_FRICTION_NO_GRIP = 1.0, 0.5
CODES = ("success", "insufficient_vacuum", "no_initial_contact", "torque_exceeded_lift", "lost_during_lift",
         "torque_exceeded_perturb", "lost_at_end")


@dataclass
class RunOptions:
    n_random: int = 64          # random triangles per part (each tool is tried on all of them)
    noise_mm: float = 2.0
    noise_deg: float = 3.0
    noisy: bool = True
    max_grasps: int | None = None   # per tool, best ranked first
    seed: int = 0
    sim: SimOptions = field(default_factory=SimOptions)


def _xyz(d) -> np.ndarray:
    return np.array([d["x"], d["y"], d["z"]], dtype=float)


def _rotations(points) -> np.ndarray:
    """(K, 3, 3) tool frames of grasp-file points."""
    q = np.array([[p["quaternion"][k] for k in "xyzw"] for p in points], dtype=float).reshape(-1, 4)
    return matrices_from_quaternions(q)


def tool_sets(document: dict, source: str):
    """(key, tool spec or None, points list, skip reason) for every point set of a grasp file."""
    out = []
    for key, entry in sorted(document["point_sets"].items(), key=lambda kv: _set_index(kv[0])):
        spec = entry.get("tool")
        points = sorted((entry.get("points") or {}).items(), key=lambda kv: _set_index(kv[0]))
        if not isinstance(spec, dict):
            out.append((key, None, [], f"{source}: {key} has no native tool spec (made by an older cadgrasp?)"))
            continue
        try:
            tool = parse_tool(spec, f"{key}.tool")
        except ValueError as error:
            family = spec.get("type")
            why = (f"the {family!r} tool family is not available in this cadgrasp" if "unknown tool type" in
                   str(error) else str(error))
            out.append((key, None, [], f"{source}: {key} ({spec.get('name')}): skipped, {why}"))
            continue
        out.append((key, tool, [p for _, p in points], ""))
    return out


def _set_index(key: str) -> int:
    try:
        return int(key.rsplit("_", 1)[1])
    except (IndexError, ValueError):
        return 1 << 30


class NoProgress:
    """The progress interface ``simulate_document`` reports to: one task per tool, advanced by trials."""

    def add(self, label: str, total: int):
        return None

    def advance(self, task, n: int) -> None:
        pass


def _no_grasp_reasons(document: dict) -> dict:
    """Tool name -> why the planner gave it no grasp (the tool selection's reason), where it says."""
    tools = (document.get("tool_selection") or {}).get("tools") or []
    return {t.get("tool"): t.get("reason") for t in tools if isinstance(t, dict) and t.get("reason")}


def _trial_inputs(simulation, points, caster, random_points, random_normals, rng, options: RunOptions) -> dict:
    """Per kind (ours, random, noisy) the arrays the family's trials take. Draws from ``rng`` in a
    fixed order: the random baseline, then the noise."""
    pos = np.array([_xyz(p["position"]) for p in points]).reshape(-1, 3)
    rot = _rotations(points)
    ours = simulation.ours(points, pos, rot[:, :, 2], rot[:, :, 0])
    kinds = {"ours": ours, "random": simulation.random(caster, random_points, random_normals, rng)}
    if options.noisy and len(pos):
        kinds["noisy"] = simulation.noisy(ours, rng, options.noise_mm, options.noise_deg)
    return kinds


def simulate_document(part, document: dict, options: RunOptions, source: str = "", log=None,
                      trial_runner: "runner.Runner | None" = None, progress=None, tools=None):
    """All trials of one part. Returns (rows: one dict per trial, summary: one dict per tool, notes,
    complete). ``tools``: names to simulate (None = all). On Ctrl-C the trials done so far are kept,
    their tools' summary rows say ``"incomplete": true`` and ``complete`` is False."""
    rng = np.random.default_rng(options.seed)
    caster = RayCaster(part.mesh)
    progress = progress or NoProgress()
    rows, summary, notes = [], [], []
    sets = tool_sets(document, source or part.path)
    notes.extend(reason for _, tool, _, reason in sets if reason)
    usable = [(k, t, pts) for k, t, pts, _ in sets if t is not None and (tools is None or t.name in tools)]
    if not usable:
        return rows, summary, notes, True
    random_points, random_normals, _ = baseline.random_surface_points(part.mesh, options.n_random, rng)
    simulations = [family(t.family).simulation(t) for _, t, _ in usable]
    friction = PART_FRICTION if any(s is not None and s.needs_friction for s in simulations) else PART_FRICTION_NO_GRIP
    sim_part = runner.SimPart.of(part)
    sim_part.hulls, warnings = part_hulls(part, options.sim)
    notes.extend(f"{source or part.path}: {w}" for w in warnings)
    part_key = sim_part.key()
    reasons = _no_grasp_reasons(document)
    planned, chunks = [], []
    for (key, tool, points), simulation in zip(usable, simulations):
        if options.max_grasps is not None:
            points = points[:options.max_grasps]
        if simulation is None:
            notes.append(f"{source or part.path}: {key} ({tool.name}): no simulation for family {tool.family!r}")
            continue
        kinds = _trial_inputs(simulation, points, caster, random_points, random_normals, rng, options)
        total = sum(len(arrays[0]) for arrays in kinds.values())
        planned.append((key, tool, kinds, progress.add(tool.name, total)))
        for kind, arrays in kinds.items():
            for start, stop in runner.chunks_of(len(arrays[0]), simulation.chunk_size):
                chunks.append(runner.Chunk(sim_part, part_key, options.sim, friction, simulation,
                                           tuple(a[start:stop] for a in arrays), (key, kind, start)))
    results = {(key, kind): [None] * len(arrays[0]) for key, _, kinds, _ in planned for kind, arrays in kinds.items()}
    seconds = {key: [0.0, 0.0] for key, *_ in planned}  # wall, CPU in the workers
    tasks = {key: task for key, _, _, task in planned}

    def on_done(done: "runner.Done") -> None:
        key, kind, start = done.chunk.tag
        results[key, kind][start:start + len(done.trials)] = done.trials
        seconds[key][0] += done.seconds
        seconds[key][1] += done.cpu_seconds
        progress.advance(tasks[key], len(done.trials))

    runner_ = trial_runner or runner.Runner(1)
    complete = True
    try:
        runner_.run(chunks, on_done)
    except KeyboardInterrupt:
        complete = False
    name = os.path.basename(part.path)
    for key, tool, kinds, _ in planned:
        done = {kind: [t for t in results[key, kind] if t is not None] for kind in kinds}
        ours, rand, noisy = done["ours"], done["random"], done.get("noisy", [])
        for kind, trials in (("ours", ours), ("random", rand), ("noisy", noisy)):
            for i, trial in enumerate(results[key, kind] if kind in kinds else []):
                if trial is None:
                    continue
                rows.append({"part": name, "tool": tool.name, "family": tool.family,
                             "kind": kind, "index": i, "code": trial.code, "lift_code": trial.lift_code,
                             **{k: _plain(v) for k, v in trial.detail.items()}})
        n_trials = len(ours) + len(rand) + len(noisy)
        row = _summarise(name, tool, ours, rand, noisy, seconds[key][0], n_trials)
        row["cpu_seconds"] = round(seconds[key][1], 3)
        if not len(kinds["ours"][0]):
            row["no_grasps"] = reasons.get(tool.name) or "the planner found no grasp"
        if n_trials < sum(len(a[0]) for a in kinds.values()):
            row["incomplete"] = True
        summary.append(row)
        if log is not None and complete:
            log(summary[-1])
    return rows, summary, notes, complete


def _plain(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


def _rate(trials, attr: str):
    if not trials:
        return None
    return 100.0 * sum(getattr(t, attr) == "success" for t in trials) / len(trials)


def _summarise(part_name, tool, ours, rand, noisy, elapsed, n_trials) -> dict:
    codes = {}
    for t in ours:
        codes[t.code] = codes.get(t.code, 0) + 1
    return {"part": part_name, "tool": tool.name, "family": tool.family,
            "n_ours": len(ours), "ours_lift_pct": _rate(ours, "lift_code"), "ours_perturb_pct": _rate(ours, "code"),
            "n_random": len(rand), "random_lift_pct": _rate(rand, "lift_code"),
            "random_perturb_pct": _rate(rand, "code"),
            "n_noisy": len(noisy), "noisy_lift_pct": _rate(noisy, "lift_code"), "noisy_perturb_pct": _rate(noisy, "code"),
            "ours_failures": {k: v for k, v in sorted(codes.items()) if k != "success"},
            "seconds": round(elapsed, 3), "trials_per_s": round(n_trials / elapsed, 1) if elapsed > 0 else None}


def totals(summary: list[dict]) -> dict:
    """Trial-weighted success over every row (rows whose planner found no grasp add nothing to 'ours')."""
    out = {}
    for kind in ("ours", "random", "noisy"):
        n = sum(r[f"n_{kind}"] for r in summary)
        for phase in ("lift", "perturb"):
            ok = sum(r[f"n_{kind}"] * (r[f"{kind}_{phase}_pct"] or 0) / 100.0 for r in summary)
            out[f"{kind}_{phase}_pct"] = None if n == 0 else 100.0 * ok / n
        out[f"n_{kind}"] = n
    return out


SUMMARY_COLUMNS = ["part", "tool", "family", "n_ours", "ours_lift_pct", "ours_perturb_pct", "n_random",
                   "random_lift_pct", "random_perturb_pct", "n_noisy", "noisy_lift_pct", "noisy_perturb_pct",
                   "ours_failures", "seconds", "cpu_seconds", "trials_per_s", "no_grasps", "incomplete"]


def _cell(value):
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
        writer.writerow([_cell(row.get(c)) for c in SUMMARY_COLUMNS])
    return buffer.getvalue()


def _pct(value) -> str:
    return "-" if value is None else f"{value:.1f}"


def print_table(summary: list[dict], console=None, wide: bool = True) -> None:
    """The per-part, per-tool table. ``wide``: every column; else tool, lift % of ours / random /
    noisy and N ours (fits 80 columns). A tool with no grasp shows "-" and the planner's reason."""
    from rich.console import Console
    from rich.table import Table

    console = console or Console(highlight=False)
    t = totals(summary)
    several = len({r["part"] for r in summary}) > 1
    reasons = [f"{r['part'] + ': ' if several else ''}{r['tool']}: no grasps ({r['no_grasps']})"
               for r in summary if r.get("no_grasps")]
    if wide:
        table = Table("part", "tool", title="success % (lift, then lift and lateral push)")
        for header in ("N", "lift %", "+push %", "N rand", "random %", "+push %", "noisy %", "+push %"):
            table.add_column(header, no_wrap=True)
        table.add_column("failures of ours")
        for r in summary:
            failures = _cell(r["ours_failures"]) or ("no grasps" if r.get("no_grasps") else "")
            table.add_row(r["part"], r["tool"], str(r["n_ours"]), _pct(r["ours_lift_pct"]),
                          _pct(r["ours_perturb_pct"]), str(r["n_random"]), _pct(r["random_lift_pct"]),
                          _pct(r["random_perturb_pct"]), _pct(r["noisy_lift_pct"]), _pct(r["noisy_perturb_pct"]),
                          failures)
        table.add_row("all", "", str(t["n_ours"]), _pct(t["ours_lift_pct"]), _pct(t["ours_perturb_pct"]),
                      str(t["n_random"]), _pct(t["random_lift_pct"]), _pct(t["random_perturb_pct"]),
                      _pct(t["noisy_lift_pct"]), _pct(t["noisy_perturb_pct"]), "")
    else:
        table = Table("tool", title="success % at lift")
        for header in ("ours lift %", "random lift %", "noisy lift %", "N"):
            table.add_column(header, no_wrap=True)
        for r in summary:
            table.add_row(f"{r['part']}: {r['tool']}" if several else r["tool"], _pct(r["ours_lift_pct"]),
                          _pct(r["random_lift_pct"]), _pct(r["noisy_lift_pct"]), str(r["n_ours"]))
        table.add_row("all", _pct(t["ours_lift_pct"]), _pct(t["random_lift_pct"]), _pct(t["noisy_lift_pct"]),
                      str(t["n_ours"]))
    console.print(table)
    for reason in reasons:
        console.print(f"- {reason}")
