"""Stage 4, cluster: keep one grasp per group of near-identical grasps.

Two-stage DBSCAN as in the thesis: first the approach directions by angle, then, inside each
direction cluster, the positions. ``min_samples`` is 1, so a lone valid grasp is its own cluster
and is never dropped as noise. The best grasp of each cluster (highest score, then lowest torque,
then lowest index) represents it.
"""
from __future__ import annotations

import numpy as np

from cadgrasp.core.grasps import GraspSet


def dbscan_labels(values: np.ndarray, eps: float) -> np.ndarray:
    """DBSCAN labels with ``min_samples`` 1 of ``values`` (n, d), Euclidean distance ``eps``.

    With ``min_samples`` 1 every point is a core point, so a cluster is a connected component of
    the graph joining points at most ``eps`` apart. Labels are numbered in order of first
    appearance, as DBSCAN numbers them. Equal points are merged first: they cost one tree node.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    values = np.asarray(values, dtype=float)
    if len(values) <= 1:
        return np.zeros(len(values), dtype=np.int64)
    unique, inverse = np.unique(values, axis=0, return_inverse=True)
    pairs = cKDTree(unique).query_pairs(eps, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(unique), len(unique)))
    _, component = connected_components(graph, directed=False)
    return _by_first_appearance(component[inverse.ravel()])


def _by_first_appearance(labels: np.ndarray) -> np.ndarray:
    """The same partition, labels renumbered 0, 1, ... in order of each label's first index."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    return np.argsort(np.argsort(first))[inverse.ravel()].astype(np.int64)


def two_stage_labels(directions: np.ndarray, positions: np.ndarray, angle_deg: float, eps_mm: float):
    """Cluster label of each grasp; labels are numbered in order of first appearance."""
    if len(directions) == 0:
        return np.zeros(0, dtype=np.int64)
    # Euclidean distance between unit vectors is 2 sin(angle / 2); identical directions are merged
    # first so that a large plane's thousand equal normals cost one point.
    chord = 2.0 * np.sin(np.radians(angle_deg) / 2.0)
    unique, inverse = np.unique(np.round(directions, 9), axis=0, return_inverse=True)
    direction_label = dbscan_labels(unique, chord)[inverse.ravel()]
    labels = np.empty(len(directions), dtype=np.int64)
    next_label = 0
    for d in np.unique(direction_label):
        members = np.flatnonzero(direction_label == d)
        sub = dbscan_labels(positions[members], eps_mm)
        labels[members] = sub + next_label
        next_label += sub.max() + 1
    return _by_first_appearance(labels)


def best_per_cluster(grasps: GraspSet, labels: np.ndarray) -> np.ndarray:
    """Index of the best grasp of each cluster."""
    if len(grasps) == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.lexsort((np.arange(len(grasps)), grasps.torque_nm, -grasps.score))
    _, first = np.unique(labels[order], return_index=True)
    return np.sort(order[first])


def cluster_dbscan(grasps: GraspSet, angle_deg: float, eps_mm: float) -> GraspSet:
    return grasps.take(dbscan_representatives(grasps, angle_deg, eps_mm))


def dbscan_representatives(grasps: GraspSet, angle_deg: float, eps_mm: float) -> np.ndarray:
    """Index of the best grasp of each two-stage DBSCAN cluster."""
    labels = two_stage_labels(grasps.approach, grasps.positions, angle_deg, eps_mm)
    return best_per_cluster(grasps, labels)


def thin_by_distance(grasps: GraspSet, min_distance_mm: float) -> GraspSet:
    """The thesis's f5: walk grasps best first and keep one only if no kept grasp is within
    ``min_distance_mm`` of it (same approach direction within 10 degrees)."""
    if len(grasps) == 0:
        return grasps
    from scipy.spatial import cKDTree

    order = np.lexsort((np.arange(len(grasps)), grasps.torque_nm, -grasps.score))
    tree = cKDTree(grasps.positions)
    taken = np.zeros(len(grasps), dtype=bool)
    blocked = np.zeros(len(grasps), dtype=bool)
    cos_limit = np.cos(np.radians(10.0))
    for i in order:
        if blocked[i]:
            continue
        taken[i] = True
        near = np.asarray(tree.query_ball_point(grasps.positions[i], min_distance_mm), dtype=np.int64)
        same_way = grasps.approach[near] @ grasps.approach[i] >= cos_limit
        blocked[near[same_way]] = True
    return grasps.take(np.flatnonzero(taken))
