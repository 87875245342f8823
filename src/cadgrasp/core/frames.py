"""Rotations between tool frames and the part frame. Quaternions are (x, y, z, w)."""
from __future__ import annotations

import numpy as np


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic unit x and y axes perpendicular to each unit normal: the minimal rotation that
    takes +Z onto the normal carries +X and +Y onto them (so a +Z normal gives the identity)."""
    n = np.asarray(normals, dtype=float).reshape(-1, 3)
    x_axes = np.empty_like(n)
    z = n[:, 2]
    regular = z > -1.0 + 1e-9
    # Rodrigues' rotation of +X about (+Z x n), written out so that n = +Z gives exactly +X.
    k = 1.0 / (1.0 + z[regular])
    nx, ny = n[regular, 0], n[regular, 1]
    x_axes[regular] = np.column_stack([1.0 - k * nx * nx, -k * nx * ny, -nx])
    x_axes[~regular] = (1.0, 0.0, 0.0)  # n = -Z: half turn about +X, as in the thesis's export
    y_axes = np.cross(n, x_axes)
    return x_axes, y_axes


def matrices_from_axes(x_axes: np.ndarray, z_axes: np.ndarray) -> np.ndarray:
    """Rotation matrices (K, 3, 3) whose columns are the tool's x, y, z axes in the part frame."""
    z = z_axes / np.linalg.norm(z_axes, axis=1, keepdims=True)
    x = orthogonal_unit(x_axes, z)
    return np.stack([x, np.cross(z, x), z], axis=2)


def orthogonal_unit(x_axes: np.ndarray, z_axes: np.ndarray) -> np.ndarray:
    """(K, 3) unit vectors: each x axis with its component along the unit z axis removed."""
    x = x_axes - np.einsum("ij,ij->i", x_axes, z_axes)[:, None] * z_axes
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def quaternions_from_matrices(matrices: np.ndarray) -> np.ndarray:
    """(K, 4) unit quaternions (x, y, z, w) with w >= 0, for (K, 3, 3) rotation matrices."""
    m = np.asarray(matrices, dtype=float).reshape(-1, 3, 3)
    trace = np.trace(m, axis1=1, axis2=2)
    q = np.empty((len(m), 4))
    candidates = np.stack([trace, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    best = np.argmax(candidates, axis=1)
    for case in range(4):
        sel = best == case
        if not sel.any():
            continue
        r = m[sel]
        if case == 0:
            s = np.sqrt(1.0 + trace[sel]) * 2
            q[sel] = np.column_stack([(r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
                                      (r[:, 1, 0] - r[:, 0, 1]) / s, 0.25 * s])
        else:
            i = case - 1
            j, k = (i + 1) % 3, (i + 2) % 3
            s = np.sqrt(1.0 + r[:, i, i] - r[:, j, j] - r[:, k, k]) * 2
            qi = 0.25 * s
            qj = (r[:, j, i] + r[:, i, j]) / s
            qk = (r[:, k, i] + r[:, i, k]) / s
            w = (r[:, k, j] - r[:, j, k]) / s
            block = np.empty((sel.sum(), 4))
            block[:, i], block[:, j], block[:, k], block[:, 3] = qi, qj, qk, w
            q[sel] = block
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1
    return q


def rotate_about(axes_x: np.ndarray, normals: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    """Rotate tangent x axes about their normals by ``angles_rad`` (right-handed)."""
    y = np.cross(normals, axes_x)
    c, s = np.cos(angles_rad)[:, None], np.sin(angles_rad)[:, None]
    return c * axes_x + s * y


def matrices_from_quaternions(quaternions: np.ndarray) -> np.ndarray:
    """(K, 3, 3) rotation matrices for (K, 4) quaternions (x, y, z, w), normalised first (files round
    their numbers)."""
    q = np.asarray(quaternions, dtype=float).reshape(-1, 4)
    x, y, z, w = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=-1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=-1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=-1),
    ], axis=1)
