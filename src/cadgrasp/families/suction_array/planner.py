"""Suction arrays: where a frame of cups holds the part, with which cups sealed.

Placements and the heights under each cup centre: ``placements``.

Each cup, at its own centre, is tested with the suction family's height-map test
(``suction.planner``: the distance to the nearest cell lying more than d_p from the cup's plane,
less the lattice allowance and the cup's radius, is its positional margin), along the array's
approach:

* plungers: the frame comes down until the highest cup has used its whole ``stroke_mm``, so a cup
  whose surface lies lower than that by e hangs e above it. Its lip, compressed by up to d_p,
  still reaches when e <= d_p: it is tested with d_p - e (rounded down to quarters of d_p), which
  keeps its whole disk within the band the lip can reach; beyond, it does not seal;
* on a plane face's placement every cup is tested on the plane map at the level its surface lies
  (``suction.planner.plane_bad_distance``; the map's distance transform settles the cups whose seal
  the exact distance cannot change, and bounds their margins from below); a cup at a level few
  others share, and every cup of a curved face's placement, on a local map of its own cast down
  the approach at its centre (``suction.planner.local_bad_distance``).

A cup seals when its margin is at least ``min_margin_mm`` on a plane map (as a single cup's), or
positive on a local map. The holding set is the sealed cups (``valve_per_cup``: at least
``min_sealed``) or every cup (``shared``: one leak loses the vacuum of all).

Loads (``statics``): the pull m (g + a) at the centre of mass along the approach, shared among the
holding cups as a rigid frame on elastic lips shares it; each cup's pull times S within its holding
force, its own peel moment within its rated torque, no cup pushed.

Score: the family score (``core.scoring``) with the torque ratio the tilting moment of the load
about the holding cups' centroid over what they can resist about it (the cups' forces / S at their
levers plus their torques: for one cup, its peel torque over its rating), the force safety factor
of the most loaded cup, the smallest margin of the holding cups; times 0.5 + 0.5 x the share of
cups sealed. Per sample the best placement (turn and anchor) is kept; clustering is the cups'.
"""
from __future__ import annotations

import dataclasses

import numpy as np
from scipy import ndimage

from cadgrasp.core import physics, scoring
from cadgrasp.core.frames import matrices_from_axes, quaternions_from_matrices
from cadgrasp.core.grasps import GraspSet
from cadgrasp.families import loads
from cadgrasp.families.planning import PlanContext
from cadgrasp.families.suction.planner import edge_slack, local_bad_distance, plane_bad_distance
from cadgrasp.families.suction_array import clearance, placements, statics
from cadgrasp.families.suction_array.placements import LEVEL_TOL_MM, Placements
from cadgrasp.families.suction_array.spec import SuctionArray
from cadgrasp.geometry.heightmap import local_heights

#: Cups at one level of a plane map, at least, for that level to be tested on the map.
_MAP_LEVEL_CUPS = 32
#: A cup hanging e above its surface is tested with d_p - e rounded down to these steps of d_p.
_LIP_STEPS = 4
#: The record each grasp keeps per cup, in layout order (``extras["cups"]``).
CUP_RECORD = np.dtype([("position", "f8", (3,)), ("sealed", "?"), ("load_n", "f8")])


def plan(ctx: PlanContext, tools: list[SuctionArray]) -> list[GraspSet]:
    """Candidate grasps (before clustering) of every array in ``tools``."""
    return [_plan_tool(ctx, tool) for tool in tools]


def _plan_tool(ctx: PlanContext, tool: SuctionArray) -> GraspSet:
    samples = ctx.samples
    if len(samples) == 0:
        return GraspSet.empty(tool, {"no_samples": 0})
    if tool.max_payload_kg is not None and ctx.part.mass_kg > tool.max_payload_kg:
        counts = {"no_flat_area": 0, "torque": 0, "force": 0}
        return GraspSet.empty(tool, loads.rejection_counts(counts, False, len(samples)), len(samples))
    stages = np.zeros((len(samples), 3), dtype=bool)   # per sample: some placement fits, ... holds
    chosen = []
    for batch, pmap in placements.batches(ctx, tool):
        best, passed = _evaluate(ctx, tool, batch, pmap)
        np.logical_or.at(stages, batch.sample, passed)
        if best is not None:
            chosen.append(best)
    return _grasp_set(ctx, tool, chosen, stages)


# --- the cups -----------------------------------------------------------------------------------

def _levels(tool: SuctionArray, heights: np.ndarray):
    """Where the plungers put each lip: (M, n) how far e (mm) it hangs above its surface (inf where
    it misses the part), whether it reaches (e <= d_p), the d_p left to test it with, and (M,) the
    frame's rest level (mm)."""
    rest = heights.max(axis=1) - tool.stroke_mm
    with np.errstate(invalid="ignore"):
        hang = np.maximum(rest[:, None] - heights, 0.0)      # NaN where no cup touches at all
    hang[hang <= LEVEL_TOL_MM] = 0.0
    dp = tool.penetrations_mm
    reaches = hang <= dp
    left = np.where(reaches, np.floor((1.0 - hang / dp) * _LIP_STEPS + 1e-9) / _LIP_STEPS * dp, 0.0)
    return hang, reaches & (left > 0), left, rest


def _cup_margins(ctx: PlanContext, tool: SuctionArray, batch: Placements, pmap, reaches, dp_left, hang):
    """(M, n) positional margins (mm; -inf where not tested: the cups that do not reach) and (M, n)
    bool: tested on the plane map (True) or on a local map.

    On a plane map every cup is tested on the map at the level its surface lies (a parallel face
    above or below is one level; the map is cast along the approach, so the test is the cup's own
    wherever it lands), one level and d_p at a time; levels held by fewer than ``_MAP_LEVEL_CUPS``
    cups (a sloped or curved landing: every cup its own level) and every cup of a curved face's
    placement get local maps."""
    opts = ctx.options
    h = opts.resolution_mm
    radii = tool.radii_mm
    reach = placements.cup_reach(tool, opts)
    margin = np.full(batch.heights.shape, -np.inf)
    on_map = np.zeros(reaches.shape, dtype=bool)
    if pmap is not None:
        rows, cols = np.nonzero(reaches)
        for members, level, dp in _levels_on_map(batch.heights[rows, cols], dp_left[rows, cols]):
            r, c = rows[members], cols[members]
            shifted = _cropped(pmap, batch.ab[r, c], reach + opts.margin_cap_mm + 2 * h, level)
            needs = radii[c] + edge_slack(h)
            margin[r, c] = _map_distance(shifted, batch.ab[r, c], dp, reach, needs + opts.min_margin_mm,
                                         needs + opts.margin_cap_mm) - radii[c]
            on_map[r, c] = True
    sealed = on_map & (margin - edge_slack(h) >= opts.min_margin_mm)
    _local_margins(ctx, tool, batch, margin, sealed, reaches & ~on_map, dp_left)
    return margin - edge_slack(h), on_map


def _still_needed(tool: SuctionArray, sealed: np.ndarray, pending: np.ndarray) -> np.ndarray:
    """(M, n) bool: the cups of ``pending`` (M, n) worth testing: those of placements where the cups
    already ``sealed`` (M, n) and all of the pending ones together could make the holding set (the
    others fail whatever the tests say, so their cups' rays are not cast)."""
    return pending & (sealed.sum(axis=1) + pending.sum(axis=1) >= tool.needed)[:, None]


def _local_margins(ctx: PlanContext, tool: SuctionArray, batch: Placements, margin, sealed, pending,
                   dp_left) -> None:
    """Fill ``margin`` (M, n) mm (before the edge slack) of the ``pending`` (M, n) cups from local
    maps of their own, cast down the approach at each cup's landing, for the placements where they
    and the cups already ``sealed`` (M, n) could still make the holding set (``_still_needed``)."""
    radii = tool.radii_mm
    reach = placements.cup_reach(tool, ctx.options)
    pending = _still_needed(tool, sealed, pending)
    rows, cols = np.nonzero(pending)
    if len(rows) == 0:
        return
    placed, slot = np.unique(rows, return_inverse=True)
    centres = batch.cups(tool.offsets_mm, placed)[slot.ravel(), cols]
    landing = centres + batch.heights[rows, cols, None] * batch.z[rows]
    # Four rays on each lip's rim first: a rim point off the lip's band fails the cup whatever the
    # rest of its map holds (it lies within the disk the test requires clear).
    keep = _rims_level(ctx, landing, batch.z[rows], batch.x[rows], radii[cols], dp_left[rows, cols])
    pending[rows[~keep], cols[~keep]] = False
    keep = _still_needed(tool, sealed, pending)[rows, cols]
    rows, cols, landing = rows[keep], cols[keep], landing[keep]
    if len(rows) == 0:
        return
    levels = sorted(set(dp_left[rows, cols].tolist()))
    distance = local_bad_distance(ctx, landing, batch.z[rows], reach, levels, float(radii.min()))
    stacked = np.stack([distance[v] for v in levels])
    margin[rows, cols] = stacked[np.searchsorted(levels, dp_left[rows, cols]), np.arange(len(rows))] - radii[cols]


def _rims_level(ctx: PlanContext, landing, z, x, radii, dp) -> np.ndarray:
    """(m,) bool: the four points of each lip's rim (radius ``radii`` (m,) about ``landing`` (m, 3),
    along ``x`` and across it) lie within ``dp`` (m,) of the lip's plane."""
    keep = np.zeros(len(landing), dtype=bool)
    for radius in np.unique(radii):
        rows = np.flatnonzero(radii == radius)
        rim = radius * np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
        heights = local_heights(ctx.caster, landing[rows], z[rows], rim, x_axes=x[rows])
        keep[rows] = np.all(np.abs(heights) <= dp[rows, None], axis=1)
    return keep


def _cropped(pmap, ab: np.ndarray, around: float, level: float):
    """The part of a plane map within ``around`` mm of the points ``ab`` (m, 2), its heights taken
    from ``level`` mm: every cell a cup test there reads (each looks at most ``around`` mm from its
    cup), so a test on it gives the whole map's answer, and the distance transform and the exact
    test work on that window only (the cups of one level lie on one face of the part)."""
    lo = np.floor((ab.min(axis=0) - around - np.array([pmap.a0, pmap.b0])) / pmap.h).astype(int)
    hi = np.ceil((ab.max(axis=0) + around - np.array([pmap.a0, pmap.b0])) / pmap.h).astype(int) + 1
    lo = np.clip(lo, 0, pmap.heights.shape)
    hi = np.clip(hi, lo + 1, pmap.heights.shape)
    window = pmap.heights[lo[0]:hi[0], lo[1]:hi[1]]
    return dataclasses.replace(pmap, a0=pmap.a0 + lo[0] * pmap.h, b0=pmap.b0 + lo[1] * pmap.h,
                               heights=window - level if level else window)


def _levels_on_map(heights: np.ndarray, dp: np.ndarray):
    """[(members, level mm, d_p mm), ...]: the cups (indices into ``heights`` (m,)) that share a
    level (to 1e-3 mm) and a d_p, for the groups of at least ``_MAP_LEVEL_CUPS``."""
    level = np.round(heights, 3)
    steps = np.unique(dp)
    code = np.rint(level * 1000).astype(np.int64) * len(steps) + np.searchsorted(steps, dp)
    order = np.argsort(code, kind="stable")
    sorted_code = code[order]
    starts = np.flatnonzero(np.r_[True, sorted_code[1:] != sorted_code[:-1]])
    ends = np.r_[starts[1:], len(code)]
    return [(order[a:b], float(level[order[a]]), float(dp[order[a]]))
            for a, b in zip(starts, ends) if b - a >= _MAP_LEVEL_CUPS]


def _map_distance(pmap, ab: np.ndarray, dp: float, reach: float, seals: np.ndarray, enough: np.ndarray):
    """Distances (m,) mm from points ``ab`` (m, 2) to the nearest bad cell of one plane map: the
    suction family's test (``plane_bad_distance``) where its answer decides whether the cup seals,
    elsewhere the bound the map's distance transform gives.

    The transform gives each cell's distance to the nearest bad cell; a point a distance e from
    its nearest cell lies within e of that, above or below. Where even the upper bound is less than
    ``seals`` (m,) mm the cup fails, and where the lower bound reaches it, it seals: the exact test
    is asked only in between. A sealed cup's distance is the lower bound (within half a cell's
    diagonal of the exact one, on the safe side), inf where that exceeds ``enough`` (m,) mm (its
    margin is beyond the cap)."""
    bad = ~(np.abs(pmap.heights) <= dp)
    if not bad.any():
        return np.full(len(ab), np.inf)
    edt = ndimage.distance_transform_edt(~bad) * pmap.h
    cells = pmap.cell_of(ab)
    off = np.hypot(*(ab - pmap.cell_centres(cells)).T)
    at = edt[cells[:, 0], cells[:, 1]]
    low, high = at - off, at + off
    out = np.where(low >= enough, np.inf, low)
    unsure = np.flatnonzero((low < seals) & (high >= seals))
    if len(unsure):
        out[unsure] = plane_bad_distance(pmap, ab[unsure], dp, reach)
    return out


# --- loads and score ----------------------------------------------------------------------------

def _lips_level(heights, rest, sealed):
    """(M,) the level (mm, along the approach from the frame centre's plane) of the lowest sealed
    lip: where the grasp's position lies."""
    lips = np.maximum(heights, rest[:, None])
    return np.where(sealed, lips, np.inf).min(axis=1)


def _statics(ctx: PlanContext, tool: SuctionArray, batch: Placements, position, sealed):
    """Per placement: cup pulls (M, n) N, cup peel moments (M, n) N*m, and the checks."""
    part, opts = ctx.part, ctx.options
    weight = physics.lift_load_n(part.mass, opts.acceleration)
    y = np.cross(batch.z, batch.x)
    rel = part.centre_of_mass - position
    com = np.column_stack([np.einsum("kj,kj->k", rel, batch.x),
                           np.einsum("kj,kj->k", rel, y), np.einsum("kj,kj->k", rel, batch.z)])
    down = np.broadcast_to(np.array([0.0, 0.0, -1.0]), (len(batch), 1, 3))
    force, moment = statics.lift_wrench(weight, com, down)
    cup = statics.share(force, moment, tool.offsets_mm, tool.radii_mm, sealed, lateral=False)
    pull, peel = cup.pull_n[:, 0], cup.bending_nm[:, 0]
    hold, torque = tool.hold_n(), tool.torque_nm()
    s = opts.safety_factor
    force_ok = ~(sealed & ~np.isnan(hold) & (s * pull > hold + 1e-9)).any(axis=1)
    torque_ok = ~(sealed & ~np.isnan(torque) & (peel > torque + 1e-12)).any(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        factors = np.where(sealed & (pull > 1e-9) & ~np.isnan(hold), hold / pull, np.inf)
    force_sf = factors.min(axis=1) if not np.isnan(hold).all() else np.full(len(batch), np.nan)
    ratio = _tilt_ratio(ctx, tool, com[:, :2], sealed, weight)
    return pull, peel, {"force_ok": force_ok, "torque_ok": torque_ok, "force_safety_factor": force_sf,
                        "torque_ratio": ratio}


def _tilt_ratio(ctx: PlanContext, tool: SuctionArray, com_xy, sealed, weight):
    """(M,) the load's moment about the holding cups' centroid over what they resist about it: the
    cups' forces / S at their levers plus their rated torques (a cup without a torque rating: its
    force times its radius). Without force ratings: the lever over the part's radius."""
    offsets, w = tool.offsets_mm, tool.radii_mm ** 2
    cw = sealed * w
    centroid = (cw @ offsets) / cw.sum(axis=1, keepdims=True)
    lever = com_xy - centroid
    distance = np.hypot(*lever.T)
    hold = tool.hold_n()
    if np.isnan(hold).any():
        return distance / max(ctx.caster.bounding_radius, 1e-9)
    unit = lever / np.maximum(distance, 1e-12)[:, None]
    arms = np.abs(np.einsum("knj,kj->kn", offsets[None] - centroid[:, None], unit)) / 1000.0
    torque = np.where(np.isnan(tool.torque_nm()), hold * tool.radii_mm / 1000.0, tool.torque_nm())
    capacity = (sealed * (hold / ctx.options.safety_factor * arms + torque)).sum(axis=1)
    return weight * distance / 1000.0 / capacity


def _evaluate(ctx: PlanContext, tool: SuctionArray, batch: Placements, pmap):
    """The best placement per sample of one batch (a dict of arrays, or None) and (M, 3) stages
    passed per placement: geometry, + torque, + force."""
    passed = np.zeros((len(batch), 3), dtype=bool)
    keep, sealed, margin, rest = _geometry(ctx, tool, batch, pmap)
    held = np.flatnonzero(_plungers_stay(ctx, tool, batch.take(keep), pmap, sealed, rest))
    keep, sealed, margin, rest = keep[held], sealed[held], margin[held], rest[held]
    level = _lips_level(batch.heights[keep], rest, sealed)
    if pmap is not None and len(keep):
        origin_ab = np.column_stack([batch.origin[keep] @ pmap.e1, batch.origin[keep] @ pmap.e2])
        clear = np.flatnonzero(clearance.plane_clears(pmap, tool, origin_ab, batch.turn_deg[keep], level))
        keep, sealed, margin, level = keep[clear], sealed[clear], margin[clear], level[clear]
    passed[keep, 0] = True
    if len(keep) == 0:
        return None, passed
    batch = batch.take(keep)
    position = batch.origin + level[:, None] * batch.z
    pull, peel, checks = _statics(ctx, tool, batch, position, sealed)
    passed[keep, 1] = checks["torque_ok"]
    passed[keep, 2] = checks["torque_ok"] & checks["force_ok"]
    good = np.flatnonzero(passed[keep, 2])
    if len(good) == 0:
        return None, passed
    opts = ctx.options
    cup_margin = np.where(sealed, np.minimum(margin, opts.margin_cap_mm), np.inf).min(axis=1)
    share = sealed.sum(axis=1) / tool.n_cups
    score = scoring.combine(checks["torque_ratio"], cup_margin, checks["force_safety_factor"],
                            opts.margin_cap_mm, opts.safety_factor) * (0.5 + 0.5 * share)
    pick = good[_best_per_sample(batch.sample[good], score[good], np.arange(len(good)))]
    return {"sample": batch.sample[pick], "position": position[pick], "x": batch.x[pick], "z": batch.z[pick],
            "turn": batch.turn_deg[pick], "score": score[pick], "torque": peel[pick].max(axis=1),
            "torque_ratio": checks["torque_ratio"][pick], "force_sf": checks["force_safety_factor"][pick],
            "margin": cup_margin[pick], "sealed_share": share[pick],
            "cups": _cup_records(tool, batch.take(pick), level[pick], sealed[pick], pull[pick])}, passed


def _geometry(ctx: PlanContext, tool: SuctionArray, batch: Placements, pmap):
    """The placements whose holding set is enough (index (m,)), and for them (m, n) which cups
    seal, (m, n) their margins (mm) and (m,) the frame's rest level (mm)."""
    hang, reaches, dp_left, rest = _levels(tool, batch.heights)
    worth = np.flatnonzero(reaches.sum(axis=1) >= tool.needed)
    sub = batch.take(worth)
    margin, on_map = _cup_margins(ctx, tool, sub, pmap, reaches[worth], dp_left[worth], hang[worth])
    sealed = np.where(on_map, margin >= ctx.options.min_margin_mm, margin > 0)
    fits = np.flatnonzero(sealed.sum(axis=1) >= tool.needed)
    return worth[fits], sealed[fits], margin[fits], rest[worth[fits]]


def _plungers_stay(ctx: PlanContext, tool: SuctionArray, batch: Placements, pmap, sealed, rest) -> np.ndarray:
    """(m,) bool: no cup that does not seal pushes its plunger higher than the cups' centres did
    (its lip, compressed, stops at the highest point under it, which may lie off its centre: a cup
    straddling an edge), so the frame comes down to ``rest`` as planned. On a plane map the highest
    point under a lip is the map's maximum over the square around it; elsewhere a coarse disk of rays
    (``clearance.lip_tops``)."""
    if len(batch) == 0:
        return np.zeros(0, dtype=bool)
    top = rest + tool.stroke_mm
    push = np.full(sealed.shape, -np.inf)
    for radius in np.unique(tool.radii_mm):
        cols = np.flatnonzero(tool.radii_mm == radius)
        rows, which = np.nonzero(~sealed[:, cols])
        if len(rows) == 0:
            continue
        c = cols[which]
        if pmap is not None:
            pooled = clearance.pooled(pmap, 2 * int(np.ceil(radius / pmap.h)) + 1)
            highest = placements.map_heights(pooled, batch.ab[rows, c][:, None, :])[:, 0]
        else:
            centres = batch.cups(tool.offsets_mm, rows)[np.arange(len(rows)), c]
            highest = clearance.lip_tops(ctx, centres, batch.z[rows], batch.x[rows], radius)
        push[rows, c] = highest - tool.penetrations_mm[c]
    return push.max(axis=1) <= top + LEVEL_TOL_MM


def _cup_records(tool: SuctionArray, batch: Placements, level, sealed, pull) -> np.ndarray:
    """(M, n) ``CUP_RECORD``: where each lip centre lands (a cup off the part: on the lowest lips'
    level), whether it seals, its share of the pull (N)."""
    heights = np.where(np.isfinite(batch.heights), batch.heights, level[:, None])
    cups = np.zeros(sealed.shape, dtype=CUP_RECORD)
    cups["position"] = batch.cups(tool.offsets_mm) + heights[..., None] * batch.z[:, None, :]
    cups["sealed"] = sealed
    cups["load_n"] = np.where(sealed, pull, 0.0)
    return cups


def _best_per_sample(sample, score, order):
    """Index of the best-scoring entry per sample (ties: the first), in sample order."""
    ranked = np.lexsort((order, -np.round(score, 9), sample))
    first = np.r_[True, sample[ranked][1:] != sample[ranked][:-1]]
    return ranked[first]


def _grasp_set(ctx: PlanContext, tool: SuctionArray, chosen: list, stages) -> GraspSet:
    samples = ctx.samples
    rejected = loads.rejection_counts({"no_flat_area": int((~stages[:, 0]).sum()),
                                       "torque": int((stages[:, 0] & ~stages[:, 1]).sum()),
                                       "force": int((stages[:, 1] & ~stages[:, 2]).sum())}, True, len(samples))
    if not chosen:
        return GraspSet.empty(tool, rejected, len(samples))
    joined = {key: np.concatenate([c[key] for c in chosen]) for key in chosen[0]}
    order = np.argsort(joined["sample"], kind="stable")
    g = {key: value[order] for key, value in joined.items()}
    quaternions = quaternions_from_matrices(matrices_from_axes(g["x"], g["z"]))
    return GraspSet(tool=tool, positions=g["position"], approach=g["z"], quaternions=quaternions,
                    torque_nm=g["torque"], score=g["score"], face=samples.face[g["sample"]],
                    score_parts={"torque_ratio": g["torque_ratio"], "force_safety_factor": g["force_sf"],
                                 "margin_mm": g["margin"], "sealed_share": g["sealed_share"]},
                    extras={"cups": g["cups"], "rotation_deg": g["turn"]}, rejected=rejected,
                    n_samples=len(samples))

