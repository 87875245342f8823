"""Which points of a face's UV grid lie inside the face: its triangulation's outline in UV says so
for every point clear of the outline, OpenCASCADE's classifier for the few near it.

The triangles OpenCASCADE meshed a face with cover its trimmed domain in UV: their outline (the
triangle edges used once) is a closed polygon whose nodes lie on the face's boundary curves, within
the mesh's chord tolerance of them between nodes. A grid point farther from that outline than the
chord tolerance (mapped into UV) lies on the same side of the polygon and of the true boundary, so
the polygon's even-odd rule, cast along each grid row, decides it; points nearer are left to the
exact classifier. Both answers are then those the exact classifier alone would give.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The UV band left to the exact classifier is this many times the mesh's chord tolerance (and the
#: edges' own tolerance) carried into UV by the steepest parameter change per mm along the mesh.
BAND_SAFETY = 4.0
#: A face's mesh may differ in area from the face by this share (chords cut curved surfaces short),
#: plus its outline's length times the chord tolerance, twice; a larger difference means the mesh
#: missed part of the face, which is then classified point by point.
MESH_AREA_SHARE = 0.02


@dataclass
class Outlines:
    """Every face's mesh outline in UV, made for all faces at once (``outlines``): face f's segments
    are ``segments[starts[f]:starts[f + 1]]`` (S, 2, 2); ``band`` (F, 2) its UV band (u, v); ``usable``
    (F,) False where the face must be classified point by point (no mesh or UV nodes, a mesh whose
    area is not the face's, or a band as wide as a quarter of the face's UV box)."""

    segments: np.ndarray
    starts: np.ndarray
    band: np.ndarray
    usable: np.ndarray

    def of(self, face: int):
        """(segments (S, 2, 2), band (2,)) of a usable face, else None."""
        if not self.usable[face]:
            return None
        return self.segments[self.starts[face]:self.starts[face + 1]], self.band[face]


def outlines(meshes: list, uvs: list, plane: np.ndarray, tolerance_mm: np.ndarray, face_areas: np.ndarray,
             uv_size: np.ndarray) -> Outlines:
    """The Outlines of F faces: ``meshes`` (each with ``nodes`` (V, 3) mm and ``triangles`` (T, 3), or
    None), their UV nodes ``uvs`` ((V, 2) or None), which are planes (their UV are mm), each face's
    chord tolerance (mm), area (mm^2) and UV box size (F, 2).

    A face's band is ``BAND_SAFETY`` x its tolerance x the largest change of u (of v) per mm along
    the edges of its triangles that touch the outline (1 on a plane), where the boundary's UV error
    is made; edges of no 3D length (a degenerate pole) are left out. Its mesh may differ in area
    from the face by ``MESH_AREA_SHARE`` plus twice the outline's length times the tolerance."""
    count = len(meshes)
    real = [f for f in range(count) if meshes[f] is not None and uvs[f] is not None and len(meshes[f].triangles)]
    usable = np.zeros(count, dtype=bool)
    band = np.full((count, 2), np.inf)
    if not real:
        return Outlines(np.zeros((0, 2, 2)), np.zeros(count + 1, dtype=np.int64), band, usable)
    sizes = np.array([len(meshes[f].nodes) for f in real])
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    nodes = np.vstack([meshes[f].nodes for f in real])
    uv = np.vstack([uvs[f] for f in real])
    node_face = np.repeat(np.array(real), sizes)
    triangles = np.vstack([meshes[f].triangles + offsets[k] for k, f in enumerate(real)])
    triangle_face = node_face[triangles[:, 0]]
    boundary = _outline_edges(triangles, len(nodes))
    edge_face = node_face[boundary[:, 0]]
    corners = nodes[triangles]
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    mesh_area = np.bincount(triangle_face, weights=area, minlength=count)
    perimeter = np.bincount(edge_face, weights=np.linalg.norm(nodes[boundary[:, 0]] - nodes[boundary[:, 1]], axis=1),
                            minlength=count)
    curved = ~plane[triangle_face]   # a plane's UV are mm: its scale is 1
    scale = _uv_per_mm(triangles[curved], triangle_face[curved], boundary, nodes, uv, count)
    scale[plane] = 1.0
    band = BAND_SAFETY * tolerance_mm[:, None] * scale
    usable[real] = True
    usable &= np.abs(mesh_area - face_areas) <= MESH_AREA_SHARE * face_areas + 2.0 * perimeter * tolerance_mm
    usable &= np.all(band < 0.25 * uv_size, axis=1)
    order = np.argsort(edge_face, kind="stable")
    starts = np.searchsorted(edge_face[order], np.arange(count + 1))
    return Outlines(uv[boundary[order]], starts, band, usable)


def _outline_edges(triangles: np.ndarray, n_nodes: int) -> np.ndarray:
    """(S, 2) node index pairs of the triangle edges used by one triangle only (the outline),
    ``triangles`` (T, 3) node indices."""
    edges = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    # One integer per edge: sorting numbers is many times cheaper than sorting rows.
    key = np.sort(edges[:, 0] * n_nodes + edges[:, 1])
    alone = np.ones(len(key), dtype=bool)
    same = key[1:] == key[:-1]
    alone[1:] &= ~same
    alone[:-1] &= ~same
    key = key[alone]
    return np.column_stack([key // n_nodes, key % n_nodes])


def _uv_per_mm(triangles, triangle_face, boundary, nodes, uv, count: int) -> np.ndarray:
    """(F, 2): per face, the largest change of u and of v per mm along the edges of its triangles
    that touch its outline (inf where no such edge has a 3D length)."""
    on_outline = np.zeros(len(uv), dtype=bool)
    on_outline[boundary.ravel()] = True
    touching = on_outline[triangles].any(axis=1)
    triangles, faces = triangles[touching], triangle_face[touching]
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    faces = np.concatenate([faces, faces, faces])
    length = np.linalg.norm(nodes[edges[:, 0]] - nodes[edges[:, 1]], axis=1)
    real = length > 1e-9
    ratio = np.abs(uv[edges[real, 0]] - uv[edges[real, 1]]) / length[real, None]
    faces = faces[real]
    order = np.argsort(faces, kind="stable")
    present, first = np.unique(faces[order], return_index=True)
    scale = np.full((count, 2), np.inf)
    if len(present):
        scale[present] = np.maximum.reduceat(ratio[order], first, axis=0)
    return scale


def grids_inside(grids: list, outlines: list) -> list:
    """For F faces at once, each a grid ``(us (nu,), vs (nv,))`` (each increasing) and an outline
    ``(segments (S, 2, 2), band (2,))`` in UV: per face (inside, unsure), (nu, nv) bool each.
    ``inside``: the even-odd rule of the outline; ``unsure``: points within ``band`` (u, v) of an
    outline segment, whose answer is left to the exact classifier."""
    if not grids:
        return []
    faces = _Faces(grids, outlines)
    inside, unsure = faces.even_odd(), faces.near()
    return [(inside[a:b].reshape(nu, nv), unsure[a:b].reshape(nu, nv))
            for a, b, nu, nv in zip(faces.points[:-1], faces.points[1:], faces.nu, faces.nv)]


class _Faces:
    """The grids and outlines of many faces laid end to end: grid values and outline segments
    carry a per-face shift that keeps each face's values apart from and above the previous face's,
    so one sorted search serves every face at once."""

    def __init__(self, grids: list, outlines: list):
        self.nu = np.array([len(us) for us, _ in grids])
        self.nv = np.array([len(vs) for _, vs in grids])
        segments = [segment for segment, _ in outlines]
        self.band = np.array([band for _, band in outlines], dtype=float).reshape(-1, 2)
        count = np.array([len(segment) for segment in segments])
        self.face = np.repeat(np.arange(len(grids)), count)   # each segment's face
        self.segments = np.concatenate(segments) if len(self.face) else np.zeros((0, 2, 2))
        lo = np.array([[us.min(), vs.min()] for us, vs in grids])
        hi = np.array([[us.max(), vs.max()] for us, vs in grids])
        if len(self.face):
            np.minimum.at(lo, self.face, self.segments.min(axis=1))
            np.maximum.at(hi, self.face, self.segments.max(axis=1))
        width = hi - lo + 2.0 * np.where(np.isfinite(self.band), self.band, 0.0) + 1.0
        self.shift = np.cumsum(width, axis=0) - width - lo     # (F, 2): face f's values + shift[f] are its keys
        self.us = np.concatenate([us + self.shift[f, 0] for f, (us, _) in enumerate(grids)])
        self.vs = np.concatenate([vs + self.shift[f, 1] for f, (_, vs) in enumerate(grids)])
        self.u_first = np.cumsum(self.nu) - self.nu
        self.v_first = np.cumsum(self.nv) - self.nv
        self.points = np.concatenate([[0], np.cumsum(self.nu * self.nv)])
        steps = [(np.diff(us).min() if len(us) > 1 else np.inf, np.diff(vs).min() if len(vs) > 1 else np.inf)
                 for us, vs in grids]
        self.step = np.array(steps, dtype=float).reshape(-1, 2)

    def even_odd(self) -> np.ndarray:
        """(points,) odd count of outline crossings left of each grid point along its row."""
        f = self.face
        (u1, v1), (u2, v2) = self.segments[:, 0].T, self.segments[:, 1].T
        low, high = np.minimum(v1, v2) + self.shift[f, 1], np.maximum(v1, v2) + self.shift[f, 1]
        # Half-open spans [low, high): a row through a shared node crosses exactly one of its segments.
        first = np.searchsorted(self.vs, low, side="left")
        count = np.searchsorted(self.vs, high, side="left") - first
        crossing = np.repeat(np.arange(len(f)), count)
        row = np.arange(len(crossing)) - np.repeat(np.cumsum(count) - count, count) + first[crossing]
        cf = f[crossing]
        t = (self.vs[row] - self.shift[cf, 1] - v1[crossing]) / (v2[crossing] - v1[crossing])
        u = u1[crossing] + t * (u2[crossing] - u1[crossing]) + self.shift[cf, 0]
        # A crossing counts for every grid point of its row right of it (u < u_i): marks in rows of
        # nu + 1 cells, summed along the row.
        column = np.searchsorted(self.us, u, side="right") - self.u_first[cf]
        row_cells = np.repeat(self.nu + 1, self.nv)
        row_start = np.cumsum(row_cells) - row_cells
        marks = np.bincount(row_start[row] + column, minlength=int(row_cells.sum()))
        total = np.concatenate([[0], np.cumsum(marks)])
        # Point (f, i, j) sits at cell i of row v_first[f] + j.
        face_of_point = np.repeat(np.arange(len(self.nu)), self.nu * self.nv)
        local = np.arange(self.points[-1]) - self.points[face_of_point]
        i, j = local // self.nv[face_of_point], local % self.nv[face_of_point]
        start = row_start[self.v_first[face_of_point] + j]
        return (total[start + i + 1] - total[start]) % 2 == 1

    def near(self) -> np.ndarray:
        """(points,) grid points inside the box, widened by the face's band, of a piece of one of
        its outline segments; pieces are no longer than a grid step along either axis."""
        f = self.face
        near = np.zeros(self.points[-1], dtype=bool)
        if len(f) == 0:
            return near
        start, delta = self.segments[:, 0], self.segments[:, 1] - self.segments[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            pieces = np.nan_to_num(np.abs(delta) / self.step[f], nan=0.0, posinf=0.0).max(axis=1)
        pieces = np.maximum(1, np.ceil(pieces)).astype(np.int64)
        owner = np.repeat(np.arange(len(f)), pieces)
        k = np.arange(len(owner)) - np.repeat(np.cumsum(pieces) - pieces, pieces)
        a = start[owner] + delta[owner] * (k / pieces[owner])[:, None]
        b = start[owner] + delta[owner] * ((k + 1) / pieces[owner])[:, None]
        pf = f[owner]
        lo = np.minimum(a, b) - self.band[pf] + self.shift[pf]
        hi = np.maximum(a, b) + self.band[pf] + self.shift[pf]
        i0 = np.searchsorted(self.us, lo[:, 0], side="left") - self.u_first[pf]
        i1 = np.searchsorted(self.us, hi[:, 0], side="right") - self.u_first[pf]
        j0 = np.searchsorted(self.vs, lo[:, 1], side="left") - self.v_first[pf]
        j1 = np.searchsorted(self.vs, hi[:, 1], side="right") - self.v_first[pf]
        i0, j0 = np.maximum(i0, 0), np.maximum(j0, 0)
        i1, j1 = np.minimum(i1, self.nu[pf]), np.minimum(j1, self.nv[pf])
        wide, tall = np.maximum(i1 - i0, 0), np.maximum(j1 - j0, 0)
        cells = wide * tall
        box = np.repeat(np.arange(len(pf)), cells)
        within = np.arange(len(box)) - np.repeat(np.cumsum(cells) - cells, cells)
        i = i0[box] + within // np.maximum(tall[box], 1)
        j = j0[box] + within % np.maximum(tall[box], 1)
        near[self.points[pf[box]] + i * self.nv[pf[box]] + j] = True
        return near


def points_inside(points: np.ndarray, segments: np.ndarray, band: np.ndarray):
    """For a few scattered UV ``points`` (P, 2) and an outline ``segments`` (S, 2, 2): (inside, unsure),
    (P,) bool each, as ``grid_inside`` says them for a grid (P x S work)."""
    (u1, v1), (u2, v2) = segments[:, 0].T, segments[:, 1].T
    u, v = points[:, :1], points[:, 1:]
    spans = (np.minimum(v1, v2) <= v) & (v < np.maximum(v1, v2))
    with np.errstate(divide="ignore", invalid="ignore"):
        at = u1 + (v - v1) / (v2 - v1) * (u2 - u1)
    inside = (spans & (at < u)).sum(axis=1) % 2 == 1
    lo = np.minimum(segments[:, 0], segments[:, 1]) - band
    hi = np.maximum(segments[:, 0], segments[:, 1]) + band
    # A segment's widened box holds every point within the band of it: those are left to the classifier.
    boxed = (lo[None, :, 0] <= u) & (u <= hi[None, :, 0]) & (lo[None, :, 1] <= v) & (v <= hi[None, :, 1])
    near = boxed & (_segment_gap(points, segments, band) <= np.sqrt(2.0))  # the band's box lies in that circle
    return inside, near.any(axis=1)


def _segment_gap(points: np.ndarray, segments: np.ndarray, band: np.ndarray) -> np.ndarray:
    """(P, S): each point's distance to each segment, in units of the band (u and v scaled apart)."""
    scale = 1.0 / np.maximum(band, 1e-300)
    a, b = segments[:, 0] * scale, segments[:, 1] * scale
    p = points[:, None, :] * scale
    ab = b - a
    t = np.clip(np.einsum("psk,sk->ps", p - a, ab) / np.maximum(np.einsum("sk,sk->s", ab, ab), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=2)
