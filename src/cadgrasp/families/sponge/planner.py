"""Foam pads: which samples a rectangular pad of w x h mm, compression d_p and minimum coverage p_c
can hold, at which rotation about the normal, and how far it may slide.

The test is the thesis's Algorithm 4 on the height map under the pad's footprint (a lattice of
w/res x h/res cells, res = the height-map resolution), with d_p the depth the planner counts a
surface as covered over (``FoamPad.planned_depth_mm``: the foam's usable depth, less than its
compressible depth ``penetration_mm`` since a surface must compress the foam to seal, less a margin):

* peak = the highest height in the footprint; if peak > d_p, something of the part stands above the
  pad (or the pad would not reach the sample) and the grasp fails: the free-approach filter, since
  the rays come from outside the part and see first whatever stands above;
* coverage = share of footprint cells whose height lies within d_p below the peak (a miss, -inf,
  is never covered), less a row and a column of cells when the footprint is only partly covered
  (the most a lattice count can overstate it: ``coverage_slack``); the grasp holds when coverage >= p_c.

Every sample is tried at each pad rotation (``FoamPad.rotations_deg``); the best-scoring rotation
is kept, so the exported quaternion carries it (tool +X along the pad's width).

Where the time goes: on plane faces no per-sample rays are cast (``plane``: one lattice per plane,
resampled once per rotation for all pads); on curved faces each sample gets one local lattice that
serves all rotations (``curved``). Both read their windows with the kernels of ``lattice``.

Positional margin: the pad is shifted by k x res mm (k = 1, 2, ... up to the margin cap) in 8
directions of its plane (along its edges and diagonals); the margin is the largest radius all of
whose shifts, and all smaller ones, still pass (coverage counted against max(p_c, the coverage the
force needs when the force comes from vacuum x covered area)). It is a multiple of res, 0 when a
1-res shift already fails. Peel torque barely changes over a few mm, so shifts do not re-test it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.core.frames import (
    matrices_from_axes, matrices_from_quaternions, quaternions_from_matrices, rotate_about,
    tangent_frames
)
from cadgrasp.core.grasps import GraspSet
from cadgrasp.core.physics import required_force_n, vacuum_force_n
from cadgrasp.families import loads
from cadgrasp.families.planning import PlanContext
from cadgrasp.families.sponge.curved import curved_step, evaluate_curved
from cadgrasp.families.sponge.lattice import TOL_MM, cells, coverage_slack, most_covered_share, safe_coverage
from cadgrasp.families.sponge.plane import CutTooShallow, PlaneEvaluation, PlaneGroup, plane_maps
from cadgrasp.families.sponge.spec import FoamPad
from cadgrasp.geometry.heightmap import cut_short_heights

#: ``footprint_coverage``'s rays end this far (mm) below the deepest cell that can count when the
#: footprint's top lies no lower than _TOP_FLOOR_MM under the contact plane (float32 ray ends).
_FOOTPRINT_SLACK_MM = 0.5
_TOP_FLOOR_MM = 0.5


@dataclass
class PadEvaluation:
    """One pad on every sample: the rotations tried, ``angles`` (R,) deg, and per sample and
    rotation (N, R) its peak (mm), coverage (0..1, on the safe side) and margin (mm; measured where
    the unshifted pad passes, -1 where not measured)."""

    angles: np.ndarray
    peak: np.ndarray
    coverage: np.ndarray
    margin: np.ndarray


def _hold_force(pad: FoamPad, coverage: np.ndarray):
    """Holding force (N): the rating when there is one, else vacuum x covered area; None: not rated."""
    if pad.rated_force_n is not None:
        return pad.rated_force_n
    if pad.vacuum_kpa is not None:
        return vacuum_force_n(pad.vacuum_kpa, coverage * pad.area_mm2)
    return None


def _force_coverage(ctx: PlanContext, pad: FoamPad) -> float:
    """Coverage the force check needs when the force is vacuum x covered area (else 0)."""
    if pad.rated_force_n is not None or pad.vacuum_kpa is None:
        return 0.0
    required = required_force_n(ctx.part.mass, ctx.options.acceleration, ctx.options.safety_factor)
    return float(required / vacuum_force_n(pad.vacuum_kpa, pad.area_mm2))


def evaluate(ctx: PlanContext, pad: FoamPad, groups: list[PlaneGroup] | None = None) -> PadEvaluation:
    """``pad`` on every sample (see PadEvaluation). ``groups``: the plane groups with their lattices,
    when made already (``plane.plane_maps``)."""
    return evaluate_pads(ctx, [pad], groups)[0]


def evaluate_pads(ctx: PlanContext, pads: list[FoamPad], groups: list[PlaneGroup] | None = None,
                  passing_only: bool = False) -> list[PadEvaluation]:
    """``evaluate`` of each pad; on plane faces the pads share the turned lattices. ``passing_only``
    (what ``plan`` reads): on plane faces, coverage and margin only where the pad can pass (0
    elsewhere); where it cannot, a peak only says whether it is within d_p (-inf) or not (+inf), and
    it is +inf once the sample's peak passed at another rotation, so whether a sample is obstructed
    at every rotation stays exact."""
    samples, h = ctx.samples, ctx.options.resolution_mm
    n = len(samples)
    if groups is None:
        groups = plane_maps(ctx, pads)
    results = []
    for pad in pads:
        r = len(pad.rotations_deg())
        results.append(PadEvaluation(pad.rotations_deg(), np.full((n, r), -np.inf), np.zeros((n, r)), np.zeros((n, r))))
    need_shift = [max(pad.min_coverage, _force_coverage(ctx, pad)) for pad in pads]
    plane_slack = [coverage_slack(pad, h) for pad in pads]
    # What ``plan`` reads of a pad whose force is fixed is settled by its first rotation that passes
    # with the full margin (``PlaneEvaluation``); a vacuum pad's force, and so its score, follows
    # its coverage at every rotation.
    settle = [slack if passing_only and (pad.rated_force_n is not None or pad.vacuum_kpa is None) else None
              for pad, slack in zip(pads, plane_slack)]
    needs = [need + slack for need, slack in zip(need_shift, plane_slack)]
    for group in groups:
        members, pmap = group.members, group.pmap
        try:
            planes = PlaneEvaluation(ctx, pads, pmap, pmap.coords(samples.points[members]), needs, passing_only,
                                     settle, group.below_mm is not None).run()
        except CutTooShallow:
            pmap = group.whole(ctx).pmap
            planes = PlaneEvaluation(ctx, pads, pmap, pmap.coords(samples.points[members]), needs, passing_only,
                                     settle).run()
        for result, windows, slack in zip(results, planes, plane_slack):
            result.peak[members] = windows.peak
            result.coverage[members] = safe_coverage(windows.coverage, slack)
            result.margin[members] = windows.margin
    curved = np.flatnonzero(~samples.planar)
    for pad, result, need in zip(pads, results, need_shift):
        curved_slack = coverage_slack(pad, curved_step(pad, h))
        windows = evaluate_curved(ctx, pad, curved, result.angles, need + curved_slack)
        result.peak[curved] = windows.peak
        result.coverage[curved] = safe_coverage(windows.coverage, curved_slack)
        result.margin[curved] = windows.margin
    return results


def outgrown(pad: FoamPad, extent: np.ndarray, resolution: float) -> bool:
    """True when no footprint of ``pad`` can reach its minimum coverage on a part whose box has
    sides ``extent`` (3,) mm, on the plane lattice (``resolution``) or the curved one."""
    best = max(most_covered_share(pad, extent, step) for step in (resolution, curved_step(pad, resolution)))
    return best < pad.min_coverage - 1e-9


def plan(ctx: PlanContext, tools: list[FoamPad]) -> list[GraspSet]:
    """Candidate grasps (before clustering) of every foam pad in ``tools``: one per sample, at its
    best-scoring pad rotation."""
    samples = ctx.samples
    if len(samples) == 0:
        return [GraspSet.empty(t, {"no_samples": 0}) for t in tools]
    skipped = {}
    for i, pad in enumerate(tools):
        # A part over the payload, or over a fixed force rating, fails at every sample: skip the maps.
        verdict = loads.unliftable(ctx.part, ctx.options, pad.max_payload_kg, pad.rated_force_n)
        if verdict is not None:
            skipped[i] = GraspSet.empty(pad, {verdict: len(samples)}, len(samples))
    able = [pad for i, pad in enumerate(tools) if i not in skipped]
    # One set of plane maps, wide enough for the largest pad, serves every pad.
    evaluated = iter(evaluate_pads(ctx, able, plane_maps(ctx, tools), passing_only=True) if able else [])
    x0, _ = tangent_frames(samples.normals)
    return [skipped[i] if i in skipped else _grasps(ctx, pad, next(evaluated), x0) for i, pad in enumerate(tools)]


@dataclass
class _Checks:
    """The load checks of one pad at every rotation: per sample and rotation (N, R) the force
    check and score, and the check arrays of each rotation (``loads.load_checks``)."""

    force_ok: np.ndarray
    scores: np.ndarray
    by_rotation: list

    def stacked(self, name: str) -> np.ndarray:
        """(N, R): one check array of every rotation."""
        return np.column_stack([c[name] for c in self.by_rotation])


def _load_checks(ctx: PlanContext, pad: FoamPad, evaluation: PadEvaluation) -> _Checks:
    samples, cap = ctx.samples, ctx.options.margin_cap_mm
    scores, force_ok, by_rotation = [], [], []
    for col in range(len(evaluation.angles)):
        checks = loads.load_checks(ctx, samples.points, samples.normals, _hold_force(pad, evaluation.coverage[:, col]),
                                    pad.rated_torque_nm, pad.max_payload_kg)
        by_rotation.append(checks)
        force_ok.append(checks["force_ok"])
        scores.append(loads.score(ctx, checks, np.minimum(evaluation.margin[:, col], cap)))
    return _Checks(np.column_stack(force_ok), np.column_stack(scores), by_rotation)


def _grasps(ctx: PlanContext, pad: FoamPad, evaluation: PadEvaluation, x0: np.ndarray) -> GraspSet:
    """The pad's candidate grasps: the samples where some rotation passes every test, each at its
    best-scoring rotation (ties: the smallest angle); ``x0`` (N, 3): the samples' frames' x axes."""
    samples, opts = ctx.samples, ctx.options
    angles, coverage, margin = evaluation.angles, evaluation.coverage, evaluation.margin
    peak_ok = evaluation.peak <= pad.planned_depth_mm + TOL_MM
    geometry_ok = peak_ok & (coverage >= pad.min_coverage - 1e-9)
    checks = _load_checks(ctx, pad, evaluation)
    first = checks.by_rotation[0]  # torque and payload do not depend on the rotation
    torque_ok, payload_ok = first["torque_ok"], first["payload_ok"]
    ok = geometry_ok & checks.force_ok & torque_ok[:, None] & payload_ok & (margin >= 0)
    best = np.argmax(np.where(ok, np.round(checks.scores, 9), -np.inf), axis=1)
    keep = np.flatnonzero(ok.any(axis=1))
    geometry_any = geometry_ok.any(axis=1)
    rejected = loads.rejection_counts({
        "obstructed": int((~peak_ok.any(axis=1)).sum()),
        "low_coverage": int((peak_ok.any(axis=1) & ~geometry_any).sum()),
        "torque": int((geometry_any & ~torque_ok).sum()),
        "force": int((geometry_any & torque_ok & ~(geometry_ok & checks.force_ok).any(axis=1)).sum()),
    }, payload_ok, len(samples))
    col = best[keep]
    pick = (keep, col)
    x_axes = rotate_about(x0[keep], samples.normals[keep], np.radians(angles[col]))
    quaternions = quaternions_from_matrices(matrices_from_axes(x_axes, samples.normals[keep]))
    return GraspSet(
        tool=pad, positions=samples.points[keep], approach=samples.normals[keep], quaternions=quaternions,
        torque_nm=checks.stacked("torque_nm")[pick], score=checks.scores[pick], face=samples.face[keep],
        score_parts={"torque_ratio": checks.stacked("torque_ratio")[pick],
                     "force_safety_factor": checks.stacked("force_safety_factor")[pick],
                     "margin_mm": np.minimum(margin[pick], opts.margin_cap_mm)},
        extras={"coverage": coverage[pick], "rotation_deg": angles[col].astype(float)},
        rejected=rejected, n_samples=len(samples))


def verify(ctx: PlanContext, grasps: GraspSet) -> np.ndarray:
    """Re-test grasps in their exported pose, on a footprint grid at least as fine as the plane
    lattice (``_verify_step``), and set their coverage to the re-tested share.

    The plane lattice resamples the footprint to the nearest map cell and states coverage on the
    safe side (``coverage_slack``: up to 1/15 of a 30 mm pad); on curved faces ``evaluate`` works on
    a coarser lattice (see ``curved.curved_step``) that can miss a thin wall standing above the pad
    (caxif_pm4_pump_assembly: a Foam-110 grasp at coverage 0.51 on the coarse lattice, 0.21 at
    0.25 mm). The pipeline calls this on the few grasps that survive clustering; it returns the mask
    of those that still pass, at the coverage the seal model (and the simulation's own test) sees."""
    ok = np.ones(len(grasps), dtype=bool)
    if len(grasps) == 0:
        return ok
    pad = grasps.tool
    (planned, usable), top = footprint_coverage(ctx, pad, grasps.positions, grasps.approach,
                                                matrices_from_quaternions(grasps.quaternions)[:, :, 0],
                                                (pad.planned_depth_mm, pad.usable_depth_mm))
    need = max(pad.min_coverage, _force_coverage(ctx, pad))
    ok = (top <= pad.planned_depth_mm + TOL_MM) & (planned >= need - 1e-9)
    # Written: the share that seals (over the usable depth, as the simulation's test counts it); the
    # planner passed it on the share within its margin, at most that.
    grasps.extras["coverage"] = usable
    if pad.rated_force_n is None and pad.vacuum_kpa is not None and "force_safety_factor" in grasps.score_parts:
        load = required_force_n(ctx.part.mass, ctx.options.acceleration, 1.0)
        grasps.score_parts["force_safety_factor"] = vacuum_force_n(pad.vacuum_kpa, planned * pad.area_mm2) / load
    return ok


def _verify_step(pad: FoamPad, resolution: float) -> float:
    """Footprint grid step of the exact re-test, mm: the height-map resolution, finer for a small
    pad so that an edge across it moves the count by under 1 % of the footprint."""
    return min(resolution, min(pad.width_mm, pad.height_mm) / 60.0)


def footprint_coverage(ctx: PlanContext, pad: FoamPad, points, axes, x_axes, depths, step: float | None = None,
                       chunk: int = 32):
    """The pad centred on ``points`` (K, 3) mm along ``axes`` (K, 3), width along ``x_axes`` (K, 3):
    (covered shares (D, K) of a grid over its footprint within each of ``depths`` (D,) mm of the
    highest point under it, that highest point (K,) mm above the contact plane). One ray per cell."""
    step = _verify_step(pad, ctx.options.resolution_mm) if step is None else step
    nw, nh = max(1, int(round(pad.width_mm / step))), max(1, int(round(pad.height_mm / step)))
    u = (np.arange(nw) - (nw - 1) / 2.0) * (pad.width_mm / nw)
    v = (np.arange(nh) - (nh - 1) / 2.0) * (pad.height_mm / nh)
    offsets = np.column_stack([np.repeat(u, nh), np.tile(v, nw)])
    covered, top = np.zeros((len(depths), len(points))), np.zeros(len(points))
    # A covered cell lies at most the deepest depth below the top, so where the top is at least
    # -_TOP_FLOOR_MM every cell that counts lies above the rays' ends, which are cut there (rays
    # running on past the part cost more); a footprint whose top reads lower is cast again whole.
    below = max(depths) + TOL_MM + _TOP_FLOOR_MM + _FOOTPRINT_SLACK_MM
    for start in range(0, len(points), chunk):
        rows = np.arange(start, min(start + chunk, len(points)))
        heights = cut_short_heights(ctx.caster, points[rows], axes[rows], offsets, below,
                                    lambda cut: ~(cut.max(axis=1) >= -_TOP_FLOOR_MM), x_axes=x_axes[rows])
        top[rows] = heights.max(axis=1)
        for d, depth in enumerate(depths):
            covered[d, rows] = (heights >= (top[rows] - depth - TOL_MM)[:, None]).mean(axis=1)
    return covered, top


def perturbed_pass(ctx: PlanContext, grasps: GraspSet, positions: np.ndarray, axes: np.ndarray,
                   x_axes: np.ndarray) -> np.ndarray:
    """(K, M) bool: which of M perturbed placements (positions, approach axes and x axes, each
    (K, M, 3), part frame; ``planning.robust``) of each of the K grasps still pass the planner's
    tests: the pad lands where its perturbed axis meets the part and, tested along that axis on the
    curved-face lattice (``curved.curved_step``, coverage on the safe side), nothing under it stands
    above the planned depth and the covered share reaches what the grasp needs; then the load
    checks along the perturbed axis."""
    from cadgrasp.geometry import surface

    pad = grasps.tool
    k, m = positions.shape[:2]
    flat_axes, flat_x = axes.reshape(-1, 3), x_axes.reshape(-1, 3)
    contacts, triangles = surface.land(ctx.caster, positions.reshape(-1, 3), flat_axes,
                                       pad.planned_depth_mm + 10.0)
    ok = triangles >= 0
    step = curved_step(pad, ctx.options.resolution_mm)
    covered = np.zeros(len(contacts))
    rows = np.flatnonzero(ok)
    if len(rows):
        (share,), top = footprint_coverage(ctx, pad, contacts[rows], flat_axes[rows], flat_x[rows],
                                           (pad.planned_depth_mm,), step=step, chunk=256)
        covered[rows] = safe_coverage(share, coverage_slack(pad, step))
        ok[rows] &= top <= pad.planned_depth_mm + TOL_MM
    ok &= covered >= max(pad.min_coverage, _force_coverage(ctx, pad)) - 1e-9
    checks = loads.load_checks(ctx, contacts, flat_axes, _hold_force(pad, covered), pad.rated_torque_nm,
                               pad.max_payload_kg)
    ok &= checks["torque_ok"] & checks["force_ok"] & checks["payload_ok"]
    return ok.reshape(k, m)
