"""Foam pads: which samples a rectangular pad of w x h mm, compression d_p and minimum coverage p_c
can hold, at which rotation about the normal, and how far it may slide.

The test is the thesis's Algorithm 4 on the height map under the pad's footprint (a lattice of
w/res x h/res cells, res = the height-map resolution):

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
from cadgrasp.families.sponge.plane import PlaneEvaluation, PlaneGroup, plane_maps
from cadgrasp.families.sponge.spec import FoamPad
from cadgrasp.geometry.heightmap import local_heights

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
    for group in groups:
        members, pmap = group.members, group.pmap
        planes = PlaneEvaluation(ctx, pads, pmap, pmap.coords(samples.points[members]),
                                 [need + slack for need, slack in zip(need_shift, plane_slack)], passing_only).run()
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
    peak_ok = evaluation.peak <= pad.penetration_mm + TOL_MM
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
    """Re-test grasps on curved faces at the full height-map resolution, in their exported pose.

    On curved faces ``evaluate`` works on a coarser lattice (see ``curved.curved_step``) that can miss a
    thin wall standing above the pad (caxif_pm4_pump_assembly: a Foam-110 grasp at coverage 0.51 on
    the coarse lattice, 0.21 at 0.25 mm). The pipeline calls this on the few grasps that survive
    clustering; it returns the mask of those that still pass, and lowers their coverage to the
    re-tested value where that is smaller."""
    ok = np.ones(len(grasps), dtype=bool)
    flat_faces = np.unique(ctx.samples.face[ctx.samples.planar])
    todo = np.flatnonzero(~np.isin(grasps.face, flat_faces))
    if len(todo) == 0:
        return ok
    pad, h = grasps.tool, ctx.options.resolution_mm
    nw, nh = cells(pad, h)
    u = (np.arange(nw) - (nw - 1) / 2.0) * (pad.width_mm / nw)
    v = (np.arange(nh) - (nh - 1) / 2.0) * (pad.height_mm / nh)
    offsets = np.column_stack([np.repeat(u, nh), np.tile(v, nw)])
    rotation = matrices_from_quaternions(grasps.quaternions[todo])
    heights = local_heights(ctx.caster, grasps.positions[todo], grasps.approach[todo], offsets,
                            x_axes=rotation[:, :, 0])
    top = heights.max(axis=1)
    covered = (heights >= (top - pad.penetration_mm - TOL_MM)[:, None]).mean(axis=1)
    coverage = safe_coverage(covered, coverage_slack(pad, h))
    passes = (top <= pad.penetration_mm + TOL_MM) & (coverage >= max(pad.min_coverage, _force_coverage(ctx, pad)) - 1e-9)
    ok[todo] = passes
    grasps.extras["coverage"][todo] = np.minimum(grasps.extras["coverage"][todo], coverage)
    return ok

