"""Resting poses: how the part lies on a horizontal support (a table, a conveyor, a tray).

A rigid part dropped on a plane comes to rest on a face of its convex hull. Quasi-statically
(Goldberg; Wiegley et al.), a hull facet is *stable* when the centre of mass projects inside it;
an unstable facet topples over the edge nearest to that projection onto its neighbour, until it
reaches a stable facet. The chance of resting on a stable facet is the solid angle, seen from the
centre of mass, of every hull facet that ends on it, over 4 pi: the chance that a random
orientation puts one of them lowest.

Coplanar hull triangles form one facet. Stable facets that share a curved B-rep face in contact
with the plane (a cylinder lying on its side: one tessellation strip after another) are one pose
family: the part rolls between them, and the family rests where the centre of mass is lowest.
Families whose up directions are within ``MERGE_DEG`` are one pose. Poses under
``MIN_PROBABILITY`` are dropped (so the listed probabilities may sum to less than 1) and at most
``MAX_POSES`` are kept, most probable first.

Frames: ``up`` (3,) unit vector in the part frame, the direction that points to world +Z when the
part lies in the pose. ``transform`` (4, 4) maps part coordinates (mm) to the world: the support
plane is world z = 0, world +Z is up, the centre of mass sits above the world origin, and the
rotation is the smallest one taking ``up`` onto +Z (a half turn about +X when ``up`` is -Z).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

#: Hull triangles whose normals differ by less than this (rad) are one coplanar facet.
COPLANAR_RAD = 1e-4
#: Poses whose up directions differ by less than this are one pose.
MERGE_DEG = 1.0
MIN_PROBABILITY = 0.01
MAX_POSES = 12
#: A mesh vertex this close (mm) to the support plane touches it: tessellated planar faces are exact
#: to far better than this, and a curved face's chord error (0.05 mm) is far above it.
TOUCH_MM = 0.01
#: A mesh triangle is matched to a hull facet when their normals agree within this (deg); the
#: vertex distance (``TOUCH_MM``) then decides.
_NORMAL_MATCH_DEG = 1.0


@dataclass(frozen=True)
class RestingPose:
    """One way the part lies on the support.

    up : (3,) float, unit, part frame. probability : chance of coming to rest so, or None for a
    pose given by the user (``--up``). transform : (4, 4) float, part frame (mm) -> world (mm).
    support_face_ids : B-rep faces with a triangle lying in the support plane.
    com_height_mm : height of the centre of mass above the support, mm.
    """

    up: np.ndarray
    probability: float | None
    transform: np.ndarray
    support_face_ids: tuple
    com_height_mm: float

    @property
    def rotation(self) -> np.ndarray:
        return self.transform[:3, :3]

    def to_world(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) part-frame points, mm -> world points, mm."""
        return points @ self.rotation.T + self.transform[:3, 3]


def rotation_to_up(up: np.ndarray) -> np.ndarray:
    """(3, 3) the smallest rotation taking the unit vector ``up`` onto +Z (a half turn about +X for -Z)."""
    u = np.asarray(up, dtype=float)
    u = u / np.linalg.norm(u)
    c = u[2]
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    k = np.cross(u, [0.0, 0.0, 1.0])  # axis * sin
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + kx + kx @ kx / (1.0 + c)


def _transform(up: np.ndarray, vertices: np.ndarray, com: np.ndarray) -> tuple[np.ndarray, float]:
    rotation = rotation_to_up(up)
    z = vertices @ rotation[2]
    lowest = float(z.min())
    world_com = rotation @ com
    transform = np.eye(4)
    transform[:3, :3] = rotation
    transform[:3, 3] = (-world_com[0], -world_com[1], -lowest)
    return transform, float(world_com[2] - lowest)


def solid_angles(triangles: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(T,) solid angle (sr) of each triangle (T, 3, 3) seen from ``origin`` (Van Oosterom and
    Strackee, 1983). Unsigned: for triangles around the origin they sum to 4 pi."""
    r = triangles - origin
    a, b, c = r[:, 0], r[:, 1], r[:, 2]
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    numerator = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    denominator = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb
                   + np.einsum("ij,ij->i", b, c) * la)
    return 2.0 * np.arctan2(numerator, denominator)


def _components(n: int, pairs: np.ndarray) -> np.ndarray:
    """Connected-component label of each of ``n`` nodes joined by ``pairs`` (m, 2)."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _touching_triangles(mesh, normals: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mesh triangles lying in one of the planes n . x = d (outward normals (P, 3), offsets (P,)).

    Returns (triangle index, plane index) pairs: the triangle's normal matches the plane's within
    ``_NORMAL_MATCH_DEG`` and its three vertices are within ``TOUCH_MM`` of the plane."""
    chord = 2.0 * np.sin(np.radians(_NORMAL_MATCH_DEG) / 2.0)
    distance, plane = cKDTree(normals).query(mesh.face_normals, distance_upper_bound=chord)
    candidate = np.flatnonzero(np.isfinite(distance))
    plane = plane[candidate]
    corners = mesh.vertices[mesh.faces[candidate]]                          # (C, 3, 3)
    gap = offsets[plane][:, None] - np.einsum("ckj,cj->ck", corners, normals[plane])
    inside = np.all(np.abs(gap) <= TOUCH_MM, axis=1)
    return candidate[inside], plane[inside]


def _hull_facets(hull):
    """Coplanar groups of hull triangles: (label per triangle, number of facets)."""
    adjacency = hull.face_adjacency
    flat = adjacency[hull.face_adjacency_angles < COPLANAR_RAD]
    labels = _components(len(hull.faces), flat)
    return labels, int(labels.max()) + 1 if len(labels) else 0


def _topple_targets(hull, labels, n_facets, normals, offsets, com) -> np.ndarray:
    """The facet each facet rests on or topples to (itself when stable), (F,) int."""
    triangles = hull.triangles
    projection = com + (offsets - normals @ com)[:, None] * normals            # (F, 3) COM on each plane
    # Stable: the projection lies inside one of the facet's triangles (barycentric test).
    p = projection[labels]
    v0, v1, v2 = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    e1, e2, w = v1 - v0, v2 - v0, p - v0
    d11, d12, d22 = (np.einsum("ij,ij->i", x, y) for x, y in ((e1, e1), (e1, e2), (e2, e2)))
    w1, w2 = np.einsum("ij,ij->i", w, e1), np.einsum("ij,ij->i", w, e2)
    det = d11 * d22 - d12 * d12
    solid = det > 0  # qhull can leave zero-area slivers: they hold nothing
    det = np.where(solid, det, 1.0)
    s = (d22 * w1 - d12 * w2) / det
    t = (d11 * w2 - d12 * w1) / det
    eps = 1e-9
    inside = solid & (s >= -eps) & (t >= -eps) & (s + t <= 1.0 + eps)
    stable = np.zeros(n_facets, dtype=bool)
    stable[labels[inside]] = True

    # Boundary edges of each facet: hull edges between two different facets, with the facet across.
    pairs = hull.face_adjacency
    edges = hull.face_adjacency_edges
    fa, fb = labels[pairs[:, 0]], labels[pairs[:, 1]]
    border = fa != fb
    own = np.concatenate([fa[border], fb[border]])
    other = np.concatenate([fb[border], fa[border]])
    seg = np.concatenate([edges[border], edges[border]])
    a, b = hull.vertices[seg[:, 0]], hull.vertices[seg[:, 1]]
    q = projection[own]
    ab = b - a
    u = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    distance = np.linalg.norm(a + u[:, None] * ab - q, axis=1)
    # Outward in-plane normal of the edge: away from the facet's centroid.
    centroid = np.zeros((n_facets, 3))
    np.add.at(centroid, labels, hull.triangles_center * hull.area_faces[:, None])
    centroid /= np.bincount(labels, weights=hull.area_faces, minlength=n_facets)[:, None]
    outward = np.cross(ab, normals[own])
    outward *= np.sign(np.einsum("ij,ij->i", outward, a - centroid[own]))[:, None]
    outward /= np.linalg.norm(outward, axis=1, keepdims=True)
    beyond = np.einsum("ij,ij->i", q - a, outward)
    # Nearest edge first; at a shared corner, the edge the projection lies further beyond.
    order = np.lexsort((-beyond, np.round(distance, 9), own))
    first = order[np.r_[True, own[order][1:] != own[order][:-1]]]
    target = np.arange(n_facets)
    unstable_first = first[~stable[own[first]]]
    target[own[unstable_first]] = other[unstable_first]
    for _ in range(int(np.ceil(np.log2(max(n_facets, 2)))) + 2):  # pointer jumping to the sinks
        target = target[target]
    # A toppling chain lowers the centre of mass at every step, so it ends on a stable facet.
    return np.where(stable[target], target, np.arange(n_facets)), stable


def stable_poses(part, max_poses: int = MAX_POSES, min_probability: float = MIN_PROBABILITY,
                 merge_deg: float = MERGE_DEG) -> list[RestingPose]:
    """The part's stable resting poses on a horizontal plane, most probable first (module doc)."""
    mesh, com = part.mesh, np.asarray(part.centre_of_mass, dtype=float)
    hull = mesh.convex_hull
    labels, n_facets = _hull_facets(hull)
    area = np.bincount(labels, weights=hull.area_faces, minlength=n_facets)
    normals = np.zeros((n_facets, 3))
    np.add.at(normals, labels, hull.face_normals * hull.area_faces[:, None])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = np.zeros(n_facets)
    np.add.at(offsets, labels, np.einsum("ij,ij->i", hull.triangles_center, normals[labels]) * hull.area_faces)
    offsets /= area
    height = offsets - normals @ com                                         # COM above each facet, mm

    target, stable = _topple_targets(hull, labels, n_facets, normals, offsets, com)
    omega = solid_angles(hull.triangles, com)
    probability = np.bincount(target[labels], weights=omega, minlength=n_facets) / (4.0 * np.pi)

    sinks = np.flatnonzero(stable & (probability > 0))
    touching, plane = _touching_triangles(mesh, normals[sinks], offsets[sinks])
    faces_of_sink = [set() for _ in sinks]
    for s, face in zip(plane, part.triangle_face[touching]):
        faces_of_sink[s].add(int(face))
    # Families: sinks sharing a touching (hence curved) B-rep face, or with up directions within merge_deg.
    links = []
    by_face: dict[int, int] = {}
    for s, faces in enumerate(faces_of_sink):
        for face in sorted(faces):
            if face in by_face:
                links.append((by_face[face], s))
            by_face.setdefault(face, s)
    chord = 2.0 * np.sin(np.radians(merge_deg) / 2.0)
    links += sorted(cKDTree(normals[sinks]).query_pairs(chord)) if len(sinks) else []
    family = _components(len(sinks), np.array(links, dtype=np.int64))

    poses = []
    for f in np.unique(family):
        members = np.flatnonzero(family == f)
        # The family rests where the centre of mass is lowest; ties: the more probable, then the first.
        rep = members[np.lexsort((members, -probability[sinks[members]], np.round(height[sinks[members]], 6)))[0]]
        total = float(probability[sinks[members]].sum())
        if total < min_probability:
            continue
        up = -normals[sinks[rep]]
        transform, com_height = _transform(up, mesh.vertices, com)
        faces = sorted(set().union(*(faces_of_sink[m] for m in members)))
        poses.append(RestingPose(up=up, probability=total, transform=transform,
                                 support_face_ids=tuple(faces), com_height_mm=com_height))
    poses.sort(key=lambda p: (-round(p.probability, 9), *np.round(-p.up, 9)))
    return poses[:max_poses]


def pose_from_up(part, up) -> RestingPose:
    """The part lying as modelled with the part-frame axis ``up`` pointing up, on the plane below its
    lowest point (a fixture or a known orientation). Probability None."""
    up = np.asarray(up, dtype=float)
    up = up / np.linalg.norm(up)  # PlanOptions.validate refuses a zero or non-finite axis
    mesh, com = part.mesh, np.asarray(part.centre_of_mass, dtype=float)
    transform, com_height = _transform(up, mesh.vertices, com)
    lowest = float((mesh.vertices @ -up).max())
    touching, _ = _touching_triangles(mesh, -up[None, :], np.array([lowest]))
    faces = tuple(sorted(set(int(f) for f in part.triangle_face[touching])))
    return RestingPose(up=up, probability=None, transform=transform, support_face_ids=faces,
                       com_height_mm=com_height)
