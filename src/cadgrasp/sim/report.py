"""Run the trials of one part's grasp file (ours, the random baseline, ours with pose noise) and
tabulate them per part and tool like the thesis's Tables 4.2 / 4.3."""
from __future__ import annotations

import csv
import io
import json
import os
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..frames import matrices_from_quaternions
from ..raycast import RayCaster
from ..tools import parse_tool
from . import baseline, gripper, vacuum
from .world import PartWorld, SimOptions

VACUUM_FAMILIES = ("suction", "sponge")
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


def read_grasp_file(path: str) -> dict:
    try:
        with open(path, encoding="utf-8") as handle:
            document = json.load(handle)
    except FileNotFoundError:
        raise InputError("grasp file not found", subject=path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise InputError(f"is not a JSON grasp file ({error})", subject=path) from None
    if not isinstance(document, dict) or not isinstance(document.get("point_sets"), dict):
        raise InputError("has no point_sets: not a cadgrasp grasp file", subject=path)
    return document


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


def _vacuum_trials(world, caster, tool, points, axes, x_axes):
    spec = vacuum.vacuum_tool(tool)
    return [vacuum.run_trial(world, caster, spec, points[i], axes[i], x_axes[i]) for i in range(len(points))]


def _gripper_trials(world, tool, mids, approach, closing, jaws):
    spec = gripper.gripper_tool(tool)
    return [gripper.run_trial(world, spec, mids[i], approach[i], closing[i], jaws[i]) for i in range(len(mids))]


def simulate_document(part, document: dict, options: RunOptions, source: str = "", log=None):
    """All trials of one part. Returns (rows: one dict per trial, summary: one dict per tool, notes)."""
    rng = np.random.default_rng(options.seed)
    caster = RayCaster(part.mesh)
    rows, summary, notes = [], [], []
    sets = tool_sets(document, source or part.path)
    notes.extend(reason for _, tool, _, reason in sets if reason)
    usable = [(k, t, pts) for k, t, pts, _ in sets if t is not None]
    if not usable:
        return rows, summary, notes
    random_points, random_normals, _ = baseline.random_surface_points(part.mesh, options.n_random, rng)
    needs_friction = any(t.family == "gripper" for _, t, _ in usable)
    with PartWorld(part, options.sim, friction=1.0 if needs_friction else 0.5) as world:
        notes.extend(f"{source or part.path}: {w}" for w in world.warnings)
        for key, tool, points in usable:
            if options.max_grasps is not None:
                points = points[:options.max_grasps]
            t0 = time.perf_counter()
            if tool.family in VACUUM_FAMILIES:
                pos = np.array([_xyz(p["position"]) for p in points]).reshape(-1, 3)
                rot = _rotations(points)
                ax, xx = rot[:, :, 2], rot[:, :, 0]
                ours = _vacuum_trials(world, caster, tool, pos, ax, xx)
                rp, ra, rx = baseline.random_vacuum_grasps(random_points, random_normals, rng)
                rand = _vacuum_trials(world, caster, tool, rp, ra, rx)
                if options.noisy and len(pos):
                    npos, nax, nx = baseline.jitter_poses(pos, ax, xx, rng, options.noise_mm, options.noise_deg)
                    noisy = _vacuum_trials(world, caster, tool, npos, nax, nx)
                else:
                    noisy = []
            elif tool.family == "gripper":
                pos = np.array([_xyz(p["position"]) for p in points]).reshape(-1, 3)
                rot = _rotations(points)
                jaws = np.array([gripper.jaw_from_point(p) for p in points])
                ours = _gripper_trials(world, tool, pos, rot[:, :, 2], rot[:, :, 0], jaws)
                mids, app, clo, rj = baseline.random_gripper_grasps(caster, random_points, random_normals, rng)
                rand = _gripper_trials(world, tool, mids, app, clo, rj)
                if options.noisy and len(pos):
                    npos, nax, nx = baseline.jitter_poses(pos, rot[:, :, 2], rot[:, :, 0], rng,
                                                          options.noise_mm, options.noise_deg)
                    noisy = _gripper_trials(world, tool, npos, nax, nx, jaws)
                else:
                    noisy = []
            else:
                notes.append(f"{source or part.path}: {key} ({tool.name}): no simulation for family {tool.family!r}")
                continue
            elapsed = time.perf_counter() - t0
            n_trials = len(ours) + len(rand) + len(noisy)
            for kind, trials in (("ours", ours), ("random", rand), ("noisy", noisy)):
                for i, trial in enumerate(trials):
                    rows.append({"part": os.path.basename(part.path), "tool": tool.name, "family": tool.family,
                                 "kind": kind, "index": i, "code": trial.code, "lift_code": trial.lift_code,
                                 **{k: _plain(v) for k, v in trial.detail.items()}})
            summary.append(_summarise(os.path.basename(part.path), tool, ours, rand, noisy, elapsed, n_trials))
            if log is not None:
                log(summary[-1])
    return rows, summary, notes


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
                   "ours_failures", "seconds", "trials_per_s"]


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


def print_table(summary: list[dict], console=None) -> None:
    from rich.console import Console
    from rich.table import Table

    console = console or Console(highlight=False)
    table = Table("part", "tool", "N ours", "ours lift %", "ours +perturb %", "N rand", "rand lift %",
                  "rand +perturb %", "noisy lift %", "noisy +perturb %", "ours failures")
    for r in summary:
        table.add_row(r["part"], r["tool"], str(r["n_ours"]), _cell(r["ours_lift_pct"]),
                      _cell(r["ours_perturb_pct"]), str(r["n_random"]), _cell(r["random_lift_pct"]),
                      _cell(r["random_perturb_pct"]), _cell(r["noisy_lift_pct"]), _cell(r["noisy_perturb_pct"]),
                      _cell(r["ours_failures"]))
    t = totals(summary)
    table.add_row("all", "", str(t["n_ours"]), _cell(t["ours_lift_pct"]), _cell(t["ours_perturb_pct"]),
                  str(t["n_random"]), _cell(t["random_lift_pct"]), _cell(t["random_perturb_pct"]),
                  _cell(t["noisy_lift_pct"]), _cell(t["noisy_perturb_pct"]), "")
    console.print(table)
