"""Run the trials of one part's grasp file: ours (each tool's planned grasps, best ranked first), the
random baseline on the part's surface, and ours with pose noise.

``simulate_document`` goes in phases: read the tools and their grasps (``tool_sets``), plan every
tool's trials and cut them into chunks (``_plan``), run the chunks on a ``runner.Runner`` (``_run``,
where Ctrl-C keeps what is done), then collect one row per trial and one summary row per tool
(``_collect``; the summary row and the tables are ``report.py``'s).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from cadgrasp.families import family
from cadgrasp.core.frames import matrices_from_quaternions
from cadgrasp.core.numbers import clean_tree
from cadgrasp.geometry.raycast import RayCaster
from cadgrasp.tools import parse_tool
from cadgrasp.sim import baseline, report, runner
from cadgrasp.sim.trial import KINDS
from cadgrasp.sim.world import SimOptions, part_hulls

#: The part's friction coefficient in PyBullet: Bullet multiplies the two bodies' coefficients, so
#: when a tool holds the part by friction the part's is 1 and the tool's own coefficient is the grip's.
PART_FRICTION, PART_FRICTION_NO_GRIP = 1.0, 0.5


@dataclass
class RunOptions:
    n_random: int = 64          # random triangles per part (each tool is tried on all of them)
    noise_mm: float = 2.0
    noise_deg: float = 3.0
    noisy: bool = True
    noisy_copies: int = 1       # noisy placements per grasp (grasp j's are noisy trials j*c .. j*c+c-1)
    max_grasps: int | None = None   # per tool, best ranked first
    seed: int = 0
    sim: SimOptions = field(default_factory=SimOptions)


def grasp_poses(points) -> tuple[np.ndarray, np.ndarray]:
    """Positions (K, 3) mm and tool frames (K, 3, 3) (columns x, y, z = approach) of grasp-file points."""
    positions = np.array([[p["position"][c] for c in "xyz"] for p in points], dtype=float).reshape(-1, 3)
    q = np.array([[p["quaternion"][k] for k in "xyzw"] for p in points], dtype=float).reshape(-1, 4)
    return positions, matrices_from_quaternions(q)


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


@dataclass
class _ToolTrials:
    """One tool's trials: per kind the family's trial arrays (``kinds``), per kind one result slot
    per trial (None until its chunk is done), and the wall and CPU seconds its chunks took in the
    workers."""

    key: str
    tool: object
    kinds: dict
    task: object                         # the progress interface's task
    results: dict = field(init=False)
    seconds: float = 0.0
    cpu_seconds: float = 0.0

    def __post_init__(self):
        self.results = {kind: [None] * len(arrays[0]) for kind, arrays in self.kinds.items()}

    def done(self, kind: str) -> list:
        return [t for t in self.results.get(kind, []) if t is not None]


def _trial_inputs(simulation, points, caster, random_points, random_normals, rng, options: RunOptions) -> dict:
    """Per kind (ours, random, noisy) the arrays the family's trials take. Draws from ``rng`` in a
    fixed order: the random baseline, then the noise."""
    pos, rot = grasp_poses(points)
    ours = simulation.ours(points, pos, rot[:, :, 2], rot[:, :, 0])
    kinds = {"ours": ours, "random": simulation.random(caster, random_points, random_normals, rng)}
    if options.noisy and len(pos):
        copies = tuple(np.repeat(np.asarray(a), options.noisy_copies, axis=0) for a in ours)
        kinds["noisy"] = simulation.noisy(copies, rng, options.noise_mm, options.noise_deg)
    return kinds


def _plan(part, usable: list, options: RunOptions, source: str, rng, progress) -> tuple[list, list, list]:
    """(every simulated tool's ``_ToolTrials``, the chunks they are cut into, notes). Draws from
    ``rng`` in a fixed order: the random surface points, then each tool's ``_trial_inputs``."""
    caster = RayCaster(part.mesh)
    random_points, random_normals, _ = baseline.random_surface_points(part.mesh, options.n_random, rng)
    simulations = [family(t.family).simulation(t) for _, t, _ in usable]
    friction = PART_FRICTION if any(s is not None and s.needs_friction for s in simulations) else PART_FRICTION_NO_GRIP
    sim_part = runner.SimPart.of(part)
    sim_part.hulls, warnings = part_hulls(part, options.sim)
    notes = [f"{source}: {w}" for w in warnings]
    part_key = sim_part.key()
    planned, chunks = [], []
    for (key, tool, points), simulation in zip(usable, simulations):
        if simulation is None:
            notes.append(f"{source}: {key} ({tool.name}): no simulation for family {tool.family!r}")
            continue
        kinds = _trial_inputs(simulation, points[:options.max_grasps], caster, random_points, random_normals, rng,
                              options)
        total = sum(len(arrays[0]) for arrays in kinds.values())
        planned.append(_ToolTrials(key, tool, kinds, progress.add(tool.name, total)))
        for kind, arrays in kinds.items():
            for start, stop in runner.chunks_of(len(arrays[0]), simulation.chunk_size):
                chunks.append(runner.Chunk(sim_part, part_key, options.sim, friction, simulation,
                                           tuple(a[start:stop] for a in arrays), (key, kind, start)))
    return planned, chunks, notes


def _run(trial_runner: "runner.Runner", chunks: list, planned: list, progress) -> bool:
    """Run the chunks, filling each tool's result slots as they finish. False when Ctrl-C stopped
    the run: the chunks finished before it keep their results, the rest stay None."""
    by_key = {t.key: t for t in planned}

    def on_done(done: "runner.Done") -> None:
        key, kind, start = done.chunk.tag
        trials = by_key[key]
        trials.results[kind][start:start + len(done.trials)] = done.trials
        trials.seconds += done.seconds
        trials.cpu_seconds += done.cpu_seconds
        progress.advance(trials.task, len(done.trials))

    try:
        trial_runner.run(chunks, on_done)
    except KeyboardInterrupt:
        return False
    return True


def _collect(part_name: str, planned: list, reasons: dict, log=None) -> tuple[list, list]:
    """(one row per trial run, one summary row per tool); a tool with trials not run is ``incomplete``."""
    rows, summary = [], []
    for trials in planned:
        tool = trials.tool
        for kind in KINDS:
            for i, trial in enumerate(trials.results.get(kind, [])):
                if trial is None:
                    continue
                rows.append({"part": part_name, "tool": tool.name, "family": tool.family,
                             "kind": kind, "index": i, "code": trial.code, "lift_code": trial.lift_code,
                             **{k: _plain(v) for k, v in trial.detail.items()}})
        ours, rand, noisy = (trials.done(kind) for kind in KINDS)
        no_grasps = None if len(trials.kinds["ours"][0]) else reasons.get(tool.name) or "the planner found no grasp"
        incomplete = len(ours) + len(rand) + len(noisy) < sum(len(a[0]) for a in trials.kinds.values())
        summary.append(report.summary_row(part_name, tool, ours, rand, noisy, trials.seconds, trials.cpu_seconds,
                                          no_grasps=no_grasps, incomplete=incomplete))
        if log is not None:
            log(summary[-1])
    return rows, summary


def simulate_document(part, document: dict, options: RunOptions, source: str = "", log=None,
                      trial_runner: "runner.Runner | None" = None, progress=None, tools=None,
                      no_grasp_reasons: dict | None = None):
    """All trials of one part. Returns (rows: one dict per trial, summary: one dict per tool, notes,
    complete). ``tools``: names to simulate (None = all). ``no_grasp_reasons``: tool name -> why it
    has no grasp, over the document's tool selection (a part as it lies: none reachable). ``log``
    gets each tool's summary row when
    every trial ran. On Ctrl-C the trials done so far are kept, their tools' summary rows say
    ``"incomplete": true`` and ``complete`` is False."""
    source = source or part.path
    rng = np.random.default_rng(options.seed)
    progress = progress or NoProgress()
    sets = tool_sets(document, source)
    notes = [reason for _, _, _, reason in sets if reason]
    usable = [(k, t, pts) for k, t, pts, _ in sets if t is not None and (tools is None or t.name in tools)]
    if not usable:
        return [], [], notes, True
    planned, chunks, plan_notes = _plan(part, usable, options, source, rng, progress)
    notes.extend(plan_notes)
    complete = _run(trial_runner or runner.Runner(1), chunks, planned, progress)
    reasons = {**_no_grasp_reasons(document), **(no_grasp_reasons or {})}
    rows, summary = _collect(os.path.basename(part.path), planned, reasons,
                             log if complete else None)
    return rows, summary, notes, complete


def _plain(value):
    """A trial's detail as written to the trials CSV: floats rounded (``core.numbers``)."""
    return clean_tree(value.item() if isinstance(value, (np.floating, np.integer)) else value)
