"""The pick: which planned grasps a robot can make on a part lying in a cell, best first, as targets
in the robot's base frame (docs/pick.md).

Every grasp of the chosen tools is tested in the part's pose, and each refused grasp is counted
under the first rule it breaks, cheapest first:

1. ``tilt``: its approach (tool +Z, from the part toward the tool) is more than ``max_tilt_deg``
   from the scene's up;
2. ``load``: it does not hold the part in this pose (``loads.holds_in_pose``: each family's
   statics with gravity along the scene's down, as in a resting pose, docs/holding.md);
3. ``robustness``: fewer of its perturbed placements (the plan's placement error) pass the
   planner's tests than ``min_robustness`` (the plan's), as a resting pose's reachability asks
   (a grasp of a family without the score part ``robustness`` is not held to it);
4. ``clearance``: the tool's swept volume (each family's own ``ToolSpec.swept_prisms``), at the
   grasp and along the straight path from the pre-grasp to it, comes within ``clearance_mm`` of an
   obstacle, a neighbouring part or the support plane;
5. ``retreat``: lifted along the retreat (back along the approach, the default, or straight up
   the scene's +Z), the held part comes within ``clearance_mm`` of an obstacle or neighbour it does
   not already touch, moves deeper into one it touches than it starts (``retreat.py``), or the
   tool comes within ``clearance_mm`` of one (beyond its approach path).

The survivors are ranked by score (higher first), then tilt (smaller), then clearance (larger: the
smallest gap, mm, of the tool and the held part over every motion, up to ``CLEARANCE_CAP_MM``),
then tool and file rank. Gaps are lower bounds (``bounds.py``): exact to 0.5 mm against bins,
boxes, cylinders and the support, and to 0.5 mm plus the sample cover of a mesh's ball tree (about
0.6 mm, plus a STEP file's chord error) against meshes. A swept prism whose centre lies inside a
closed mesh is refused too (a tool wholly inside a fixture touches no surface).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from cadgrasp.cell import bounds
from cadgrasp.cell.frames import inverse
from cadgrasp.cell.grasps import GraspFile, ToolSet
from cadgrasp.cell.loads import LoadOptions, holds_in_pose
from cadgrasp.cell.retreat import CLEARANCE_CAP_MM, Contacts, contacts, part_retreat_gaps
from cadgrasp.core.frames import matrices_from_quaternions
from cadgrasp.core.errors import InputError

RULES = ("tilt", "load", "robustness", "clearance", "retreat")
#: A tilt this far (deg) over the limit is the limit: the grasp file's rounded numbers put a grasp
#: the plan found exactly at the limit a few 1e-8 deg over it.
TILT_SLACK_DEG = 1e-6
#: A part that overlaps an obstacle by more than this (mm) in its given pose gets a warning.
OVERLAP_WARNING_MM = 1.0
RETREATS = ("approach", "up")


@dataclass(frozen=True)
class PickOptions:
    """The pick's choices: ``max_tilt_deg``, ``clearance_mm``, ``retreat`` ("approach": back along
    the approach, "up": along the scene's +Z), ``tools`` (names or tool_K keys; None: all), ``top``
    (at most this many picks; None: all), ``safety_factor``, ``acceleration`` (m/s^2) and
    ``min_robustness`` (None: the plan's), ``frame`` (the frame_id of the robot outputs)."""

    max_tilt_deg: float = 60.0
    clearance_mm: float = 2.0
    retreat: str = "approach"
    tools: tuple | None = None
    top: int | None = None
    safety_factor: float | None = None
    acceleration: float | None = None
    frame: str = "base"
    min_robustness: float | None = None

    def check(self) -> "PickOptions":
        if not (np.isfinite(self.max_tilt_deg) and 0.0 <= self.max_tilt_deg <= 180.0):
            raise InputError(f"--max-tilt must be 0..180 deg, got {self.max_tilt_deg:g}")
        if not (np.isfinite(self.clearance_mm) and 0.0 <= self.clearance_mm < CLEARANCE_CAP_MM):
            raise InputError(f"--clearance-mm must be 0..{CLEARANCE_CAP_MM:g} mm, got {self.clearance_mm:g}")
        if self.retreat not in RETREATS:
            raise InputError(f"--retreat must be one of {', '.join(RETREATS)}, got {self.retreat!r}")
        if self.top is not None and self.top < 1:
            raise InputError(f"--top must be at least 1, got {self.top}")
        if self.min_robustness is not None and not 0.0 <= self.min_robustness <= 1.0:
            raise InputError(f"--min-robustness must be 0..1, got {self.min_robustness:g}")
        for name, value in (("--safety", self.safety_factor), ("--accel", self.acceleration)):
            if value is not None and not (np.isfinite(value) and value >= (1.0 if name == "--safety" else 0.0)):
                raise InputError(f"{name} must be a finite number {'>= 1' if name == '--safety' else '>= 0'}, "
                                 f"got {value:g}")
        return self


@dataclass
class Candidates:
    """Every grasp of the chosen tools side by side (scene frame where it says so): ``tool`` (n,)
    index into ``sets``, ``index`` (n,) into that tool's GraspSet, ``rotation`` (n, 3, 3) grasp
    frame -> scene, ``origin`` (n, 3) mm the grasp point in the scene, ``approach`` (n, 3),
    ``tilt_deg`` (n,), ``score`` (n,), ``rank`` (n,) the grasp's rank in the file."""

    sets: list
    tool: np.ndarray
    index: np.ndarray
    rotation: np.ndarray
    origin: np.ndarray
    approach: np.ndarray
    tilt_deg: np.ndarray
    score: np.ndarray
    rank: np.ndarray

    def __len__(self) -> int:
        return len(self.tool)


@dataclass
class Pick:
    """One surviving grasp: which (``set`` a ToolSet, ``index`` into its grasps), ``score``,
    ``tilt_deg``, ``clearance_mm``, and its robot targets in the base frame: row ``row`` of
    ``targets`` (an ``export.robot.RobotTargets`` shared by the tool's picks)."""

    set: ToolSet
    index: int
    score: float
    tilt_deg: float
    clearance_mm: float
    targets: object
    row: int


@dataclass
class PickAnswer:
    """What ``pick`` found: ``picks`` best first, ``refused`` rule -> count, ``considered`` how many
    grasps were tested, the ``part_pose`` (4, 4) part -> scene, and notes."""

    picks: list
    refused: dict
    considered: int
    part_pose: np.ndarray
    base: np.ndarray
    options: PickOptions
    grasp_file: str
    scene_file: str
    part_file: str
    warnings: list = field(default_factory=list)
    timings_s: dict = field(default_factory=dict)

    def summary(self) -> str:
        """One line: how many picks, and which rule refused how many."""
        refused = ", ".join(f"{rule} {self.refused[rule]}" for rule in RULES)
        if not self.picks:
            return f"no pick among {self.considered} grasps: refused by {refused}"
        best = self.picks[0]
        return (f"{len(self.picks)} picks among {self.considered} grasps (refused by {refused}); best: "
                f"{best.set.name} {best.set.key}.{best.set.points[best.index]}, score {best.score:.3f}, "
                f"tilt {best.tilt_deg:.1f} deg, clearance {best.clearance_mm:.1f} mm")


def candidates(grasps: GraspFile, part_pose: np.ndarray, options: PickOptions) -> Candidates:
    """The chosen tools' grasps placed in the scene by ``part_pose`` (part -> scene)."""
    from cadgrasp.export.views import select_tools

    chosen = select_tools(grasps.tools, list(options.tools) if options.tools else None)
    rotation, shift = part_pose[:3, :3], part_pose[:3, 3]
    tools, indices, rotations, origins = [], [], [], []
    for k, entry in enumerate(chosen):
        n = len(entry.grasps)
        tools.append(np.full(n, k))
        indices.append(np.arange(n))
        rotations.append(np.einsum("ij,njk->nik", rotation, matrices_from_quaternions(entry.grasps.quaternions))
                         if n else np.zeros((0, 3, 3)))
        origins.append(entry.grasps.positions @ rotation.T + shift)
    rot = np.concatenate(rotations) if rotations else np.zeros((0, 3, 3))
    approach = rot[:, :, 2]
    tilt = np.degrees(np.arccos(np.clip(approach[:, 2], -1.0, 1.0)))
    return Candidates(sets=chosen, tool=np.concatenate(tools).astype(np.int64) if tools else np.zeros(0, np.int64),
                      index=np.concatenate(indices).astype(np.int64) if indices else np.zeros(0, np.int64),
                      rotation=rot, origin=np.concatenate(origins) if origins else np.zeros((0, 3)),
                      approach=approach, tilt_deg=tilt,
                      score=np.concatenate([e.grasps.score for e in chosen]) if chosen else np.zeros(0),
                      rank=np.concatenate([e.ranks for e in chosen]) if chosen else np.zeros(0, np.int64))


def _load_ok(grasps: GraspFile, cands: Candidates, part_pose: np.ndarray, options: PickOptions) -> np.ndarray:
    down = part_pose[:3, :3].T @ np.array([0.0, 0.0, -1.0])   # the scene's down in the part frame
    load = LoadOptions(safety_factor=options.safety_factor or grasps.safety_factor,
                       acceleration=grasps.acceleration if options.acceleration is None else options.acceleration)
    ok = np.zeros(len(cands), dtype=bool)
    for k, entry in enumerate(cands.sets):
        rows = np.flatnonzero(cands.tool == k)
        ok[rows] = holds_in_pose(grasps.part, entry.grasps, down, load)[0][cands.index[rows]]
    return ok


def _robust(grasps: GraspFile, cands: Candidates, options: PickOptions) -> np.ndarray:
    """(n,) bool: the grasps with at least the minimum robustness (or none measured: NaN)."""
    least = grasps.min_robustness if options.min_robustness is None else options.min_robustness
    if not cands.sets:
        return np.zeros(0, dtype=bool)
    robustness = np.concatenate([e.grasps.score_parts["robustness"] for e in cands.sets])  # candidates' order
    return ~(robustness < least - 1e-9)


def _hull_prism(tool, grasps):
    """A family without ``swept_prisms``: one prism along the tool axis around its swept points
    (their convex outline in tool x, y and their z extent, over every grasp)."""
    from scipy.spatial import ConvexHull

    from cadgrasp.families.spec import SweptPrism

    points = tool.swept_points(grasps)                                        # (K, m, 3) part frame
    rotations = matrices_from_quaternions(grasps.quaternions)
    local = np.einsum("kji,kmj->kmi", rotations, points - grasps.positions[:, None, :]).reshape(-1, 3)
    hull = ConvexHull(local[:, :2])
    return [SweptPrism(z_low=float(local[:, 2].min()), z_high=float(local[:, 2].max()), outline=local[hull.vertices, :2])]


def _swept_prisms(tool, grasps) -> list:
    try:
        return tool.swept_prisms(grasps)
    except NotImplementedError:
        return _hull_prism(tool, grasps)


def tool_prisms(cands: Candidates, rows: np.ndarray, extension_mm: np.ndarray, sweep: np.ndarray | None = None):
    """(Prisms, grasp of each owner): the swept prisms of the candidates ``rows`` (m,), each
    lengthened by ``extension_mm`` (m,) along its tool axis (the straight move in or out along the
    approach) and moved by ``sweep`` (m, 3) mm (None: not moved)."""
    parts = []
    for k, entry in enumerate(cands.sets):
        mine = np.flatnonzero(cands.tool[rows] == k)
        if len(mine) == 0:
            continue
        subset = entry.grasps.take(cands.index[rows[mine]])
        for prism in _swept_prisms(entry.tool, subset):
            n = len(mine)
            outline = np.zeros((n, 1, 2)) if prism.outline is None else np.broadcast_to(
                np.asarray(prism.outline, dtype=float), (n,) + np.shape(prism.outline)[-2:])
            parts.append((rows[mine], outline, np.full(n, np.nan if prism.radius_mm is None else prism.radius_mm),
                          np.broadcast_to(np.asarray(prism.z_low, dtype=float), (n,)),
                          np.broadcast_to(np.asarray(prism.z_high, dtype=float), (n,)) + extension_mm[mine],
                          None if sweep is None else sweep[mine]))
    if not parts:
        return None, np.zeros(0, dtype=np.int64)
    corners = max(p[1].shape[1] for p in parts)
    grasp = np.concatenate([p[0] for p in parts])
    outline = np.concatenate([np.concatenate([p[1], np.repeat(p[1][:, -1:], corners - p[1].shape[1], axis=1)], axis=1)
                              for p in parts])
    moves = np.concatenate([np.zeros((len(p[0]), 3)) if p[5] is None else p[5] for p in parts])
    prisms = bounds.Prisms(rotation=cands.rotation[grasp], origin=cands.origin[grasp], sweep=moves,
                           radius=np.concatenate([p[2] for p in parts]), outline=outline,
                           z_low=np.concatenate([p[3] for p in parts]), z_high=np.concatenate([p[4] for p in parts]))
    return prisms, grasp


def tool_gaps(scene, prisms, owners_grasp: np.ndarray, n: int, fail_below: float,
              inside_check: bool = True) -> np.ndarray:
    """(n,) mm: per candidate row, the smallest lower-bound gap of its prisms to the scene (every
    solid and mesh); -inf for a prism whose centre lies inside a mesh."""
    gap = np.full(n, CLEARANCE_CAP_MM)
    if prisms is None or len(prisms) == 0:
        return gap
    solid = bounds.minimise(bounds.ToolVsSolids(prisms, scene.solids, CLEARANCE_CAP_MM), len(prisms),
                           CLEARANCE_CAP_MM, fail_below)
    owner_gap = solid.gap_mm
    if scene.meshes:
        mesh = bounds.minimise(bounds.MeshesVsTool(prisms, scene.forest, CLEARANCE_CAP_MM), len(prisms),
                              CLEARANCE_CAP_MM, fail_below)
        owner_gap = np.minimum(owner_gap, mesh.gap_mm)
        if inside_check:
            centre, _ = prisms.boxes()
            middle = prisms.to_scene(centre, np.arange(len(prisms)), np.zeros(len(prisms)))
            for solid_mesh in scene.meshes:
                owner_gap[solid_mesh.contains(middle)] = -np.inf
    np.minimum.at(gap, owners_grasp, owner_gap)
    return gap


def _retreat(grasps: GraspFile, scene, part_pose, cands: Candidates, rows: np.ndarray, options: PickOptions,
             touching: Contacts) -> np.ndarray:
    """(m,) mm: the smallest gap of the held part and the tool along each row's retreat."""
    c = options.clearance_mm
    if options.retreat == "up":
        direction = np.broadcast_to([0.0, 0.0, 1.0], (len(rows), 3))
    else:
        direction = cands.approach[rows]
    sweeps = grasps.retreat_mm * direction
    gap = part_retreat_gaps(grasps.part.tree, scene, part_pose, sweeps, touching, c)
    if options.retreat == "up":
        prisms, owner = tool_prisms(cands, rows, np.zeros(len(rows)), sweeps)
    elif grasps.retreat_mm > grasps.approach_mm:
        prisms, owner = tool_prisms(cands, rows, np.full(len(rows), grasps.retreat_mm))
    else:
        return gap   # backing out along the approach: the approach path holds the tool's motion
    position = np.searchsorted(rows, owner)
    return np.minimum(gap, tool_gaps(scene, prisms, position, len(rows), c, inside_check=False))


def _rank(cands: Candidates, rows: np.ndarray, clearance: np.ndarray) -> np.ndarray:
    """``rows`` best first: score, then tilt, then clearance, then tool order and file rank."""
    return np.lexsort((cands.rank[rows], cands.tool[rows], -np.round(clearance, 9), np.round(cands.tilt_deg[rows], 9),
                       -np.round(cands.score[rows], 9)))


def _targets(grasps: GraspFile, cands: Candidates, rows: np.ndarray, part_pose: np.ndarray, base: np.ndarray,
             options: PickOptions) -> tuple[list, np.ndarray]:
    """(targets, row): each row's robot targets in the base frame, as row ``row[i]`` of the
    RobotTargets ``targets[i]`` of its tool."""
    from cadgrasp.export.robot import robot_targets, transformed

    to_base = inverse(base) @ part_pose
    up = part_pose[:3, :3].T @ np.array([0.0, 0.0, 1.0]) if options.retreat == "up" else None
    out, at = [None] * len(rows), np.zeros(len(rows), dtype=np.int64)
    for k, entry in enumerate(cands.sets):
        mine = np.flatnonzero(cands.tool[rows] == k)
        if len(mine) == 0:
            continue
        subset = entry.grasps.take(cands.index[rows[mine]])
        targets = transformed(robot_targets(entry.tool, subset.positions, subset.quaternions,
                                            subset.extras.get("jaw_width"), grasps.approach_mm, grasps.retreat_mm,
                                            up), to_base)
        for row in mine:
            out[row] = targets
        at[mine] = np.arange(len(mine))
    return out, at


def pick(grasps: GraspFile, scene, part_pose: np.ndarray, options: PickOptions | None = None) -> PickAnswer:
    """The picks of ``grasps`` (a read grasp file) in ``scene`` (a read scene) with the part at
    ``part_pose`` (4, 4, part -> scene, rigid), under ``options`` (module doc)."""
    options = (options or PickOptions()).check()
    clock = time.perf_counter()
    timings = {}
    cands = candidates(grasps, part_pose, options)
    refused = dict.fromkeys(RULES, 0)
    alive = cands.tilt_deg <= options.max_tilt_deg + TILT_SLACK_DEG
    refused["tilt"] = int((~alive).sum())
    load_ok = _load_ok(grasps, cands, part_pose, options)
    refused["load"] = int((alive & ~load_ok).sum())
    alive &= load_ok
    robust = _robust(grasps, cands, options)
    refused["robustness"] = int((alive & ~robust).sum())
    alive &= robust
    rows = np.flatnonzero(alive)
    timings["tilt_load"] = time.perf_counter() - clock
    prisms, owner = tool_prisms(cands, rows, np.full(len(rows), grasps.approach_mm))
    gap = tool_gaps(scene, prisms, np.searchsorted(rows, owner), len(rows), options.clearance_mm)
    clear = gap >= options.clearance_mm
    refused["clearance"] = int((~clear).sum())
    rows, gap = rows[clear], gap[clear]
    timings["clearance"] = time.perf_counter() - clock - sum(timings.values())
    touching = contacts(grasps.part.tree, scene, part_pose, options.clearance_mm)
    warnings = [f"the part overlaps {name} by {depth:.1f} mm in the given pose: check the part pose and the scene"
                for name, depth in zip(touching.names, touching.overlap_mm) if depth > OVERLAP_WARNING_MM]
    if len(rows):
        gap = np.minimum(gap, _retreat(grasps, scene, part_pose, cands, rows, options, touching))
    free = gap >= options.clearance_mm
    refused["retreat"] = int((~free).sum())
    rows, gap = rows[free], gap[free]
    timings["retreat"] = time.perf_counter() - clock - sum(timings.values())
    order = _rank(cands, rows, gap)[: options.top]
    rows, gap = rows[order], gap[order]
    targets, at = _targets(grasps, cands, rows, part_pose, scene.base, options)
    tool, index, score, tilt = cands.tool[rows], cands.index[rows], cands.score[rows], cands.tilt_deg[rows]
    gap = np.minimum(gap, CLEARANCE_CAP_MM)
    picks = [Pick(set=cands.sets[tool[i]], index=int(index[i]), score=float(score[i]), tilt_deg=float(tilt[i]),
                  clearance_mm=float(gap[i]), targets=targets[i], row=int(at[i])) for i in range(len(rows))]
    timings["total"] = time.perf_counter() - clock
    return PickAnswer(picks=picks, refused=refused, considered=len(cands), part_pose=part_pose, base=scene.base,
                      options=options, grasp_file=grasps.path, scene_file=scene.path,
                      part_file=str(grasps.document.get("cad_file_path", grasps.part.path)), warnings=warnings,
                      timings_s=timings)
