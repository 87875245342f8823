"""Stage 2, sample surface: points on every B-rep face with the exact outward normal.

Each face gets a grid in its UV parameters whose steps are ``spacing`` mm long on the surface
(from the face's mean iso-line lengths), cell-centred, so a face of area A gets about A / spacing^2
points. Points outside the face's trimmed boundary (holes, cut-outs) are dropped: all faces' grids
at once against their mesh outlines, OpenCASCADE's classifier for the few points near an outline
(the classifier's answers throughout: ``cad.classify``). On each flat face the foot of the centre
of mass is added when it lies on the face: that is where suction torque is least, so the best grasp
is never lost between grid points. On each plane face the pole of inaccessibility of its outline
(the centre of the largest circle inside it, ``polygon_pole``) is added too: the point with the most
room for a cup, which grid points on a small boss or pad miss.
A face smaller than ``SMALL_FACE_CELLS`` spacings across both ways is sampled that much finer.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cadgrasp.part.model import Part, PartReading

#: Spacing bounds (mm) for the default, which is the part's bounding diagonal / 60 clamped to them,
#: widened further on very large parts so that the default never exceeds DEFAULT_SAMPLE_BUDGET samples.
MIN_DEFAULT_SPACING = 1.0
MAX_DEFAULT_SPACING = 5.0
DEFAULT_SAMPLE_BUDGET = 150_000
_MAX_GRID_PER_FACE = 250_000
#: A face less than this many spacings across (both ways) is sampled at its size / this, at most this
#: many times finer than the part's spacing: up to this many squared points, wherever the face is small.
SMALL_FACE_CELLS = 4
#: The pole of a face is located to this (mm) on faces up to POLE_CELLS of it long; a longer face's
#: search stops at its length / POLE_CELLS, and the point found climbs to a local peak of the room
#: to POLE_STEP_MM (see ``polygon_pole``).
POLE_TOLERANCE_MM = 0.01
POLE_CELLS = 500
POLE_STEP_MM = 0.005
_COMPASS = np.array([(np.cos(a), np.sin(a)) for a in np.arange(8) * np.pi / 4])


@dataclass
class SurfaceSamples:
    points: np.ndarray    # (N, 3) mm, on the exact surface
    normals: np.ndarray   # (N, 3) unit, out of the material
    face: np.ndarray      # (N,) B-rep face index
    planar: np.ndarray    # (N,) True where the face lies in a plane (analytic or a flat B-spline)
    spacing: float        # mm

    def __len__(self) -> int:
        return len(self.points)

    def take(self, index) -> "SurfaceSamples":
        return SurfaceSamples(self.points[index], self.normals[index], self.face[index],
                              self.planar[index], self.spacing)


def default_spacing(part: Part) -> float:
    diagonal = float(np.linalg.norm(part.extent))
    spacing = float(np.clip(diagonal / 60.0, MIN_DEFAULT_SPACING, MAX_DEFAULT_SPACING))
    return max(spacing, float(np.sqrt(part.area / DEFAULT_SAMPLE_BUDGET)))


def _axis_centres(lo: float, hi: float, length_mm: float, spacing: float) -> np.ndarray:
    count = max(1, int(round(length_mm / spacing)))
    step = (hi - lo) / count
    return lo + (np.arange(count) + 0.5) * step


def small_face_spacing(spacing: float, length_u: float, length_v: float) -> float:
    """Sample spacing (mm) on a face whose UV extents are ``length_u`` x ``length_v`` mm: ``spacing``,
    or on a face less than SMALL_FACE_CELLS spacings across both ways, its larger extent over that
    (never finer than spacing / SMALL_FACE_CELLS)."""
    across = max(length_u, length_v)
    if across >= SMALL_FACE_CELLS * spacing:
        return spacing
    return max(across / SMALL_FACE_CELLS, spacing / SMALL_FACE_CELLS)


def face_polygon(part: Part, index: int, e1: np.ndarray, e2: np.ndarray, origin=None):
    """The region of a flat face in the in-plane coordinates (points - origin) @ (e1, e2), mm: the union
    of the face's mesh triangles (holes and cut-outs excluded), a shapely (Multi)Polygon, empty when
    the face has no triangle. Its outline lies on the B-rep edges within the mesh's chord tolerance."""
    import shapely

    corners = part.face_corners(index)
    if len(corners) == 0:
        return shapely.Polygon()
    corners = corners - (0.0 if origin is None else np.asarray(origin, float))
    flat = np.stack([corners @ np.asarray(e1, float), corners @ np.asarray(e2, float)], axis=-1)  # (T, 3, 2)
    triangles = shapely.polygons(flat)
    # The triangles of one face tile it edge to edge: a coverage, whose union is many times cheaper
    # than an overlay's. A tiling that is not one (its union loses or gains area) is overlaid.
    area = float(shapely.area(triangles).sum())
    try:
        region = shapely.coverage_union_all(triangles)
    except shapely.errors.GEOSException:
        region = None
    if region is None or abs(region.area - area) > 1e-9 * max(area, 1.0) or not region.is_valid:
        region = shapely.union_all(triangles)
    return region.buffer(0)


def plane_face_pole(part: Part, index: int, origin, e1, e2) -> np.ndarray:
    """(0 or 1, 2) in-plane coordinates of the pole of inaccessibility of a plane face (of its largest
    piece): the centre of the largest circle inside its outline (``polygon_pole``)."""
    region = face_polygon(part, index, e1, e2, origin)
    if region.is_empty:
        return np.zeros((0, 2))
    pieces = getattr(region, "geoms", [region])
    largest = max(pieces, key=lambda g: g.area)
    if largest.area <= 0:
        return np.zeros((0, 2))
    return polygon_pole(largest)[None]


def polygon_pole(polygon) -> np.ndarray:
    """(2,) a point of ``polygon`` with about the most room (distance to its outline), mm.

    GEOS's branch and bound (shapely's ``polylabel``) finds the largest room to within a
    tolerance, at a cost of the polygon's length over the tolerance: POLE_TOLERANCE_MM on a polygon
    up to POLE_CELLS of it long; on a longer one the tolerance is its length / POLE_CELLS, and the
    point found then climbs by compass steps, halved down to POLE_STEP_MM, while the room grows: the
    local peak it reaches holds the room to about POLE_STEP_MM, as on a small face (a strip's
    centre line, a boss's centre)."""
    import shapely
    from shapely.ops import polylabel

    minx, miny, maxx, maxy = polygon.bounds
    tolerance = max(POLE_TOLERANCE_MM, max(maxx - minx, maxy - miny) / POLE_CELLS)
    found = polylabel(polygon, tolerance=tolerance)
    point = np.array([found.x, found.y])
    if tolerance == POLE_TOLERANCE_MM:
        return point
    boundary = polygon.boundary
    shapely.prepare(polygon)
    room, step = boundary.distance(found), tolerance
    while step > POLE_STEP_MM:
        trial = point + step * _COMPASS
        rooms = shapely.distance(boundary, shapely.points(trial))
        rooms[~shapely.contains_xy(polygon, trial[:, 0], trial[:, 1])] = -np.inf
        best = int(np.argmax(rooms))
        if rooms[best] > room:
            point, room = trial[best], rooms[best]
        else:
            step /= 2.0
    return point


def face_survey(brep) -> list[tuple]:
    """Per face of a ``cad`` B-rep handle: (its FaceGeometry, its UV extents in mm (u, v)). It
    depends on no spacing and no mesh, so it can be made beside the tessellation."""
    evaluator = brep.evaluator
    survey = []
    for index in range(brep.n_faces):
        geometry = evaluator.geometry(index)
        u0, u1, v0, v1 = geometry.uv_bounds
        if geometry.is_plane:
            lengths = (u1 - u0, v1 - v0)  # a plane's parameters are lengths in mm
        else:
            lengths = evaluator.iso_lengths(index)
        survey.append((geometry, lengths))
    return survey


def sample_surface(part: "Part | PartReading", spacing: float | None = None,
                   survey: list | None = None) -> SurfaceSamples:
    """Sample every face of the part at ``spacing`` mm (default: see ``default_spacing``).
    ``survey``: the part's ``face_survey``, when made already."""
    spacing = checked_spacing(part, spacing)
    survey = face_survey(part.brep) if survey is None else survey
    return join_samples(face_samples(part, survey, spacing, range(len(survey))), spacing)


def checked_spacing(part: "Part | PartReading", spacing: float | None) -> float:
    """The sample spacing (mm): ``spacing``, or the part's default when None; ValueError unless positive."""
    spacing = default_spacing(part) if spacing is None else float(spacing)
    if not np.isfinite(spacing) or spacing <= 0:
        raise ValueError(f"spacing must be positive, got {spacing}")
    return spacing


def face_samples(part, survey: list, spacing: float, faces) -> dict:
    """{face index: (points (k, 3) mm, outward normals (k, 3), flat)} of the faces ``faces`` that get
    samples. ``part`` gives the B-rep (``brep``) and ``centre_of_mass``; plane faces also need its
    mesh (``face_corners``: their pole), other faces do not."""
    evaluator = part.brep.evaluator
    faces = list(faces)
    grids = [face_grid(survey[index][0], survey[index][1], spacing) for index in faces]
    blocks = {}
    for index, (us, vs), grid_inside in zip(faces, grids, evaluator.inside_grids(faces, grids)):
        geometry = survey[index][0]
        grid = np.column_stack([np.repeat(us, len(vs)), np.tile(vs, len(us))])
        extra = _extra_uv(part, index, geometry)
        uv = np.vstack([grid[grid_inside.ravel()], extra[evaluator.inside_points(index, extra)]])
        if len(uv) == 0:
            continue
        if geometry.is_plane:
            points = (geometry.plane_origin + uv[:, :1] * geometry.plane_u + uv[:, 1:] * geometry.plane_v)
            normals = np.broadcast_to(geometry.plane_normal, points.shape).copy()
        else:
            points, normals, ok = evaluator.points_normals(index, uv)
            points, normals = points[ok], normals[ok]  # singular points (cone apex, pole) have no normal
            if geometry.is_flat:
                normals = np.broadcast_to(geometry.flat_normal, points.shape).copy()
        blocks[index] = (points, normals, geometry.is_flat)
    return blocks


def face_grid(geometry, lengths: tuple, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """The cell-centred UV grid of one face at ``spacing`` mm (``small_face_spacing``; at most
    ``_MAX_GRID_PER_FACE`` points): its u values (nu,) and v values (nv,), each increasing."""
    length_u, length_v = lengths
    u0, u1, v0, v1 = geometry.uv_bounds
    face_spacing = small_face_spacing(spacing, length_u, length_v)
    if length_u * length_v / face_spacing ** 2 > _MAX_GRID_PER_FACE:
        scale = np.sqrt(length_u * length_v / face_spacing ** 2 / _MAX_GRID_PER_FACE)
        length_u, length_v = length_u / scale, length_v / scale
    return _axis_centres(u0, u1, length_u, face_spacing), _axis_centres(v0, v1, length_v, face_spacing)


def _extra_uv(part, index: int, geometry) -> np.ndarray:
    """(0..2, 2) UV points sampled on a flat face besides its grid: the foot of the centre of mass
    and, on a plane face, the pole of its outline."""
    if geometry.is_plane:
        foot = part.centre_of_mass - geometry.plane_origin
        return np.vstack([[[foot @ geometry.plane_u, foot @ geometry.plane_v]],
                          plane_face_pole(part, index, geometry.plane_origin, geometry.plane_u, geometry.plane_v)])
    if geometry.is_flat:
        return part.brep.evaluator.uv_of(index, part.centre_of_mass)[None]
    return np.zeros((0, 2))


#: Relative cost of a sample on a curved face (its classification and exact normal) to one on a
#: plane face (its classification), and of a plane face's pole in samples, for ``sampling_shares``.
_CURVED_SAMPLE_COST = 3.0
_POLE_COST = 200.0


def sampling_shares(survey: list, spacing: float) -> tuple[list[int], list[int]]:
    """Face indices in two shares of about equal sampling work: (the share with every plane face,
    whose poles need the mesh; the other, of curved faces only). Only the work's split depends on
    it, never the samples (``join_samples`` puts them back in face order)."""
    weights = []
    for geometry, (length_u, length_v) in survey:
        face_spacing = small_face_spacing(spacing, length_u, length_v)
        cells = min(max(1, round(length_u / face_spacing)) * max(1, round(length_v / face_spacing)),
                    _MAX_GRID_PER_FACE)
        weights.append(cells + _POLE_COST if geometry.is_plane else _CURVED_SAMPLE_COST * cells)
    half = sum(weights) / 2.0
    other, taken = [], 0.0
    for index, (geometry, _) in enumerate(survey):
        if not geometry.is_plane and taken + weights[index] <= half:
            other.append(index)
            taken += weights[index]
    chosen = set(other)
    return [i for i in range(len(survey)) if i not in chosen], other


def join_samples(blocks: dict, spacing: float) -> SurfaceSamples:
    """The SurfaceSamples of ``face_samples`` blocks (from one or more calls), in face order."""
    order = sorted(blocks)
    if not order:
        empty = np.zeros((0, 3))
        return SurfaceSamples(empty, empty, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool), spacing)
    return SurfaceSamples(
        points=np.vstack([blocks[i][0] for i in order]),
        normals=np.vstack([blocks[i][1] for i in order]),
        face=np.concatenate([np.full(len(blocks[i][0]), i) for i in order]).astype(np.int64),
        planar=np.concatenate([np.full(len(blocks[i][0]), blocks[i][2]) for i in order]),
        spacing=spacing,
    )
