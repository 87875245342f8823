"""Where a frame of cups is tried, and the surface height under each cup centre.

Every sample is the frame's centre at each turn about its normal (``SuctionArray.rotations_deg``;
the frame's +X along the rows); on plane faces also each corner cup's centre (``anchor_cups``), so
that a frame whose centre lies over a hole or off the part (a subset of cups on a narrow plate) is
tried too. A placement whose frame centre then lands on the same plane is left out: the sample
there already tries it. The approach is the sample's normal; the frame is rigid, so every cup comes
down along it.

Heights along the approach: on plane faces one plane map per plane of samples, wide enough for every
cup of every placement on it (its rays beyond the part's own extent are never cast); there the
placements are worked out in the plane's own coordinates, the cups' only where needed. On curved
faces one ray per cup centre.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.core.frames import tangent_frames
from cadgrasp.families.planning import PlanContext
from cadgrasp.families.suction_array.spec import SuctionArray
from cadgrasp.geometry.heightmap import local_heights, plane_groups, plane_map

#: Heights (mm) closer than this are one level: float32 rays on one plane agree to ~1e-5 mm.
LEVEL_TOL_MM = 1e-3
#: Placements evaluated together on curved faces.
_CURVED_CHUNK = 4000


@dataclass
class Placements:
    """M frame placements of one tool: anchor sample, frame centre on the anchor's tangent plane
    (mm), unit axes x (rows) and z (approach), turn (deg), and the surface height under each cup
    centre along z from that plane (M, n) mm (-inf where the cup misses the part). On a plane map
    ``ab`` holds the cup centres' map coordinates (M, n, 2) mm; None on curved faces."""

    sample: np.ndarray
    origin: np.ndarray
    x: np.ndarray
    z: np.ndarray
    turn_deg: np.ndarray
    heights: np.ndarray
    ab: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.sample)

    def take(self, index) -> "Placements":
        return Placements(*(None if getattr(self, name) is None else getattr(self, name)[index]
                            for name in self.__dataclass_fields__))

    def cups(self, offsets_mm: np.ndarray, rows=slice(None)) -> np.ndarray:
        """(m, n, 3) the cup centres of placements ``rows`` on the frame centre's plane, mm."""
        origin, x, z = self.origin[rows], self.x[rows], self.z[rows]
        y = np.cross(z, x)
        return (origin[:, None, :] + offsets_mm[None, :, 0, None] * x[:, None, :]
                + offsets_mm[None, :, 1, None] * y[:, None, :])


def batches(ctx: PlanContext, tool: SuctionArray):
    """(placements, plane map or None) per plane of samples, then per chunk of curved samples."""
    samples = ctx.samples
    index = np.arange(len(samples))
    groups = plane_groups(samples.points, samples.normals, index[samples.planar])
    maps = _SharedMaps(ctx, tool, groups)
    for g, (members, normal, offset) in enumerate(groups):
        yield _plane_batch(ctx, tool, members, normal, offset, maps.take(g))
    turns = tool.rotations_deg()
    curved = index[~samples.planar]
    per = max(1, _CURVED_CHUNK // len(turns))
    for start in range(0, len(curved), per):
        yield _curved_batch(ctx, tool, curved[start:start + per], turns), None


def frame_reach(tool: SuctionArray, opts) -> float:
    """How far (mm) from a sample the map of any cup of a placement anchored there reaches."""
    offsets = tool.offsets_mm
    anchors = np.vstack([np.zeros((1, 2)), offsets])
    span = np.hypot(*(offsets[None] - anchors[:, None]).transpose(2, 0, 1)).max()
    return float(span + cup_reach(tool, opts))


def cup_reach(tool: SuctionArray, opts) -> float:
    """How far (mm) from its centre one cup's test looks: its radius, the margin cap and two cells."""
    return float(tool.radii_mm.max() + opts.margin_cap_mm + 2 * opts.resolution_mm)


def anchor_cups(offsets: np.ndarray) -> list[int]:
    """The cups a sample anchors a frame at besides its centre: the corners of the layout (the
    vertices of the cups' convex hull; both ends of a row), away from the centre. Placements whose
    frame centre and corner cups all lie off the samples' planes (only inner cups on the part) are
    not tried: on each plane the corners and the centre bound the frame, and the cost grows with
    every anchor."""
    from scipy.spatial import ConvexHull, QhullError

    away = [i for i, o in enumerate(offsets) if np.hypot(*o) > LEVEL_TOL_MM]
    if len(offsets) < 3:
        return away
    try:
        corners = set(ConvexHull(offsets).vertices.tolist())
    except QhullError:  # the cups lie on a line: its two ends
        along = offsets @ (offsets[np.argmax(np.hypot(*offsets.T))])
        corners = {int(np.argmin(along)), int(np.argmax(along))}
    return [i for i in away if i in corners]


def _plane_batch(ctx: PlanContext, tool: SuctionArray, members, normal, offset, pmap):
    """Placements of one plane of samples, in the map's coordinates (its e1 is the tangent frame's x,
    so a turn t puts the frame's x at angle t from e1), and the map ``pmap``."""
    turns = tool.rotations_deg()
    t = np.radians(turns)
    c, s = np.cos(t), np.sin(t)
    offsets = tool.offsets_mm
    turned = np.stack([c[:, None] * offsets[:, 0] - s[:, None] * offsets[:, 1],
                       s[:, None] * offsets[:, 0] + c[:, None] * offsets[:, 1]], axis=-1)   # (R, n, 2)
    ab = pmap.coords(ctx.samples.points[members])                                         # (K, 2)
    sample, origin_ab, turn = [], [], []
    for anchor in [None] + anchor_cups(offsets):
        origin = np.broadcast_to(ab[:, None, :], (len(ab), len(t), 2))
        if anchor is not None:
            origin = origin - turned[None, :, anchor, :]
        keep = np.ones(origin.shape[:2], dtype=bool)
        if anchor is not None:
            # A frame centre on this plane is a sample's own placement already.
            keep = ~(np.abs(map_heights(pmap, origin.reshape(-1, 1, 2))[:, 0]) <= LEVEL_TOL_MM)
            keep = keep.reshape(origin.shape[:2])
        rows, cols = np.nonzero(keep)
        sample.append(members[rows])
        origin_ab.append(origin[rows, cols])
        turn.append(cols)
    sample, origin_ab, turn = np.concatenate(sample), np.concatenate(origin_ab), np.concatenate(turn)
    cups_ab = origin_ab[:, None, :] + turned[turn]
    x = c[turn, None] * pmap.e1 + s[turn, None] * pmap.e2
    origin = origin_ab[:, :1] * pmap.e1 + origin_ab[:, 1:] * pmap.e2 + pmap.offset * pmap.normal
    placed = Placements(sample=sample, origin=origin, x=x, z=np.broadcast_to(pmap.normal, x.shape).copy(),
                        turn_deg=turns[turn], heights=map_heights(pmap, cups_ab), ab=cups_ab)
    return placed, pmap


def _curved_batch(ctx: PlanContext, tool: SuctionArray, chunk, turns) -> Placements:
    """Centre-anchored placements of curved samples ``chunk``: one ray per cup centre."""
    normals = ctx.samples.normals[chunk]
    x0, y0 = tangent_frames(normals)
    t = np.radians(turns)[None, :, None]
    x = (np.cos(t) * x0[:, None, :] + np.sin(t) * y0[:, None, :]).reshape(-1, 3)
    z = np.repeat(normals, len(turns), axis=0)
    origin = np.repeat(ctx.samples.points[chunk], len(turns), axis=0)
    heights = local_heights(ctx.caster, origin, z, tool.offsets_mm, x_axes=x)
    return Placements(sample=np.repeat(chunk, len(turns)), origin=origin, x=x, z=z,
                      turn_deg=np.tile(turns, len(chunk)), heights=heights)


def _frame_corners(ctx: PlanContext, points: np.ndarray, normal: np.ndarray, offset: float, reach: float,
                   cup_reach: float) -> np.ndarray:
    """(2, 3) the corners of the plane map of one plane of samples, ``reach`` mm around them, cut to
    the part's own extent seen along the normal grown by ``cup_reach`` (what one cup's test looks at
    around its centre): rays farther out miss, so they are not cast, and a cup beyond the part sees
    the misses nearer."""
    e1, e2 = tangent_frames(normal[None])
    plane = np.column_stack([e1[0], e2[0]])
    ab = points @ plane
    part_ab = ctx.part.mesh.vertices @ plane
    lo = np.maximum(ab.min(axis=0) - reach, part_ab.min(axis=0) - cup_reach)
    hi = np.maximum(np.minimum(ab.max(axis=0) + reach, part_ab.max(axis=0) + cup_reach), lo)
    return np.array([lo, hi]) @ plane.T + offset * normal


class _SharedMaps:
    """The plane maps of the planes of samples, cast once per normal where several planes share it
    (a casting's parallel faces at many levels) and their maps' union is no larger than the maps
    together.

    ``geometry.heightmap.plane_map`` anchors its lattice at multiples of h and casts every ray from
    the same height above the part for one normal, so a plane's map is the union's cells over its
    own rectangle, less its offset: the same rays, the same numbers (h a multiple of 2^-10 mm, so
    that the lattice's coordinates are exact sums). A union map is dropped after its last plane."""

    def __init__(self, ctx: PlanContext, tool: SuctionArray, groups):
        self.ctx, self.h = ctx, ctx.options.resolution_mm
        reach, near = frame_reach(tool, ctx.options), cup_reach(tool, ctx.options)
        self.groups = [(normal, offset, _frame_corners(ctx, ctx.samples.points[members], normal, offset, reach, near))
                       for members, normal, offset in groups]
        exact = float(self.h * 1024.0).is_integer()
        self.left: dict[bytes, int] = {}
        spans: dict[bytes, list] = {}
        for normal, _, corners in self.groups:
            spans.setdefault(normal.tobytes(), []).append(self._lattice(normal, corners))
        self.union: dict[bytes, tuple] = {}
        for key, lattices in spans.items():
            lo = np.min([lat[0] for lat in lattices], axis=0)
            hi = np.max([lat[0] + (lat[1] - 1) * self.h for lat in lattices], axis=0)
            cells = np.prod(np.rint((hi - lo) / self.h) + 1)
            if exact and len(lattices) > 1 and cells <= sum(np.prod(lat[1]) for lat in lattices):
                self.union[key] = (lo, hi)
                self.left[key] = len(lattices)
        self.cast: dict[bytes, object] = {}

    def _lattice(self, normal, corners):
        """(lo (2,) mm, shape (2,)) of the lattice ``plane_map`` casts over ``corners``."""
        e1, e2 = tangent_frames(normal[None])
        ab = np.column_stack([corners @ e1[0], corners @ e2[0]])
        lo = np.floor(ab.min(axis=0) / self.h) * self.h
        hi = np.ceil(ab.max(axis=0) / self.h) * self.h
        return lo, np.rint((hi - lo) / self.h).astype(int) + 1

    def take(self, g: int):
        """The plane map of plane ``g``."""
        import dataclasses

        normal, offset, corners = self.groups[g]
        key = normal.tobytes()
        if key not in self.union:
            return plane_map(self.ctx.caster, corners, normal, offset, 0.0, self.h)
        if key not in self.cast:
            lo, hi = self.union[key]
            e1, e2 = tangent_frames(normal[None])
            # Corners a quarter cell inside the union's outer cells: the lattice is exactly the union's.
            inner = np.array([lo + 0.25 * self.h, hi - 0.25 * self.h])
            self.cast[key] = plane_map(self.ctx.caster, inner @ np.vstack([e1[0], e2[0]]), normal, 0.0, 0.0, self.h)
        whole = self.cast[key]
        lo, shape = self._lattice(normal, corners)
        i, j = np.rint((lo - np.array([whole.a0, whole.b0])) / self.h).astype(int)
        pmap = dataclasses.replace(whole, offset=offset, a0=float(lo[0]), b0=float(lo[1]),
                                   heights=whole.heights[i:i + shape[0], j:j + shape[1]] - offset)
        self.left[key] -= 1
        if self.left[key] == 0:
            del self.cast[key]
        return pmap


def map_heights(pmap, ab: np.ndarray) -> np.ndarray:
    """Heights (M, n) mm of the map at map coordinates ``ab`` (M, n, 2) (the nearest cell; -inf
    outside the lattice)."""
    padded = _padded(pmap)
    na, nb = padded.shape
    # Cells are counted from the padding's corner: every coordinate off the lattice lands on it.
    i = np.clip(np.floor((ab[..., 0] - pmap.a0) / pmap.h + 1.5), 0, na - 1).astype(np.intp)
    j = np.clip(np.floor((ab[..., 1] - pmap.b0) / pmap.h + 1.5), 0, nb - 1).astype(np.intp)
    return padded.ravel()[i * nb + j]


def _padded(pmap) -> np.ndarray:
    """The map's heights with a border of -inf (kept on the map: one per plane map)."""
    padded = getattr(pmap, "_padded", None)
    if padded is None:
        padded = np.pad(pmap.heights, 1, constant_values=-np.inf)
        pmap._padded = padded
    return padded
