"""The DBSCAN of cluster.py (min_samples 1) against scikit-learn's on random points."""
import numpy as np
import pytest

from cadgrasp.cluster import _dbscan_labels


@pytest.mark.parametrize("seed", range(5))
def test_labels_match_scikit_learn_dbscan(seed):
    from sklearn.cluster import DBSCAN

    rng = np.random.default_rng(seed)
    points = rng.random((300, 3)) * 50
    eps = 2.0 + seed
    assert np.array_equal(_dbscan_labels(points, eps), DBSCAN(eps=eps, min_samples=1).fit(points).labels_)
    line = np.column_stack([np.arange(10.0) * 2, np.zeros(10), np.zeros(10)])  # exactly eps apart: neighbours
    assert np.array_equal(_dbscan_labels(line, 2.0), np.zeros(10, dtype=np.int64))
    assert len(_dbscan_labels(points[:0], eps)) == 0 and _dbscan_labels(points[:1], eps).tolist() == [0]
