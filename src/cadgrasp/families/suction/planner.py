"""Suction cups: which samples a round cup of diameter D and lip compression d_p can hold.

A cup centred on a sample is accepted when every height-map cell that its disk touches lies within
d_p of the sample's tangent plane: that one test is the thesis's three filters at once (f1 flat
enough, f2 no hole/edge under the disk since those read far below or -inf, f3 free approach since
the rays come from outside the part and see whatever stands above first). Then the load checks
(f4 peel torque, force with safety factor, payload).

Distances instead of per-cup masks: for each sample we find the distance to the nearest "bad" cell
(|height| > d_p). A cup of radius r fits when that distance, less the largest gap a lattice can
leave between a bad cell and a straight edge (sqrt(1.25) cells), is more than r; what is left over is the grasp's positional margin. One map thus serves every cup and
gives the margin for free.

On a flat face the lattice's allowance alone rejects cups with up to ~1.6 mm of room (allowance
plus the minimum margin), exactly the small bosses and pads small cups are for. There the room is
also measured exactly: the distance to the face's own outline (its mesh region, within the mesh's
chord tolerance), or to the nearest cell standing more than d_p above the plane over the face
(within the allowance of its outline), whichever is nearer. Any point outside the face is at least
the outline distance away, so what lies beyond the outline, above or below, cannot come nearer. The
larger of the two measures is the room: each is a lower bound of it.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from cadgrasp.core.frames import quaternions_from_matrices, matrices_from_axes, tangent_frames
from cadgrasp.core.grasps import GraspSet
from cadgrasp.geometry.heightmap import disk_offsets, local_heights, plane_groups, plane_map
from cadgrasp.families import loads
from cadgrasp.families.planning import PlanContext
from cadgrasp.families.suction.spec import SuctionCup

_CHUNK = 1500
_EIGHT_NEIGHBOURS = np.ones((3, 3), dtype=bool)


def edge_slack(h: float) -> float:
    """A bad cell centre can lie up to h beyond a straight edge and h/2 along it, so the edge itself may
    be sqrt(h^2 + (h/2)^2) nearer than the nearest bad cell."""
    return h * np.sqrt(1.25)


def _outline_room(ctx: PlanContext, members: np.ndarray, pmap, ab: np.ndarray, penetrations) -> dict:
    """For samples ``members`` of one plane group (in-plane coordinates ``ab``): {d_p: exact room (mm)},
    the distance to their own face's outline or to the nearest cell over the face (within the lattice
    allowance of its outline) standing more than d_p above the plane, whichever is nearer; -inf where
    the face has no outline to measure."""
    import shapely

    from cadgrasp.part.model import DEFAULT_LINEAR_DEFLECTION
    from cadgrasp.part.sampling import face_polygon

    slack = edge_slack(pmap.h)
    out = {dp: np.full(len(members), -np.inf) for dp in penetrations}
    faces = ctx.samples.face[members]
    for face in np.unique(faces):
        rows = np.flatnonzero(faces == face)
        region = face_polygon(ctx.part, int(face), pmap.e1, pmap.e2)
        if region.is_empty:
            continue
        points = shapely.points(ab[rows])
        inside = shapely.contains_xy(region, ab[rows, 0], ab[rows, 1])
        edge = np.where(inside, shapely.distance(region.boundary, points) - DEFAULT_LINEAR_DEFLECTION, -np.inf)
        near_face = region.buffer(slack)
        for dp in penetrations:
            above = np.argwhere(np.isfinite(pmap.heights) & (pmap.heights > dp))
            centres = pmap.cell_centres(above) if len(above) else np.zeros((0, 2))
            if len(centres):
                centres = centres[shapely.contains_xy(near_face, centres[:, 0], centres[:, 1])]
            overhang = cKDTree(centres).query(ab[rows])[0] - slack if len(centres) else np.inf
            out[dp][rows] = np.minimum(edge, overhang)
    return out


def _planar_bad_distance(ctx: PlanContext, index: np.ndarray, reach: float, penetrations):
    """For samples on plane faces: {d_p: distance (mm) to the nearest bad cell, inf beyond reach} and
    {d_p: exact room (mm), see ``_outline_room``}."""
    h = ctx.options.resolution_mm
    pts, nrm = ctx.samples.points, ctx.samples.normals
    out = {dp: np.full(len(pts), np.inf) for dp in penetrations}
    room = {dp: np.full(len(pts), -np.inf) for dp in penetrations}
    for members, normal, offset in plane_groups(pts, nrm, index):
        pmap = plane_map(ctx.caster, pts[members], normal, offset, reach, h)
        ab = pmap.coords(pts[members])
        for dp, exact in _outline_room(ctx, members, pmap, ab, penetrations).items():
            room[dp][members] = exact
        for dp in penetrations:
            out[dp][members] = plane_bad_distance(pmap, ab, dp, reach)
    return out, room


def plane_bad_distance(pmap, ab: np.ndarray, dp: float, reach: float) -> np.ndarray:
    """The cup test on one plane map: (K,) mm from each in-plane point ``ab`` (K, 2) (inside the
    lattice) to the nearest bad cell (|height| > ``dp``: a hole, an edge or anything standing above),
    inf where none lies within ``reach``, 0 where the point's own cell is bad."""
    bad = ~(np.abs(pmap.heights) <= dp)
    if not bad.any():
        return np.full(len(ab), np.inf)
    boundary = bad & ndimage.binary_dilation(~bad, structure=_EIGHT_NEIGHBOURS)
    cells = np.argwhere(boundary)
    if len(cells) == 0:  # the whole lattice is bad
        return np.zeros(len(ab))
    d, _ = cKDTree(pmap.cell_centres(cells)).query(ab, distance_upper_bound=reach)
    own = pmap.cell_of(ab)
    d[bad[own[:, 0], own[:, 1]]] = 0.0
    return d


def _curved_bad_distance(ctx: PlanContext, index: np.ndarray, reach: float, penetrations, r_min: float):
    """For samples on curved faces: one local map per sample (after a cheap coarse rejection)."""
    pts, nrm = ctx.samples.points, ctx.samples.normals
    out = {dp: np.full(len(pts), np.inf) for dp in penetrations}
    for dp, distance in local_bad_distance(ctx, pts[index], nrm[index], reach, penetrations, r_min).items():
        out[dp][index] = distance
    return out


def local_bad_distance(ctx: PlanContext, points: np.ndarray, axes: np.ndarray, reach: float, penetrations,
                       r_min: float) -> dict:
    """The cup test on local maps: {d_p: (K,) mm} from each of ``points`` (K, 3) to the nearest cell
    of its own map (cast down its unit ``axes`` (K, 3), heights from the plane normal to the axis
    through the point) lying more than d_p from that plane, inf where none lies within ``reach``;
    0 where the coarse test already fails (a cup of radius ``r_min`` or more cannot fit)."""
    h = ctx.options.resolution_mm
    out = {dp: np.full(len(points), np.inf) for dp in penetrations}
    if len(points) == 0:
        return out
    offsets = disk_offsets(reach, h)
    radii = np.hypot(offsets[:, 0], offsets[:, 1])
    # Coarse test: cells of the smallest cup's disk only, on a coarser lattice. A bad cell there at
    # the largest d_p rejects the sample for every cup, so the test never loses a grasp.
    inner = max(r_min - h, 0.0)
    coarse = disk_offsets(inner, max(h, inner / 4.0)) if inner > 0 else np.zeros((1, 2))
    loosest = max(penetrations)
    for start in range(0, len(points), _CHUNK):
        chunk = np.arange(start, min(start + _CHUNK, len(points)))
        rough = local_heights(ctx.caster, points[chunk], axes[chunk], coarse)
        alive = np.all(np.abs(rough) <= loosest, axis=1)
        for dp in penetrations:
            out[dp][chunk[~alive]] = 0.0
        chunk = chunk[alive]
        if len(chunk) == 0:
            continue
        # Near cells first: a bad cell within the smallest cup's reach gives the exact distance,
        # and most curved samples have one, so only the rest need the far ring of the map.
        near = radii <= r_min + ctx.options.margin_cap_mm + 2 * h
        heights = local_heights(ctx.caster, points[chunk], axes[chunk], offsets[near])
        distance = {dp: np.where(~(np.abs(heights) <= dp), radii[near][None, :], np.inf).min(axis=1)
                    for dp in penetrations}
        # The loosest d_p has the fewest bad cells: where it found one, every stricter d_p did too.
        far = np.flatnonzero(np.isinf(distance[loosest]))
        if len(far) and (~near).any():
            outer = local_heights(ctx.caster, points[chunk[far]], axes[chunk[far]], offsets[~near])
            for dp in penetrations:
                ring = np.where(~(np.abs(outer) <= dp), radii[~near][None, :], np.inf).min(axis=1)
                distance[dp][far] = np.minimum(distance[dp][far], ring)
        for dp in penetrations:
            out[dp][chunk] = distance[dp]
    return out


def plan(ctx: PlanContext, tools: list[SuctionCup]) -> list[GraspSet]:
    """Candidate grasps (before clustering) of every cup in ``tools``."""
    samples, opts = ctx.samples, ctx.options
    h = opts.resolution_mm
    if len(samples) == 0:
        return [GraspSet.empty(t, {"no_samples": 0}) for t in tools]
    r_max = max(t.radius_mm for t in tools)
    r_min = min(t.radius_mm for t in tools)
    reach = r_max + opts.margin_cap_mm + 2 * h
    penetrations = sorted({t.penetration_mm for t in tools})
    all_index = np.arange(len(samples))
    planar, room = _planar_bad_distance(ctx, all_index[samples.planar], reach, penetrations)
    curved = _curved_bad_distance(ctx, all_index[~samples.planar], reach, penetrations, r_min)
    slack = edge_slack(h)  # subtracted from lattice distances to stay on the safe side

    x_axes, _ = tangent_frames(samples.normals)
    quaternions = quaternions_from_matrices(matrices_from_axes(x_axes, samples.normals))
    results = []
    for tool in tools:
        dp = tool.penetration_mm
        distance = np.where(samples.planar, planar[dp], curved[dp])
        margin = distance - slack - tool.radius_mm
        margin = np.where(samples.planar, np.maximum(margin, np.minimum(room[dp], distance) - tool.radius_mm), margin)
        # On curved faces the margin is measured in the sample's fixed tangent plane, where the
        # surface's own curvature reads as a failing height although a slid cup would follow it;
        # there the fit alone (margin > 0) is required, on planes the full minimum margin.
        geometry_ok = np.where(samples.planar, margin >= opts.min_margin_mm, margin > 0)
        checks = loads.load_checks(ctx, samples.points, samples.normals, tool.holding_force_n(), tool.rated_torque_nm,
                                    tool.max_payload_kg)
        ok = geometry_ok & checks["torque_ok"] & checks["force_ok"] & checks["payload_ok"]
        rejected = loads.rejection_counts({
            "no_flat_area": int((~geometry_ok).sum()),
            "torque": int((geometry_ok & ~checks["torque_ok"]).sum()),
            "force": int((geometry_ok & checks["torque_ok"] & ~checks["force_ok"]).sum()),
        }, checks["payload_ok"], len(samples))
        keep = np.flatnonzero(ok)
        margin = np.minimum(margin, opts.margin_cap_mm)
        scores = loads.score(ctx, checks, margin)
        results.append(GraspSet(
            tool=tool, positions=samples.points[keep], approach=samples.normals[keep],
            quaternions=quaternions[keep], torque_nm=checks["torque_nm"][keep], score=scores[keep],
            face=samples.face[keep],
            score_parts={"torque_ratio": checks["torque_ratio"][keep],
                         "force_safety_factor": checks["force_safety_factor"][keep],
                         "margin_mm": margin[keep]},
            rejected=rejected, n_samples=len(samples)))
    return results
