"""Signed distances (mm) to the cell's analytic solids and to the tool's swept prisms.

A signed distance is positive outside a solid, negative inside and zero on its surface; every
function here is exact (the distance to the nearest surface point), so a lower bound on the gap
between a point set and a solid follows from one value and the set's radius (``bounds.py``).

Solids are given in the scene frame (mm, +Z up): boxes by centre, rotation and half sizes;
cylinders by centre (half way up the axis), rotation (axis = its local +Z), radius and half height;
half-spaces by unit normal and offset (the solid is ``n . x <= offset``, the support plane's solid
is z <= 0). Prisms are in a tool's own frame (``families.spec.SweptPrism``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Step (mm) of the central differences that give a solid's outward normal at a point.
_NORMAL_STEP_MM = 1e-3


def box_distance(local: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(N,) mm: signed distance of points ``local`` (N, 3) mm in a box's frame to the box of half
    sizes ``half`` (3,) or (N, 3) mm centred at the origin."""
    d = np.abs(local) - half
    outside = np.linalg.norm(np.maximum(d, 0.0), axis=-1)
    return outside + np.minimum(d.max(axis=-1), 0.0)


def _rectangle_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed distance in 2-D from the per-axis excesses ``a``, ``b`` (N,) mm (|q| - half)."""
    outside = np.hypot(np.maximum(a, 0.0), np.maximum(b, 0.0))
    return outside + np.minimum(np.maximum(a, b), 0.0)


def cylinder_distance(local: np.ndarray, radius, half_height) -> np.ndarray:
    """(N,) mm: signed distance of points ``local`` (N, 3) in a cylinder's frame (axis +Z, centred
    at the origin) to the cylinder of ``radius`` and ``half_height`` (scalars or (N,), mm)."""
    radial = np.hypot(local[:, 0], local[:, 1]) - radius
    return _rectangle_distance(radial, np.abs(local[:, 2]) - half_height)


def _slab_excess(z: np.ndarray, z_low, z_high) -> np.ndarray:
    """How far (mm) each z lies outside [z_low, z_high] (negative inside: minus the depth)."""
    middle, half = 0.5 * (z_low + z_high), 0.5 * (z_high - z_low)
    return np.abs(z - middle) - half


def round_prism_distance(local: np.ndarray, radius, z_low, z_high) -> np.ndarray:
    """(N,) mm: signed distance of tool-frame points (N, 3) to a round prism about the tool axis."""
    radial = np.hypot(local[:, 0], local[:, 1]) - radius
    return _rectangle_distance(radial, _slab_excess(local[:, 2], z_low, z_high))


def polygon_distance(xy: np.ndarray, outline: np.ndarray) -> np.ndarray:
    """(N,) mm: signed distance in 2-D of points ``xy`` (N, 2) to convex polygons ``outline``
    (n, 2) or (N, n, 2), corners counter-clockwise: the nearest edge, negative inside."""
    a = np.asarray(outline, dtype=float)
    b = np.roll(a, -1, axis=-2)
    if a.ndim == 2:
        a, b = a[None], b[None]
    edge = b - a                                               # (N or 1, n, 2)
    rel = xy[:, None, :] - a                                   # (N, n, 2)
    length2 = np.maximum(np.einsum("...i,...i->...", edge, edge), 1e-300)
    along = np.clip(np.einsum("...i,...i->...", rel, edge) / length2, 0.0, 1.0)
    gap = np.linalg.norm(rel - along[..., None] * edge, axis=-1).min(axis=1)
    cross = edge[..., 0] * rel[..., 1] - edge[..., 1] * rel[..., 0]
    inside = (cross >= -1e-12).all(axis=1)
    return np.where(inside, -gap, gap)


def polygon_prism_distance(local: np.ndarray, outline: np.ndarray, z_low, z_high) -> np.ndarray:
    """(N,) mm: signed distance of tool-frame points (N, 3) to a prism over a convex outline."""
    return _rectangle_distance(polygon_distance(local[:, :2], outline), _slab_excess(local[:, 2], z_low, z_high))


def support(directions: np.ndarray, axes: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(N, K) mm: how far oriented boxes reach from their centres along unit ``directions``
    (N, K, 3): sum_j half_j |n . axis_j|, with ``axes`` (3, 3) shared or (N, 3, 3) (columns: the
    boxes' axes) and ``half`` (N, 3) their half sizes."""
    along = directions @ axes                                               # (N, K, 3)
    return (np.abs(along) @ half[:, :, None])[..., 0]


def box_gaps(centre: np.ndarray, axes: np.ndarray, half: np.ndarray, other_centre: np.ndarray, other_axes: np.ndarray,
              other_half: np.ndarray, half_motion: np.ndarray) -> np.ndarray:
    """(P,) mm: the largest separating-axis gap between P pairs of oriented boxes (centres (P, 3),
    axes (P, 3, 3) with the boxes' axes as columns, half sizes (P, 3)), the first swept by twice
    ``half_motion`` (P, 3) about its centre, over the 15 axes of two boxes: each box's faces and
    the cross products of their edges (an edge passing over an edge: a tool over a wall's top)."""
    rel = other_centre - centre
    m = np.swapaxes(other_axes, 1, 2) @ axes                                         # (P, 3, 3): B_i . A_j
    am = np.abs(m)
    rs = np.einsum("pk,pki->pi", rel, other_axes)                                   # rel along the other's axes
    hs = np.einsum("pk,pki->pi", half_motion, other_axes)
    face_other = np.abs(rs) - other_half - np.einsum("pij,pj->pi", am, half) - np.abs(hs)
    rb = np.einsum("pk,pkj->pj", rel, axes)
    hb = np.einsum("pk,pkj->pj", half_motion, axes)
    face_own = np.abs(rb) - half - np.einsum("pi,pij->pj", other_half, am) - np.abs(hb)
    i = np.arange(3)
    k, l = (i + 1) % 3, (i + 2) % 3
    mk, ml = m[:, k, :], m[:, l, :]                                                 # (P, 3 i, 3 j)
    centre_along = np.abs(rs[:, l, None] * mk - rs[:, k, None] * ml)
    motion_along = np.abs(hs[:, l, None] * mk - hs[:, k, None] * ml)
    other_reach = other_half[:, k, None] * np.abs(ml) + other_half[:, l, None] * np.abs(mk)
    own_reach = half[:, None, k] * am[:, :, l] + half[:, None, l] * am[:, :, k]
    length = np.sqrt(np.maximum(1.0 - m ** 2, 0.0))
    edge = np.where(length > 1e-6, (centre_along - other_reach - own_reach - motion_along)
                    / np.maximum(length, 1e-6), -np.inf)
    return np.maximum(np.maximum(face_other.max(axis=1), face_own.max(axis=1)), edge.max(axis=(1, 2)))


@dataclass
class Solids:
    """The cell's analytic solids in the scene frame, each with a name (what a message calls it).

    Boxes: ``box_centre`` (B, 3) mm, ``box_rotation`` (B, 3, 3) (columns: the box's axes in the
    scene), ``box_half`` (B, 3) mm. Cylinders: ``cyl_centre`` (C, 3), ``cyl_rotation`` (C, 3, 3),
    ``cyl_radius`` (C,), ``cyl_half_height`` (C,) mm. Half-spaces: ``plane_normal`` (H, 3) unit,
    ``plane_offset`` (H,) mm. Solid ``i`` is box ``i`` for i < B, then the cylinders, then the
    half-spaces.
    """

    box_centre: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    box_rotation: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    box_half: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    cyl_centre: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    cyl_rotation: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    cyl_radius: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cyl_half_height: np.ndarray = field(default_factory=lambda: np.zeros(0))
    plane_normal: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    plane_offset: np.ndarray = field(default_factory=lambda: np.zeros(0))
    names: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.box_centre) + len(self.cyl_centre) + len(self.plane_normal)

    def per_solid(self, points: np.ndarray) -> np.ndarray:
        """(N, S) mm: the signed distance of every point (N, 3) to every solid."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        columns = []
        if len(self.box_centre):
            local = np.einsum("nbi,bij->nbj", points[:, None, :] - self.box_centre[None], self.box_rotation)
            d = np.abs(local) - self.box_half[None]
            columns.append(np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0))
        if len(self.cyl_centre):
            local = np.einsum("nci,cij->ncj", points[:, None, :] - self.cyl_centre[None], self.cyl_rotation)
            radial = np.hypot(local[..., 0], local[..., 1]) - self.cyl_radius[None]
            axial = np.abs(local[..., 2]) - self.cyl_half_height[None]
            outside = np.hypot(np.maximum(radial, 0.0), np.maximum(axial, 0.0))
            columns.append(outside + np.minimum(np.maximum(radial, axial), 0.0))
        if len(self.plane_normal):
            columns.append(points @ self.plane_normal.T - self.plane_offset[None])
        if not columns:
            return np.zeros((len(points), 0))
        return np.concatenate(columns, axis=1)

    def distance(self, points: np.ndarray, enabled: np.ndarray | None = None) -> np.ndarray:
        """(N,) mm: signed distance of each point to the nearest solid (``enabled`` (S,) bool: only
        those); ``inf`` with no solid."""
        table = self.per_solid(points)
        if enabled is not None:
            table = table[:, enabled]
        if table.shape[1] == 0:
            return np.full(len(table), np.inf)
        return table.min(axis=1)

    def pair_bounds(self, centre: np.ndarray, axes: np.ndarray, half: np.ndarray, motion: np.ndarray,
                    radius: np.ndarray, solid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lower bounds, distances at the centres), (P,) mm each: for P pairs of a box and a solid
        (``solid`` (P,) index), a lower bound on the gap from the box, swept along its ``motion``
        (P, 3) mm (its centre half way), to the solid: the best of the ball bound (the distance at
        the centre less the ``radius`` (P,) of a ball holding the box, less half the motion) and the
        separating-axis gaps (``box_gaps``, ``_cylinder_gaps``, a half-space's normal), each with
        both shapes' exact reach along the axis. ``axes`` (P, 3, 3): columns the boxes' axes."""
        centre, half = np.asarray(centre, dtype=float), np.asarray(half, dtype=float)
        half_motion = 0.5 * np.asarray(motion, dtype=float)
        at_centre = self.distance_to(centre, solid)
        lower = at_centre - radius - np.linalg.norm(half_motion, axis=1)
        n_box, n_cyl = len(self.box_centre), len(self.cyl_centre)
        kinds = ((solid < n_box, self._box_gaps, 0), ((solid >= n_box) & (solid < n_box + n_cyl), self._cylinder_gaps,
                                                       n_box), (solid >= n_box + n_cyl, self._plane_gaps, n_box + n_cyl))
        for mask, gaps, first in kinds:
            if mask.any():
                lower[mask] = np.maximum(lower[mask], gaps(centre[mask], axes[mask], half[mask], half_motion[mask],
                                                           solid[mask] - first))
        return lower, at_centre

    def _plane_gaps(self, centre, axes, half, half_motion, index) -> np.ndarray:
        normal = self.plane_normal[index]
        reach = np.einsum("pj,pj->p", np.abs(np.einsum("pi,pij->pj", normal, axes)), half)
        return (np.einsum("pi,pi->p", centre, normal) - self.plane_offset[index] - reach
                - np.abs(np.einsum("pi,pi->p", half_motion, normal)))

    def _box_gaps(self, centre, axes, half, half_motion, index) -> np.ndarray:
        """(P,) mm: ``box_gaps`` of each block to box solid ``index``."""
        return box_gaps(centre, axes, half, self.box_centre[index], self.box_rotation[index], self.box_half[index],
                        half_motion)

    def _cylinder_gaps(self, centre, axes, half, half_motion, index) -> np.ndarray:
        """(P,) mm: separating-axis gaps of each block to cylinder ``index`` along the cylinder's
        axis, the direction from its axis to the block's centre, and the block's own axes."""
        axis = self.cyl_rotation[index][:, :, 2]
        radius, height_half = self.cyl_radius[index], self.cyl_half_height[index]
        rel = centre - self.cyl_centre[index]
        height = np.einsum("pi,pi->p", rel, axis)
        across = rel - height[:, None] * axis
        distance = np.linalg.norm(across, axis=1)
        unit = across / np.maximum(distance, 1e-300)[:, None]

        def reach(direction):
            return np.einsum("pj,pj->p", np.abs(np.einsum("pi,pij->pj", direction, axes)), half)

        axial = np.abs(height) - height_half - reach(axis) - np.abs(np.einsum("pi,pi->p", half_motion, axis))
        radial = distance - radius - reach(unit) - np.abs(np.einsum("pi,pi->p", half_motion, unit))
        cosine = np.einsum("pij,pi->pj", axes, axis)                                 # A_j . a
        cyl_reach = height_half[:, None] * np.abs(cosine) + radius[:, None] * np.sqrt(np.maximum(1.0 - cosine ** 2, 0))
        own = (np.abs(np.einsum("pij,pi->pj", axes, rel)) - half - cyl_reach
               - np.abs(np.einsum("pij,pi->pj", axes, half_motion)))
        return np.maximum(np.maximum(axial, radial), own.max(axis=1))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(S, 3), (S, 3) mm: each solid's axis-aligned box (a half-space's is unbounded but on
        the side its normal faces, when that is an axis)."""
        lows, highs = [], []
        for centre, rotation, half in zip(self.box_centre, self.box_rotation, self.box_half):
            extent = np.abs(rotation) @ half
            lows.append(centre - extent)
            highs.append(centre + extent)
        for centre, rotation, radius, half in zip(self.cyl_centre, self.cyl_rotation, self.cyl_radius,
                                                  self.cyl_half_height):
            axis = rotation[:, 2]
            extent = np.abs(axis) * half + radius * np.sqrt(np.maximum(1.0 - axis ** 2, 0.0))
            lows.append(centre - extent)
            highs.append(centre + extent)
        for normal, offset in zip(self.plane_normal, self.plane_offset):
            low, high = np.full(3, -np.inf), np.full(3, np.inf)
            axis = int(np.argmax(np.abs(normal)))
            if abs(abs(normal[axis]) - 1.0) < 1e-12:
                if normal[axis] > 0:
                    high[axis] = offset / normal[axis]
                else:
                    low[axis] = offset / normal[axis]
            lows.append(low)
            highs.append(high)
        return np.array(lows).reshape(-1, 3), np.array(highs).reshape(-1, 3)

    def gradient(self, points: np.ndarray, solid: np.ndarray) -> np.ndarray:
        """(N, 3) the (not normalised) gradient of solid ``solid[k]``'s distance at point k."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        gradient = np.empty_like(points)
        for axis in range(3):
            step = np.zeros(3)
            step[axis] = _NORMAL_STEP_MM
            gradient[:, axis] = self.distance_to(points + step, solid) - self.distance_to(points - step, solid)
        return gradient

    def distance_to(self, points: np.ndarray, solid: np.ndarray) -> np.ndarray:
        """(N,) mm: signed distance of point k to solid ``solid[k]``."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        solid = np.asarray(solid, dtype=np.int64)
        out = np.empty(len(points))
        n_box, n_cyl = len(self.box_centre), len(self.cyl_centre)
        box = solid < n_box
        if box.any():
            i = solid[box]
            local = np.einsum("ni,nij->nj", points[box] - self.box_centre[i], self.box_rotation[i])
            out[box] = box_distance(local, self.box_half[i])
        cyl = (solid >= n_box) & (solid < n_box + n_cyl)
        if cyl.any():
            i = solid[cyl] - n_box
            local = np.einsum("ni,nij->nj", points[cyl] - self.cyl_centre[i], self.cyl_rotation[i])
            out[cyl] = cylinder_distance(local, self.cyl_radius[i], self.cyl_half_height[i])
        plane = solid >= n_box + n_cyl
        if plane.any():
            i = solid[plane] - n_box - n_cyl
            out[plane] = np.einsum("ni,ni->n", points[plane], self.plane_normal[i]) - self.plane_offset[i]
        return out

    def normal(self, points: np.ndarray, solid: np.ndarray) -> np.ndarray:
        """(N, 3) unit outward normals of solid ``solid[k]`` at point k (the distance's gradient)."""
        gradient = self.gradient(points, solid)
        return gradient / np.maximum(np.linalg.norm(gradient, axis=1, keepdims=True), 1e-300)
