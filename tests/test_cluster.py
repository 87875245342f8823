"""Clustering: DBSCAN with min_samples 1 as connected components, checked against a brute-force labelling."""
from __future__ import annotations

import numpy as np
import pytest

from cadgrasp.planning.cluster import dbscan_labels, two_stage_labels


def brute_force_labels(values: np.ndarray, eps: float) -> np.ndarray:
    """Flood fill over the full distance matrix; clusters numbered by their lowest index."""
    near = np.linalg.norm(values[:, None, :] - values[None, :, :], axis=2) <= eps
    labels = np.full(len(values), -1)
    next_label = 0
    for start in range(len(values)):
        if labels[start] >= 0:
            continue
        labels[start] = next_label
        frontier = [start]
        while frontier:
            reached = np.flatnonzero(near[frontier].any(axis=0) & (labels < 0))
            labels[reached] = next_label
            frontier = list(reached)
        next_label += 1
    return labels


def random_clouds(seed: int) -> tuple[np.ndarray, float]:
    """Points in a few blobs plus scattered ones and exact repeats, and an eps that splits some blobs."""
    rng = np.random.default_rng(seed)
    dims = int(rng.integers(1, 4))
    centres = rng.uniform(-50, 50, size=(int(rng.integers(1, 6)), dims))
    blobs = np.vstack([c + rng.normal(scale=rng.uniform(0.5, 4), size=(int(rng.integers(1, 40)), dims))
                       for c in centres])
    scattered = rng.uniform(-60, 60, size=(int(rng.integers(0, 20)), dims))
    values = np.vstack([blobs, scattered])
    values = np.vstack([values, values[rng.integers(0, len(values), size=5)]])  # exact duplicates
    values = values[rng.permutation(len(values))]
    return values, float(rng.uniform(0.3, 6.0))


@pytest.mark.parametrize("seed", range(40))
def test_labels_match_a_brute_force_flood_fill(seed):
    values, eps = random_clouds(seed)
    labels = dbscan_labels(values, eps)
    expected = brute_force_labels(values, eps)
    assert labels.dtype == np.int64
    np.testing.assert_array_equal(labels, expected)


def test_the_random_clouds_both_merge_and_split():
    # The comparison above means something only if the draws have clusters of several points and
    # several clusters at once.
    mixed = 0
    for seed in range(40):
        values, eps = random_clouds(seed)
        sizes = np.bincount(brute_force_labels(values, eps))
        mixed += len(sizes) > 1 and sizes.max() > 1
    assert mixed >= 30


def test_labels_match_scikit_learn_dbscan_when_installed():
    DBSCAN = pytest.importorskip("sklearn.cluster").DBSCAN
    for seed in range(20):
        values, eps = random_clouds(seed)
        np.testing.assert_array_equal(dbscan_labels(values, eps), DBSCAN(eps=eps, min_samples=1).fit(values).labels_)


def test_points_exactly_eps_apart_join_and_just_over_split():
    line = np.array([[0.0], [1.0], [2.0], [3.5]])
    np.testing.assert_array_equal(dbscan_labels(line, 1.0), [0, 0, 0, 1])
    np.testing.assert_array_equal(dbscan_labels(line, 1.5), [0, 0, 0, 0])
    np.testing.assert_array_equal(dbscan_labels(line, 0.999), [0, 1, 2, 3])


def test_chains_link_points_further_apart_than_eps():
    # A chain of points 1 mm apart is one cluster even though its ends are 9 mm apart.
    chain = np.column_stack([np.arange(10.0), np.zeros(10), np.zeros(10)])
    far = chain + [0.0, 5.0, 0.0]
    labels = dbscan_labels(np.vstack([far[::-1], chain]), 1.01)
    np.testing.assert_array_equal(labels, [0] * 10 + [1] * 10)


def test_empty_and_single_inputs():
    assert dbscan_labels(np.zeros((0, 3)), 1.0).shape == (0,)
    np.testing.assert_array_equal(dbscan_labels(np.ones((1, 3)), 1.0), [0])


def test_two_stage_splits_directions_then_positions_numbered_by_first_appearance():
    up, side = [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]
    tilted = [np.sin(np.radians(4)), 0.0, np.cos(np.radians(4))]  # within 10 degrees of up
    directions = np.array([side, up, tilted, up, side])
    positions = np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0], [20, 0, 0], [0.5, 0, 0]], dtype=float)
    labels = two_stage_labels(directions, positions, angle_deg=10.0, eps_mm=1.5)
    np.testing.assert_array_equal(labels, [0, 1, 1, 2, 0])


@pytest.mark.parametrize("seed", range(5))
def test_labels_match_scikit_learn_dbscan_on_uniform_points(seed):
    DBSCAN = pytest.importorskip("sklearn.cluster").DBSCAN
    rng = np.random.default_rng(seed)
    points = rng.random((300, 3)) * 50
    eps = 2.0 + seed
    assert np.array_equal(dbscan_labels(points, eps), DBSCAN(eps=eps, min_samples=1).fit(points).labels_)
    line = np.column_stack([np.arange(10.0) * 2, np.zeros(10), np.zeros(10)])  # exactly eps apart: neighbours
    assert np.array_equal(dbscan_labels(line, 2.0), np.zeros(10, dtype=np.int64))
