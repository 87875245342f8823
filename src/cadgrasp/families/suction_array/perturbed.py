"""Robustness of an array's grasps (``planning.robust``): which perturbed placements of the frame
still pass the planner's own tests.

A perturbed placement moves the whole rigid frame: its centre by an offset across the planned
approach, its axis tilted, every cup with it. There, as in the planner (``planner``):

* plungers: each cup's surface height is read along the tilted axis at its own centre; the frame
  comes down until the highest cup has used its whole stroke, and a cup hanging e above its surface
  is tested with d_p - e (quarters of d_p), beyond that it does not reach. A tilt t across a
  frame of cups a span s apart needs about s tan t of stroke: a rigid frame tilted loses its far
  cups, as a real one does;
* the lip: each reached cup's lip settles on the surface where its centre lands (the suction
  family's rule, ``suction.planner.perturbed_pass``): every lattice point under its disk and its
  rim (``suction.planner.lips_within``) lies within its d_p of the tangent plane there. A
  cup the grasp sealed, landing on its planned lip's own plane (a plane face, or a slide along a
  straight line of a curved one) and slid across less than the grasp's margin, with its whole
  d_p, seals without rays: the margin is the distance the planner measured from its centre to the
  nearest cell off that plane, and distance is 1-Lipschitz;
* the holding set is the sealed cups (``valve_per_cup``: at least ``min_sealed``) or all of them
  (``shared``); no cup that does not seal pushes its plunger above the frame's stroke (the highest
  point under its lip, ``clearance.lip_tops``); the frame clears the part (``clearance.frame_clears``,
  the exact re-test); the cups share the load along the tilted axis as ``statics`` says and each
  cup's pull and peel stay within its ratings.

Every test works on all grasps x perturbations x cups at once (arrays (K * M, n)); only the rays are
cast in chunks.
"""
from __future__ import annotations

import numpy as np

from cadgrasp.core.grasps import GraspSet
from cadgrasp.families.planning import PlanContext
from cadgrasp.families.suction_array import clearance, planner
from cadgrasp.families.suction_array.placements import LEVEL_TOL_MM, Placements
from cadgrasp.families.suction.planner import lips_within
from cadgrasp.geometry.heightmap import local_heights

#: Height tolerance (mm) of a ray on a lip's plane: float32 rays agree to ~1e-5 mm there.
_TOL_MM = 1e-3


def perturbed_pass(ctx: PlanContext, grasps: GraspSet, positions: np.ndarray, axes: np.ndarray,
                   x_axes: np.ndarray) -> np.ndarray:
    """(K, M) bool: which of M perturbed placements (frame centres ``positions``, approach ``axes``
    and row axes ``x_axes``, each (K, M, 3), mm and unit, part frame) of each of the K grasps still
    pass the planner's tests (module doc)."""
    tool = grasps.tool
    k, m = positions.shape[:2]
    placed = Placements(sample=np.repeat(np.arange(k), m), origin=positions.reshape(-1, 3),
                        x=x_axes.reshape(-1, 3), z=axes.reshape(-1, 3),
                        turn_deg=np.repeat(np.asarray(grasps.extras["rotation_deg"], dtype=float), m),
                        heights=np.zeros((k * m, tool.n_cups)))
    placed.heights = local_heights(ctx.caster, placed.origin, placed.z, tool.offsets_mm, x_axes=placed.x)
    hang, reaches, dp_left, rest = planner._levels(tool, placed.heights)
    landing = placed.cups(tool.offsets_mm) + placed.heights[..., None] * placed.z[:, None, :]
    sealed = reaches & _slid_within_margin(grasps, landing, hang, m)
    worth = reaches.sum(axis=1) >= tool.needed
    rows, cols = np.nonzero(reaches & ~sealed & worth[:, None])
    sealed[rows, cols] = _lips_seal(ctx, tool, landing[rows, cols], placed.z[rows], dp_left[rows, cols], cols)
    ok = sealed.sum(axis=1) >= tool.needed
    alive = np.flatnonzero(ok)
    ok[alive] = _plungers_stay(ctx, tool, placed.take(alive), sealed[alive], rest[alive])
    alive = np.flatnonzero(ok)
    if len(alive) == 0:
        return ok.reshape(k, m)
    batch = placed.take(alive)
    level = planner._lips_level(batch.heights, rest[alive], sealed[alive])
    position = batch.origin + level[:, None] * batch.z
    _, _, checks = planner._statics(ctx, tool, batch, position, sealed[alive])
    held = checks["force_ok"] & checks["torque_ok"]
    ok[alive] = held
    alive = alive[held]
    ok[alive] = _frame_clears(ctx, grasps, placed.take(alive), level[held])
    return ok.reshape(k, m)


def _frame_clears(ctx: PlanContext, grasps: GraspSet, placed: Placements, level: np.ndarray) -> np.ndarray:
    """(p,) bool: the frame of each perturbed placement (``placed``, its lowest sealed lip ``level``
    (p,) mm along its axis) clears the part: by a bound from its grasp's own approach where that
    settles it, else the exact re-test (``clearance.frame_clears``).

    The bound: the frame's underside lies ``U`` (``clearance.underside_mm``) above its lowest sealed
    lip. A part point in the tilted prism above the underside, outline radius R, tilt t, slid s
    across, lies at a height w >= level + U along the tilted axis, so at least
    (level + U) cos t - R sin t above the grasp's plane along the grasp's own approach, and (the part
    reaching at most H above that plane) w <= (H + R sin t) / cos t; seen along the approach it lies
    within s + 2 sin(t / 2) R + |w| sin t of the outline as planned. So when w's bounds cross there
    is no such point, and when nothing of the part within that grown outline stands that high
    (rays along the grasp's approach, one set per grasp for all its placements) there is none."""
    tool = grasps.tool
    g = placed.sample
    z0, p0 = np.asarray(grasps.approach, dtype=float)[g], np.asarray(grasps.positions, dtype=float)[g]
    cos_t = np.clip(np.einsum("pi,pi->p", placed.z, z0), -1.0, 1.0)
    sin_t = np.sqrt(1.0 - cos_t ** 2)
    radius = float(np.hypot(*tool.outline().T).max())
    floor = level + clearance.underside_mm(tool)
    vertices = np.asarray(ctx.part.mesh.vertices, dtype=float)
    grasp_ids = np.unique(g)
    reach_top = np.full(len(grasps), -np.inf)
    reach_top[grasp_ids] = np.einsum("vi,gi->gv", vertices, np.asarray(grasps.approach)[grasp_ids]).max(axis=1) \
        - np.einsum("gi,gi->g", np.asarray(grasps.positions)[grasp_ids], np.asarray(grasps.approach)[grasp_ids])
    w_high = (reach_top[g] + radius * sin_t) / cos_t
    ok = w_high < floor
    todo = np.flatnonzero(~ok)
    if len(todo):
        slide = np.linalg.norm(placed.origin - p0, axis=1)
        grow = slide + 2.0 * np.sqrt((1.0 - cos_t) / 2.0) * radius + np.maximum(np.abs(floor), np.abs(w_high)) * sin_t
        top = _grown_tops(ctx, grasps, g[todo], grow[todo])
        ok[todo] = top <= floor[todo] * cos_t[todo] - radius * sin_t[todo]
    rest = np.flatnonzero(~ok)
    if len(rest):
        ok[rest] = clearance.frame_clears(ctx, tool, placed.origin[rest] + level[rest, None] * placed.z[rest],
                                          placed.x[rest], placed.z[rest])
    return ok


def _grown_tops(ctx: PlanContext, grasps: GraspSet, which: np.ndarray, grow: np.ndarray) -> np.ndarray:
    """(p,) mm: for placements of grasps ``which`` (p,), the highest point of the part (along each
    grasp's approach, from its position's plane) under the frame's outline as planned, grown by at
    least ``grow`` (p,) mm: per grasp, the largest growth its placements need, rounded up to the
    outline grid's step so that grasps share grids."""
    from cadgrasp.core.frames import matrices_from_quaternions

    tool = grasps.tool
    _, step = clearance.outline_grid(tool, ctx.options.resolution_mm)
    need = np.zeros(len(grasps))
    np.maximum.at(need, which, grow)
    need = np.ceil(need / step) * step
    x0 = matrices_from_quaternions(grasps.quaternions)[:, :, 0]
    tops = np.full(len(grasps), -np.inf)
    for amount in np.unique(need[np.unique(which)]):
        ids = np.flatnonzero((need == amount) & np.isin(np.arange(len(grasps)), which))
        grid, _ = clearance.outline_grid(tool, ctx.options.resolution_mm, step=step, grow_mm=float(amount))
        per = max(1, clearance.LOOKUPS // max(len(grid), 1))
        for start in range(0, len(ids), per):
            chunk = ids[start:start + per]
            heights = local_heights(ctx.caster, grasps.positions[chunk], grasps.approach[chunk], grid,
                                    x_axes=x0[chunk])
            tops[chunk] = heights.max(axis=1)
    return tops[which]


def _slid_within_margin(grasps: GraspSet, landing: np.ndarray, hang: np.ndarray, m: int) -> np.ndarray:
    """(K * M, n) bool: the cups that seal without rays: sealed in the grasp, landing (``landing``
    (K * M, n, 3) mm) on their planned lip's plane, across it less than the grasp's margin from the
    planned landing, and hanging nowhere (their whole d_p, at least what the planner tested with)."""
    cups = grasps.extras["cups"]
    planned = np.repeat(cups["position"], m, axis=0)                          # (K * M, n, 3)
    normal = np.repeat(np.asarray(grasps.approach, dtype=float), m, axis=0)[:, None, :]
    with np.errstate(invalid="ignore"):   # a cup that misses the part lands at infinity
        shift = landing - planned
    off_plane = np.einsum("pni,pni->pn", shift, np.broadcast_to(normal, shift.shape))
    with np.errstate(invalid="ignore"):
        across = np.linalg.norm(shift - off_plane[..., None] * normal, axis=2)
    margin = np.repeat(np.asarray(grasps.score_parts["margin_mm"], dtype=float), m)[:, None]
    with np.errstate(invalid="ignore"):
        return (np.repeat(cups["sealed"], m, axis=0) & (np.abs(off_plane) <= _TOL_MM)
                & (across < margin - 1e-6) & (hang == 0.0))


def _lips_seal(ctx: PlanContext, tool, landing: np.ndarray, axes: np.ndarray, dp: np.ndarray,
               cups: np.ndarray) -> np.ndarray:
    """(c,) bool: each lip of cup ``cups`` (c,) (layout index), its centre landing at ``landing``
    (c, 3) mm coming down along ``axes`` (c, 3), settled on the tangent plane there, finds every
    lattice point under its disk and its rim within ``dp`` (c,) mm of that plane."""
    from cadgrasp.geometry import surface

    ok = np.zeros(len(landing), dtype=bool)
    if len(landing) == 0:
        return ok
    _, triangles = surface.land(ctx.caster, landing, axes, 1.0)
    hit = np.flatnonzero(triangles >= 0)
    corner_normals = surface.face_vertex_normals(ctx.part.mesh, ctx.part.triangle_face)
    normals = np.zeros_like(landing)
    normals[hit] = surface.smooth_normals(ctx.part.mesh, corner_normals, triangles[hit], landing[hit])
    radii = tool.radii_mm[cups]
    for radius in np.unique(radii[hit]):
        lips = hit[radii[hit] == radius]
        ok[lips] = lips_within(ctx, landing[lips], normals[lips], radius, dp[lips])
    return ok


def _plungers_stay(ctx: PlanContext, tool, placed: Placements, sealed: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """(p,) bool: no cup that does not seal pushes its plunger (with the highest point under its
    lip, less its d_p) above the frame's stroke over its rest level ``rest`` (p,) mm."""
    push = np.full(sealed.shape, -np.inf)
    for radius in np.unique(tool.radii_mm):
        rows, cols = np.nonzero(~sealed & (tool.radii_mm == radius)[None, :])
        if len(rows) == 0:
            continue
        centres = placed.cups(tool.offsets_mm, rows)[np.arange(len(rows)), cols]
        push[rows, cols] = (clearance.lip_tops(ctx, centres, placed.z[rows], placed.x[rows], radius)
                            - tool.penetrations_mm[cols])
    return push.max(axis=1, initial=-np.inf) <= rest + tool.stroke_mm + LEVEL_TOL_MM
