"""Where a tool coming down an axis lands on the part, and the surface's normal there.

The mesh's own triangle normals are facets of a curved face (up to half the tessellation's angular
deflection off the true normal); a normal interpolated over the triangle from vertex normals made
of that B-rep face's triangles only follows the face smoothly and keeps sharp edges sharp.
"""
from __future__ import annotations

import numpy as np

from cadgrasp.geometry.raycast import RayCaster


def land(caster: RayCaster, points: np.ndarray, axes: np.ndarray, reach_mm: float):
    """Where a tool at ``points`` (n, 3) mm moving along ``-axes`` (n, 3, unit) first meets the part,
    starting ``reach_mm`` back along the axis and looking as far past the point: (contacts (n, 3) mm,
    the triangle hit (n,), -1 where it meets nothing)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    axes = np.asarray(axes, dtype=float).reshape(-1, 3)
    distance, triangle = caster.first_hit(points + reach_mm * axes, -axes, max_distance=2.0 * reach_mm)
    hit = triangle >= 0
    contacts = points.copy()
    contacts[hit] += (reach_mm - distance[hit])[:, None] * axes[hit]
    return contacts, triangle


def face_vertex_normals(mesh, triangle_face: np.ndarray) -> np.ndarray:
    """(T, 3, 3) unit normal at each corner of each triangle, averaged (by area) over the triangles
    of the same B-rep face that share that vertex."""
    faces = np.asarray(mesh.faces)
    weighted = np.asarray(mesh.face_normals) * np.asarray(mesh.area_faces)[:, None]       # (T, 3)
    corner_keys = faces.astype(np.int64) * (int(triangle_face.max()) + 1 if len(faces) else 1) \
        + np.asarray(triangle_face, dtype=np.int64)[:, None]                                # (T, 3)
    keys, inverse = np.unique(corner_keys.ravel(), return_inverse=True)
    sums = np.zeros((len(keys), 3))
    np.add.at(sums, inverse, np.repeat(weighted, 3, axis=0))
    norms = np.linalg.norm(sums, axis=1, keepdims=True)
    sums = np.where(norms > 0, sums / np.where(norms > 0, norms, 1.0), 0.0)
    return sums[inverse].reshape(len(faces), 3, 3)


def smooth_normals(mesh, corner_normals: np.ndarray, triangles: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n, 3) unit surface normals at ``points`` (n, 3) mm on ``triangles`` (n,): the corner normals
    (``face_vertex_normals``) interpolated barycentrically; the facet's normal where that fails."""
    corners = np.asarray(mesh.triangles)[triangles]                                        # (n, 3, 3)
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    v0, v1, v2 = b - a, c - a, np.asarray(points, dtype=float) - a
    d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
    d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
    denominator = d00 * d11 - d01 * d01
    safe = np.where(np.abs(denominator) > 1e-18, denominator, 1.0)
    w1 = np.clip((d11 * d20 - d01 * d21) / safe, 0.0, 1.0)
    w2 = np.clip((d00 * d21 - d01 * d20) / safe, 0.0, 1.0)
    w0 = np.clip(1.0 - w1 - w2, 0.0, 1.0)
    normal = np.einsum("nk,nki->ni", np.column_stack([w0, w1, w2]), corner_normals[triangles])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    facet = np.asarray(mesh.face_normals)[triangles]
    return np.where(length > 1e-9, normal / np.where(length > 1e-9, length, 1.0), facet)
