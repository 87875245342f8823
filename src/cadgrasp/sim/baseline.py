"""Grasps to compare against: the thesis's random baseline and pose noise on our own grasps.

Random baseline (thesis Algorithm 11): pick mesh triangles uniformly (by index, not by area, as the
thesis does), one uniform point in each, approach = the triangle's outward normal tilted by up to
+-5 deg about a random tangent axis. The same triangles serve every tool of a part.
For a parallel gripper the thesis has no baseline; ours closes along the triangle's normal through
the part (jaw = the material's thickness there) and approaches from a random direction across it.
"""
from __future__ import annotations

import math

import numpy as np

from cadgrasp.core.frames import orthogonal_unit, tangent_frames


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def tilt(axes: np.ndarray, max_deg: float, rng: np.random.Generator) -> np.ndarray:
    """Each unit axis tilted by a uniform angle in [-max_deg, +max_deg] about a random tangent axis."""
    axes = _unit(np.asarray(axes, float).reshape(-1, 3))
    x, y = tangent_frames(axes)
    phi = rng.uniform(0, 2 * math.pi, len(axes))
    about = np.cos(phi)[:, None] * x + np.sin(phi)[:, None] * y
    angle = np.radians(rng.uniform(-max_deg, max_deg, len(axes)))[:, None]
    # Rodrigues' rotation of ``axes`` about ``about``, which is perpendicular to them.
    return _unit(np.cos(angle) * axes + np.sin(angle) * np.cross(about, axes))


def random_surface_points(mesh, n: int, rng: np.random.Generator):
    """Triangles chosen uniformly (without repeats while there are enough), a uniform point in each:
    (points (n, 3) mm, outward normals (n, 3), triangle ids (n,))."""
    count = len(mesh.faces)
    ids = rng.choice(count, size=n, replace=n > count)
    corners = mesh.triangles[ids]
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    points = (1 - s)[:, None] * corners[:, 0] + (s * (1 - r2))[:, None] * corners[:, 1] + \
        (s * r2)[:, None] * corners[:, 2]
    return points, mesh.face_normals[ids], ids


def random_vacuum_grasps(points: np.ndarray, normals: np.ndarray, rng: np.random.Generator,
                         jitter_deg: float = 5.0):
    """(points, approach axes, tool x axes) for vacuum tools: the thesis's baseline."""
    axes = tilt(normals, jitter_deg, rng)
    x, _ = tangent_frames(axes)
    return points, axes, x


def random_gripper_grasps(caster, points: np.ndarray, normals: np.ndarray, rng: np.random.Generator,
                          jitter_deg: float = 5.0):
    """(midpoints, approach axes, closing axes, jaw widths mm) for a parallel gripper; rows whose
    inward ray leaves the part nowhere get NaN and count as failed trials."""
    closing = tilt(normals, jitter_deg, rng)
    distance, _ = caster.first_hit(points - 1e-3 * closing, -closing)
    jaw = distance + 1e-3
    mid = points - closing * (jaw / 2)[:, None]
    x, y = tangent_frames(closing)
    phi = rng.uniform(0, 2 * math.pi, len(points))
    approach = _unit(np.cos(phi)[:, None] * x + np.sin(phi)[:, None] * y)
    return mid, approach, closing, jaw


def jitter_poses(points: np.ndarray, axes: np.ndarray, x_axes: np.ndarray, rng: np.random.Generator,
                 noise_mm: float, noise_deg: float):
    """Our grasps displaced by a uniform offset within ``noise_mm`` across the axis and the axis tilted
    by up to ``noise_deg``: what a robot's calibration and a part's placement error do to them."""
    axes = _unit(np.asarray(axes, float).reshape(-1, 3))
    x, y = tangent_frames(axes)
    phi = rng.uniform(0, 2 * math.pi, len(axes))
    radius = noise_mm * np.sqrt(rng.random(len(axes)))
    offset = (radius * np.cos(phi))[:, None] * x + (radius * np.sin(phi))[:, None] * y
    tilted = tilt(axes, noise_deg, rng)
    return points + offset, tilted, orthogonal_unit(np.asarray(x_axes, float), tilted)
