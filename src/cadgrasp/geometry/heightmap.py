"""Height maps: how far the part's topmost surface stands above (or below) a sample's tangent plane.

Two kinds, both made of first-hit rays cast down the sample normal from outside the part, so that
anything standing above the footprint is what the rays see first:

* plane maps: every sample of one plane (all coplanar faces together) shares a frame, so one lattice
  of rays over the plane's samples serves all of them, whatever the tool;
* local maps: one small lattice per sample, for samples on curved faces.

Heights are mm along the normal, 0 on the sample's plane, -inf where a ray misses the part.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.core.frames import tangent_frames
from cadgrasp.geometry.raycast import RayCaster


@dataclass
class PlaneMap:
    """Heights on a lattice of step ``h`` over one plane, in the plane's (e1, e2) coordinates."""

    normal: np.ndarray   # (3,) unit
    e1: np.ndarray       # (3,) unit, first lattice axis
    e2: np.ndarray       # (3,) unit, second lattice axis
    offset: float        # n . p of the plane, mm
    a0: float            # e1 coordinate of cell [0, :], mm
    b0: float            # e2 coordinate of cell [:, 0], mm
    h: float             # cell size, mm
    heights: np.ndarray  # (na, nb) mm relative to the plane, -inf on a miss

    def coords(self, points: np.ndarray) -> np.ndarray:
        """(K, 2) in-plane coordinates (mm) of points."""
        return np.column_stack([points @ self.e1, points @ self.e2])

    def cell_centres(self, cells: np.ndarray) -> np.ndarray:
        """(K, 2) in-plane coordinates of cells given as (K, 2) integer indices."""
        return np.column_stack([self.a0 + cells[:, 0] * self.h, self.b0 + cells[:, 1] * self.h])

    def cell_of(self, ab: np.ndarray) -> np.ndarray:
        """(K, 2) index of the cell nearest to each in-plane point (clipped into the lattice)."""
        i = np.rint((ab[:, 0] - self.a0) / self.h).astype(np.int64)
        j = np.rint((ab[:, 1] - self.b0) / self.h).astype(np.int64)
        return np.column_stack([np.clip(i, 0, self.heights.shape[0] - 1),
                                np.clip(j, 0, self.heights.shape[1] - 1)])


def plane_groups(points: np.ndarray, normals: np.ndarray, index: np.ndarray):
    """Split sample indices into groups that lie on one plane: [(indices, normal, offset), ...].

    Keys are rounded to 1e-6 in the normal and 1e-3 mm in the offset; the order is deterministic.
    """
    if len(index) == 0:
        return []
    n = normals[index]
    offset = np.einsum("ij,ij->i", points[index], n)
    key = np.column_stack([np.round(n, 6), np.round(offset, 3)])
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    groups = []
    for g in np.argsort(first):  # order of first appearance in the sample list
        members = index[inverse == g]
        normal = normals[members[0]]
        groups.append((members, normal, float(np.mean(points[members] @ normal))))
    return groups


def plane_map(caster: RayCaster, plane_points: np.ndarray, normal: np.ndarray, offset: float,
              reach: float, h: float, below_mm: float | None = None, within_mm: float | None = None) -> PlaneMap:
    """Cast one lattice of rays covering every point of a plane group to ``reach`` mm around it.
    ``below_mm``: the rays end that far under the plane (a little deeper: float32 ray ends), so
    lower surfaces read -inf, for a caller to whom they are all alike. ``within_mm``: only the cells
    within that distance of some point are cast (``near_cells``), the others read -inf, for a
    caller that never reads farther; the lattice's extent and anchors stay those of ``reach``."""
    return _cast(caster, _Lattice.around(plane_points, normal, reach, h), normal, offset, below_mm, within_mm)


@dataclass
class _Lattice:
    """Where a plane map's rays go: the plane's axes e1, e2 (3,), the points' in-plane coordinates
    ``ab`` (K, 2) mm, and the cell centres a (na,) along e1 and b (nb,) along e2, mm."""

    e1: np.ndarray
    e2: np.ndarray
    ab: np.ndarray
    a: np.ndarray
    b: np.ndarray
    h: float

    @classmethod
    def around(cls, plane_points: np.ndarray, normal: np.ndarray, reach: float, h: float) -> "_Lattice":
        e1, e2 = tangent_frames(normal[None])
        e1, e2 = e1[0], e2[0]
        ab = np.column_stack([plane_points @ e1, plane_points @ e2])
        # The lattice is anchored at multiples of h so that the same plane always gets the same rays.
        lo = np.floor((ab.min(axis=0) - reach) / h) * h
        hi = np.ceil((ab.max(axis=0) + reach) / h) * h
        na, nb = (np.rint((hi - lo) / h).astype(int) + 1)
        return cls(e1, e2, ab, lo[0] + np.arange(na) * h, lo[1] + np.arange(nb) * h, h)


def _cast(caster: RayCaster, lattice: _Lattice, normal: np.ndarray, offset: float, below_mm, within_mm) -> PlaneMap:
    a, b = lattice.a, lattice.b
    top = float((caster.mesh.vertices @ normal).max()) + 1.0
    limit = None if below_mm is None else top - offset + below_mm
    if within_mm is None:
        origins = a[:, None, None] * lattice.e1 + b[None, :, None] * lattice.e2   # (na, nb, 3)
        origins += top * normal
        distance, _ = caster.first_hit(origins.reshape(-1, 3), -normal, max_distance=limit)
    else:
        cast = np.flatnonzero(near_cells(lattice.ab, a, b, lattice.h, within_mm).ravel())
        # Only the cast cells' origins are made, by the same operations as the whole lattice's.
        origins = a[cast // len(b), None] * lattice.e1 + b[cast % len(b), None] * lattice.e2
        origins += top * normal
        distance = np.full(len(a) * len(b), np.inf)
        distance[cast] = caster.first_hit(origins, -normal, max_distance=limit)[0]
    heights = (top - distance) - offset
    return PlaneMap(normal=normal, e1=lattice.e1, e2=lattice.e2, offset=offset, a0=float(a[0]), b0=float(b[0]),
                    h=lattice.h, heights=heights.reshape(len(a), len(b)))


class SharedPlaneMaps:
    """The plane maps of one plan, shared by its planners (``PlanContext.plane_maps``): a request
    that a map cast already holds reads a block of it instead of casting its own.

    A block serves when it is the same numbers a cast of its own would give, cell for cell, where
    the caller reads: the same plane group (points, normal, offset) and step, node coordinates
    equal to the last bit (so the same rays), every cell the caller reads cast (``within_mm`` as
    far or farther), and the rays ending as deep (``below_mm`` equal), or deeper for a caller to
    whom every surface lower than its own ``below_mm`` is alike (``lower_alike``)."""

    def __init__(self):
        self._maps: dict = {}   # group key -> [(PlaneMap, below_mm, within_mm)]

    def get(self, caster: RayCaster, plane_points: np.ndarray, normal: np.ndarray, offset: float, reach: float,
            h: float, below_mm: float | None = None, within_mm: float | None = None,
            lower_alike: bool = False) -> PlaneMap:
        """``plane_map`` of these arguments, read off a map cast already where one serves."""
        lattice = _Lattice.around(plane_points, normal, reach, h)
        key = (np.ascontiguousarray(plane_points).tobytes(), normal.tobytes(), float(offset), float(h))
        for pmap, below, within in self._maps.get(key, []):
            block = _block_of(pmap, lattice)
            if (block is not None and _reads_as_far(within, within_mm)
                    and (below == below_mm or (lower_alike and _reads_as_far(below, below_mm)))):
                return block
        pmap = _cast(caster, lattice, normal, offset, below_mm, within_mm)
        self._maps.setdefault(key, []).append((pmap, below_mm, within_mm))
        return pmap

    def clear(self) -> None:
        """Forget every map (their memory goes once their readers are done)."""
        self._maps.clear()


def _reads_as_far(cast_mm: float | None, asked_mm: float | None) -> bool:
    """A map cast to ``cast_mm`` (None: everywhere, or through the part) covers a request for
    ``asked_mm``."""
    return cast_mm is None or (asked_mm is not None and cast_mm >= asked_mm)


def _block_of(pmap: PlaneMap, lattice: _Lattice) -> PlaneMap | None:
    """The block of ``pmap`` whose cell centres are exactly ``lattice``'s, or None."""
    h = pmap.h
    na, nb = pmap.heights.shape
    i, j = int(np.rint((lattice.a[0] - pmap.a0) / h)), int(np.rint((lattice.b[0] - pmap.b0) / h))
    ni, nj = len(lattice.a), len(lattice.b)
    if i < 0 or j < 0 or i + ni > na or j + nj > nb:
        return None
    if not (np.array_equal(pmap.a0 + np.arange(na)[i:i + ni] * h, lattice.a)
            and np.array_equal(pmap.b0 + np.arange(nb)[j:j + nj] * h, lattice.b)):
        return None
    return PlaneMap(normal=pmap.normal, e1=pmap.e1, e2=pmap.e2, offset=pmap.offset, a0=float(lattice.a[0]),
                    b0=float(lattice.b[0]), h=h, heights=pmap.heights[i:i + ni, j:j + nj])


#: ``near_cells`` decides per block of this many cells a side.
_NEAR_BLOCK = 8


def near_cells(points: np.ndarray, a: np.ndarray, b: np.ndarray, h: float, radius: float) -> np.ndarray:
    """(len(a), len(b)) bool over the lattice of cell centres ``a`` x ``b`` (mm, step ``h``): True at
    every cell whose centre lies within ``radius`` mm of one of ``points`` (K, 2), and at the other
    cells of its block (``_NEAR_BLOCK`` cells a side): a block is kept when its centre lies within
    ``radius`` plus its half-diagonal of a point, so no cell within ``radius`` is left out."""
    from scipy.spatial import cKDTree

    n = _NEAR_BLOCK
    ia, ib = np.arange(0, len(a), n), np.arange(0, len(b), n)
    # A block's centre, and the farthest distance (mm) from it to a centre of its cells.
    ca = a[0] + (ia + (np.minimum(ia + n, len(a)) - 1 - ia) / 2.0) * h
    cb = b[0] + (ib + (np.minimum(ib + n, len(b)) - 1 - ib) / 2.0) * h
    half_diagonal = (n - 1) / 2.0 * h * np.sqrt(2.0)
    centres = np.column_stack([np.repeat(ca, len(cb)), np.tile(cb, len(ca))])
    # The 1e-6 relative slack keeps a point at exactly the bound (float rounding) inside it.
    bound = (radius + half_diagonal) * (1.0 + 1e-6) + 1e-9
    distance, _ = cKDTree(points).query(centres, distance_upper_bound=bound)
    blocks = np.isfinite(distance).reshape(len(ca), len(cb))
    return np.repeat(np.repeat(blocks, n, axis=0), n, axis=1)[:len(a), :len(b)]


def disk_offsets(radius: float, h: float) -> np.ndarray:
    """(C, 2) lattice offsets (mm) of step h within ``radius`` of the origin, nearest first."""
    n = int(np.floor(radius / h))
    i, j = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    xy = np.column_stack([i.ravel(), j.ravel()]) * h
    r = np.hypot(xy[:, 0], xy[:, 1])
    keep = r <= radius + 1e-9
    xy, r = xy[keep], r[keep]
    order = np.lexsort((xy[:, 1], xy[:, 0], r))
    return xy[order]


def local_heights(caster: RayCaster, points: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
                  x_axes: np.ndarray | None = None, below_mm: float | None = None) -> np.ndarray:
    """(K, C) heights above each sample's tangent plane at in-plane ``offsets`` (C, 2), in mm.

    The tangent axes default to ``tangent_frames``; pass ``x_axes`` for a rotated footprint.
    ``below_mm``: the rays end that far under the tangent plane, so lower surfaces read -inf (a
    little deeper, as ray ends are rounded to float32), and rays running past the part cost less.
    """
    k, c = len(points), len(offsets)
    if k == 0:
        return np.zeros((0, c))
    if x_axes is None:
        x_axes, y_axes = tangent_frames(normals)
    else:
        y_axes = np.cross(normals, x_axes)
    start = caster.clearance_above(points)
    origins = points[:, None, :] + offsets[None, :, 0, None] * x_axes[:, None, :]
    origins += offsets[None, :, 1, None] * y_axes[:, None, :]
    origins += (start[:, None] * 1.0)[:, :, None] * normals[:, None, :]
    directions = np.repeat((-normals).astype(np.float32), c, axis=0)
    reach = None if below_mm is None else np.repeat(start + below_mm, c)
    distance, _ = caster.first_hit(origins.reshape(-1, 3), directions, max_distance=reach)
    return (start[:, None] - distance.reshape(k, c))


def heights_until_above(caster: RayCaster, points: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
                        above_mm: float, x_axes: np.ndarray | None = None,
                        below_mm: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``local_heights`` for a caller to whom a sample with any height above ``above_mm`` is
    settled whatever its other heights: (heights (K, C) mm, above (K,) bool). The offsets are cast
    in stages, 1 column, then 2, 4, ... (as many as all before, so at most twice the rays of the
    columns a settled sample needed); a sample found above stops being cast, and its later columns
    read nan. The other samples get every column, the same numbers as ``local_heights`` (each ray
    is the same ray whatever else is cast beside it)."""
    k, c = len(points), len(offsets)
    heights = np.full((k, c), np.nan)
    above = np.zeros(k, dtype=bool)
    start, width = 0, 1
    while start < c and not above.all():
        rows = np.flatnonzero(~above)
        cols = slice(start, min(c, start + width))
        part = local_heights(caster, points[rows], normals[rows], offsets[cols],
                             None if x_axes is None else x_axes[rows], below_mm)
        heights[rows, cols] = part
        above[rows] |= np.any(part > above_mm, axis=1)
        start += width
        width = start
    return heights, above


def cut_short_heights(caster: RayCaster, points: np.ndarray, normals: np.ndarray, offsets: np.ndarray,
                      below_mm: float | None, recast, x_axes: np.ndarray | None = None) -> np.ndarray:
    """(K, C) ``local_heights`` whose rays end ``below_mm`` under each tangent plane (cheaper where
    they would run on past the part), for a caller to whom every height lower than that is alike
    wherever ``recast`` allows: ``recast(heights)`` (K,) bool names the samples whose cut heights
    may hide one that matters, and those are cast again whole (their rows are then those of
    ``local_heights`` without ``below_mm``). ``below_mm`` None casts whole at once."""
    heights = local_heights(caster, points, normals, offsets, x_axes=x_axes, below_mm=below_mm)
    if below_mm is None:
        return heights
    again = np.flatnonzero(recast(heights))
    if len(again):
        heights[again] = local_heights(caster, points[again], normals[again], offsets,
                                       x_axes=None if x_axes is None else x_axes[again])
    return heights
