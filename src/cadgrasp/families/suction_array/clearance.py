"""The exact re-test of an array's cluster representatives (``Family.verify``): the frame fits.

The planner sets each cup's plunger by the height at the cup's centre. Here:

* plungers: every cup that does not seal pushes its plunger with the highest point under its whole
  lip (less its lip's compression), and the frame may come down no farther than that leaves the
  lowest sealed lip reached (``plungers_reach``);
* the frame: nothing under its outline stands higher than its underside, each cup's
  ``body_length_mm`` behind the lips, less the grasp's press and ``FRAME_CLEARANCE_MM``
  (``frame_clears``). Grasps sharing an approach (a plane face's) read one plane map cast along it,
  max-pooled over the outline's sampling step so that nothing between two samples is missed; a
  grasp of its own (a curved face's) casts its rays at that step, at most ``_CLEARANCE_RAYS``.

The planner already refuses, on each plane map, the placements whose frame would meet the part
(``plane_clears``), so that the re-test rarely fails (each failure costs a round of re-clustering):
first the highest point within the square around the outline's circumscribed circle (one
separable max filter per map, so a flat part clears at once), then, for placements that square
does not clear, the outline's own samples every ``_COARSE_CELLS`` cells on a map max-pooled over
that step (within a few cells of the outline, on the safe side).
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from cadgrasp.core.frames import matrices_from_quaternions, tangent_frames
from cadgrasp.core.grasps import GraspSet
from cadgrasp.families.planning import PlanContext
from cadgrasp.families.suction_array.placements import LEVEL_TOL_MM, cup_reach, map_heights
from cadgrasp.families.suction_array.spec import SuctionArray
from cadgrasp.geometry.heightmap import disk_offsets, local_heights, plane_map

#: The frame's underside keeps this far (mm) above the part at the grasp.
FRAME_CLEARANCE_MM = 1.0
#: Rays per grasp (at most) under the frame's outline; finer than this, the lattice step decides.
_CLEARANCE_RAYS = 20_000
#: Grasps sharing one approach from which one plane map serves them all.
_SHARED_MAP = 8
#: Outline samples looked up at once (grasps x samples).
LOOKUPS = 1_000_000
#: Cells between the outline's samples in the planner's frame test on a plane map.
_COARSE_CELLS = 4


def verify(ctx: PlanContext, grasps: GraspSet) -> np.ndarray:
    """(K,) bool: the frame fits as planned (module doc)."""
    if len(grasps) == 0:
        return np.zeros(0, dtype=bool)
    tool = grasps.tool
    frames = matrices_from_quaternions(grasps.quaternions)
    x, z = frames[:, :, 0], frames[:, :, 2]
    return plungers_reach(ctx, tool, grasps, x, z) & frame_clears(ctx, tool, grasps.positions, x, z)


def plungers_reach(ctx: PlanContext, tool: SuctionArray, grasps: GraspSet, x, z) -> np.ndarray:
    """(K,) bool: the frame's rest level, set by the highest push of any cup, stays at or below
    the grasp's position (the lowest sealed lip)."""
    cups = grasps.extras["cups"]
    position = grasps.positions
    level = np.einsum("knj,kj->kn", cups["position"] - position[:, None, :], z)
    push = np.where(cups["sealed"], level, -np.inf)
    y = np.cross(z, x)
    for i, (offset, radius, dp) in enumerate(zip(tool.offsets_mm, tool.radii_mm, tool.penetrations_mm)):
        rows = np.flatnonzero(~cups["sealed"][:, i])
        if len(rows) == 0:
            continue
        centre = position[rows] + offset[0] * x[rows] + offset[1] * y[rows]
        push[rows, i] = lip_tops(ctx, centre, z[rows], x[rows], radius) - dp
    return push.max(axis=1) - tool.stroke_mm <= LEVEL_TOL_MM


def lip_tops(ctx: PlanContext, centres, z, x, radius_mm: float) -> np.ndarray:
    """(m,) mm: the highest point under a lip of ``radius_mm`` centred at ``centres`` (m, 3) along
    ``z`` (m, 3), from the centres' plane, on a disk of rays a quarter radius (at least a cell) apart."""
    lattice = disk_offsets(radius_mm, max(ctx.options.resolution_mm, radius_mm / 4.0))
    return local_heights(ctx.caster, centres, z, lattice, x_axes=x).max(axis=1)


def underside_mm(tool: SuctionArray) -> float:
    """How far (mm) above the lowest sealed lip the frame's underside may meet the part at most."""
    return min(c.body_length_mm for c in tool.cup_specs) - tool.tcp_press_mm() - FRAME_CLEARANCE_MM


def plane_clears(pmap, tool: SuctionArray, origin_ab: np.ndarray, turn_deg: np.ndarray, level: np.ndarray):
    """(M,) bool: on a plane map, nothing under the frame's outline at placements centred at
    ``origin_ab`` (M, 2) map mm, turned ``turn_deg`` (M,), lowest lip at ``level`` (M,) mm above the
    map's plane, reaches the frame's underside (module doc)."""
    limit = level + underside_mm(tool)
    h = pmap.h
    radius = float(np.hypot(*tool.outline().T).max())
    square = pooled(pmap, 2 * int(np.ceil(radius / h)) + 1)
    ok = map_heights(square, origin_ab[:, None, :])[:, 0] <= limit
    todo = np.flatnonzero(~ok)
    if len(todo) == 0:
        return ok
    grid, step = outline_grid(tool, h, step=_COARSE_CELLS * h)
    coarse = pooled(pmap, _COARSE_CELLS + 1)
    per = max(1, LOOKUPS // max(len(grid), 1))
    for turn in np.unique(turn_deg[todo]):
        t = np.radians(turn)
        turned = grid @ np.array([[np.cos(t), np.sin(t)], [-np.sin(t), np.cos(t)]])
        rows = todo[turn_deg[todo] == turn]
        for start in range(0, len(rows), per):
            chunk = rows[start:start + per]
            tops = map_heights(coarse, origin_ab[chunk, None, :] + turned[None]).max(axis=1)
            ok[chunk] = tops <= limit[chunk]
    return ok


def pooled(pmap, size: int):
    """A copy of the plane map whose every cell holds the highest of the ``size`` x ``size`` cells
    around it (made once per map and size)."""
    import dataclasses

    cache = pmap.__dict__.setdefault("_pooled", {})
    if size not in cache:
        heights = ndimage.maximum_filter(pmap.heights, size=size, mode="constant", cval=-np.inf)
        cache[size] = dataclasses.replace(pmap, heights=heights)
    return cache[size]


def outline_grid(tool: SuctionArray, resolution_mm: float, step: float | None = None,
                 grow_mm: float = 0.0) -> tuple[np.ndarray, float]:
    """(G, 2) points covering the frame's outline (tool x-y, mm), grown by ``grow_mm``, and their
    step (mm; by default the exact re-test's, whatever the growth)."""
    import shapely

    outline = tool.outline()
    region = shapely.Polygon(outline)
    if step is None:
        step = max(resolution_mm, float(np.sqrt(region.area / _CLEARANCE_RAYS)))
    if grow_mm > 0:
        region = region.buffer(grow_mm)
        outline = np.asarray(region.exterior.coords)
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    u, v = np.meshgrid(np.arange(lo[0], hi[0] + step / 2, step), np.arange(lo[1], hi[1] + step / 2, step),
                       indexing="ij")
    grid = np.column_stack([u.ravel(), v.ravel()])
    return grid[shapely.contains_xy(region.buffer(step / 2), grid[:, 0], grid[:, 1])], step


def frame_clears(ctx: PlanContext, tool: SuctionArray, positions, x, z) -> np.ndarray:
    """(K,) bool: nothing under the frame's outline reaches its underside."""
    grid, step = outline_grid(tool, ctx.options.resolution_mm)
    underside = underside_mm(tool)
    ok = np.ones(len(positions), dtype=bool)
    _, group, counts = np.unique(np.round(z, 6), axis=0, return_inverse=True, return_counts=True)
    group = group.ravel()
    shared = counts[group] >= _SHARED_MAP
    for g in np.unique(group[shared]):
        rows = np.flatnonzero(group == g)
        ok[rows] = _tops_on_map(ctx, tool, positions[rows], x[rows], z[rows[0]], grid, step) <= underside
    rows = np.flatnonzero(~shared)
    per = max(1, LOOKUPS // max(len(grid), 1))
    for start in range(0, len(rows), per):
        chunk = rows[start:start + per]
        tops = local_heights(ctx.caster, positions[chunk], z[chunk], grid, x_axes=x[chunk]).max(axis=1)
        ok[chunk] = tops <= underside
    return ok


def _tops_on_map(ctx: PlanContext, tool: SuctionArray, positions, x, normal, grid, step) -> np.ndarray:
    """(K,) the highest point (mm, along ``normal`` above each grasp's position) under the outline
    grid of grasps sharing the approach ``normal``, from one max-pooled plane map."""
    h = ctx.options.resolution_mm
    e1, e2 = tangent_frames(normal[None])
    plane = np.column_stack([e1[0], e2[0]])
    ab = positions @ plane
    radius = float(np.hypot(*grid.T).max()) + step
    part_ab = ctx.part.mesh.vertices @ plane
    lo = np.maximum(ab.min(axis=0) - radius, part_ab.min(axis=0) - cup_reach(tool, ctx.options))
    hi = np.maximum(np.minimum(ab.max(axis=0) + radius, part_ab.max(axis=0) + cup_reach(tool, ctx.options)), lo)
    pmap = plane_map(ctx.caster, np.array([lo, hi]) @ plane.T, normal, 0.0, 0.0, h)
    # Every cell within half a step of a sample counts for it: a rib between samples is seen.
    pmap.heights = ndimage.maximum_filter(pmap.heights, size=int(np.ceil(step / h)) + 1, mode="nearest")
    # The outline's samples in the map's own coordinates: each grasp's x and y axes seen there.
    x_ab, y_ab = x @ plane, np.cross(normal, x) @ plane
    base = positions @ normal
    top = np.full(len(positions), -np.inf)
    per = max(1, LOOKUPS // max(len(grid), 1))
    for start in range(0, len(positions), per):
        rows = slice(start, start + per)
        points = (ab[rows, None, :] + grid[None, :, 0, None] * x_ab[rows, None, :]
                  + grid[None, :, 1, None] * y_ab[rows, None, :])
        top[rows] = map_heights(pmap, points).max(axis=1) - base[rows]
    return top
