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

from cadgrasp.core.frames import matrices_from_axes, matrices_from_quaternions, quaternions_from_matrices, tangent_frames
from cadgrasp.core.grasps import GraspSet
from cadgrasp.geometry.heightmap import disk_offsets, local_heights, plane_groups
from cadgrasp.families import loads
from cadgrasp.families.planning import PlanContext
from cadgrasp.families.suction.spec import SuctionCup

_CHUNK = 1500
_VERIFY_CHUNK = 64
#: Lips whose disks are cast at once in the perturbed re-tests (each a disk of rays one cell apart).
_LIP_CHUNK = 256
#: Float32 ray noise on plane heights is ~1e-4 mm; a surface exactly d_p away still counts.
_VERIFY_TOL_MM = 1e-3
_RAY_SLACK_MM = 1.0   # rays end this far beyond the deepest height that matters (float32 ray ends)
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
    # A cup cell is bad when it lies more than d_p off the plane, above or below, so the rays end
    # just under the deepest d_p: what lies lower is as bad as a miss.
    below = max(penetrations) + _RAY_SLACK_MM
    # Only the cells within reach of a sample, and two cells more, are cast: the cup test asks for
    # no bad cell farther than reach, and an overhang farther than reach plus the lattice allowance
    # cannot be nearer than the bad cell that bounds the room anyway (the room is capped by it).
    within = reach + 2 * h
    for members, normal, offset in plane_groups(pts, nrm, index):
        # Every cell lower than the deepest d_p is bad however deep it lies: a deeper map serves.
        pmap = ctx.plane_maps.get(ctx.caster, pts[members], normal, offset, reach, h, below, within, lower_alike=True)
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
    below = loosest + _RAY_SLACK_MM  # a cell deeper than every d_p is bad however deep: the rays end there
    for start in range(0, len(points), _CHUNK):
        chunk = np.arange(start, min(start + _CHUNK, len(points)))
        rough = local_heights(ctx.caster, points[chunk], axes[chunk], coarse, below_mm=below)
        alive = np.all(np.abs(rough) <= loosest, axis=1)
        for dp in penetrations:
            out[dp][chunk[~alive]] = 0.0
        chunk = chunk[alive]
        if len(chunk) == 0:
            continue
        # Near cells first: a bad cell within the smallest cup's reach gives the exact distance,
        # and most curved samples have one, so only the rest need the far ring of the map.
        near = radii <= r_min + ctx.options.margin_cap_mm + 2 * h
        heights = local_heights(ctx.caster, points[chunk], axes[chunk], offsets[near], below_mm=below)
        distance = {dp: np.where(~(np.abs(heights) <= dp), radii[near][None, :], np.inf).min(axis=1)
                    for dp in penetrations}
        # The loosest d_p has the fewest bad cells: where it found one, every stricter d_p did too.
        far = np.flatnonzero(np.isinf(distance[loosest]))
        if len(far) and (~near).any():
            outer = local_heights(ctx.caster, points[chunk[far]], axes[chunk[far]], offsets[~near], below_mm=below)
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


def verify(ctx: PlanContext, grasps: GraspSet) -> np.ndarray:
    """(K,) bool: the grasps whose cup still seals re-tested in their exported pose on a grid finer
    than the height map (``cup_offsets``): every point of the disk and its rim within d_p of the
    contact's tangent plane, none missing the part.

    The lattice can step over a slit narrower than a cell between two coplanar faces (the abutting
    panels of an assembly: a 50 mm cup across a seam of trimesh_box_sides_inch), which leaks; the
    pipeline calls this on the few grasps that survive clustering."""
    ok = np.ones(len(grasps), dtype=bool)
    if len(grasps) == 0:
        return ok
    tool = grasps.tool
    offsets = cup_offsets(tool.radius_mm, ctx.options.resolution_mm)
    x_axes = matrices_from_quaternions(grasps.quaternions)[:, :, 0]
    for start in range(0, len(grasps), _VERIFY_CHUNK):
        rows = slice(start, start + _VERIFY_CHUNK)
        heights = local_heights(ctx.caster, grasps.positions[rows], grasps.approach[rows], offsets,
                                x_axes=x_axes[rows])
        ok[rows] = np.all(np.abs(heights) <= tool.penetration_mm + _VERIFY_TOL_MM, axis=1)
    return ok


def cup_offsets(radius_mm: float, resolution_mm: float) -> np.ndarray:
    """(n, 2) mm: points of a disk of ``radius_mm`` on a square grid of half the height-map cell (at
    most a sixth of the radius), and its rim 1 um inside the circle at the same spacing."""
    step = min(resolution_mm / 2.0, radius_mm / 6.0)
    ticks = np.arange(-radius_mm + step / 2.0, radius_mm, step)
    grid = np.stack(np.meshgrid(ticks, ticks, indexing="ij"), axis=-1).reshape(-1, 2)
    grid = grid[np.hypot(grid[:, 0], grid[:, 1]) <= radius_mm]
    return np.vstack([grid, _rim(radius_mm, step, 48)])


def _rim(radius_mm: float, step: float, least: int) -> np.ndarray:
    """(n, 2) mm: points 1 um inside the circle of ``radius_mm``, ``step`` mm apart (at least ``least``)."""
    angles = np.linspace(0.0, 2.0 * np.pi, max(least, int(np.ceil(2.0 * np.pi * radius_mm / step))), endpoint=False)
    return (radius_mm - 1e-3) * np.column_stack([np.cos(angles), np.sin(angles)])


def lattice_and_rim(radius_mm: float, h: float) -> np.ndarray:
    """(n, 2) mm: the height map's lattice points within the disk and its rim 1 um inside the circle
    at the same spacing. The lattice alone stops up to ~0.4 h short of the rim (a 15 mm cup reads
    no point beyond r = 7.07 mm diagonally at h = 1 mm), so an edge under the last few tenths of the
    lip, where the simulation's lip seals or not, is seen only by the rim points."""
    return np.vstack([disk_offsets(radius_mm, h), _rim(radius_mm, h, 24)])


def lips_within(ctx: PlanContext, centres: np.ndarray, normals: np.ndarray, radius_mm: float,
                dp: "float | np.ndarray") -> np.ndarray:
    """(n,) bool: each lip of ``radius_mm`` settled on the plane through its centre ``centres``
    (n, 3) mm with normal ``normals`` (n, 3) finds every lattice point under its disk and its rim
    (``lattice_and_rim``) within ``dp`` mm ((n,) or one for all) of that plane."""
    cells = lattice_and_rim(radius_mm, ctx.options.resolution_mm)
    dp = np.broadcast_to(np.asarray(dp, dtype=float), (len(centres),))
    ok = np.zeros(len(centres), dtype=bool)
    for start in range(0, len(centres), _LIP_CHUNK):
        rows = slice(start, start + _LIP_CHUNK)
        heights = local_heights(ctx.caster, centres[rows], normals[rows], cells)
        ok[rows] = np.all(np.abs(heights) <= dp[rows, None] + _VERIFY_TOL_MM, axis=1)
    return ok


def perturbed_pass(ctx: PlanContext, grasps: GraspSet, positions: np.ndarray, axes: np.ndarray,
                   x_axes: np.ndarray) -> np.ndarray:
    """(K, M) bool: which of M perturbed placements (positions (K, M, 3) mm, approach axes (K, M, 3),
    part frame; ``planning.robust``) of each of the K grasps still pass the planner's tests.

    The cup lands where its perturbed axis meets the part and its lip settles on the surface there
    (it seals on the tangent plane, ``geometry.surface``); there every height-map cell under its disk
    lies within d_p of that plane, and the load checks pass along the perturbed axis. On a plane
    face a slide within the grasp's margin passes without rays: the margin is the room the planner
    measured around it."""
    from cadgrasp.geometry import surface

    tool = grasps.tool
    k, m = positions.shape[:2]
    contacts, triangles = surface.land(ctx.caster, positions.reshape(-1, 3), axes.reshape(-1, 3),
                                       tool.radius_mm + 10.0)
    ok = triangles >= 0
    origin = np.repeat(np.asarray(grasps.positions, dtype=float), m, axis=0)
    normal = np.repeat(np.asarray(grasps.approach, dtype=float), m, axis=0)
    shift = contacts - origin
    across = np.linalg.norm(shift - np.einsum("ij,ij->i", shift, normal)[:, None] * normal, axis=1)
    flat_faces = np.unique(ctx.samples.face[ctx.samples.planar])
    margin = np.repeat(np.asarray(grasps.score_parts.get("margin_mm", np.zeros(k)), dtype=float), m)
    same_plane = np.abs(np.einsum("ij,ij->i", shift, normal)) <= _VERIFY_TOL_MM
    within = np.repeat(np.isin(grasps.face, flat_faces), m) & same_plane & (across <= margin - 1e-6)
    todo = np.flatnonzero(ok & ~within)
    if len(todo):
        corner_normals = surface.face_vertex_normals(ctx.part.mesh, ctx.part.triangle_face)
        seal_normal = surface.smooth_normals(ctx.part.mesh, corner_normals, triangles[todo], contacts[todo])
        ok[todo] = lips_within(ctx, contacts[todo], seal_normal, tool.radius_mm, tool.penetration_mm)
    checks = loads.load_checks(ctx, contacts, axes.reshape(-1, 3), tool.holding_force_n(), tool.rated_torque_nm,
                               tool.max_payload_kg)
    ok &= checks["torque_ok"] & checks["force_ok"] & checks["payload_ok"]
    return ok.reshape(k, m)
