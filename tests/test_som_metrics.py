"""Shared metrics: ARI by hand and against scikit-learn, regions captured."""

import numpy as np
import pytest

from kbgrasp.som import adjusted_rand_index, regions_captured


def test_ari_hand_cases():
    assert adjusted_rand_index([0, 0, 1, 1], [5, 5, 7, 7]) == pytest.approx(1.0)
    # Hubert-Arabie example: 4 of the 6 pairs agree
    assert adjusted_rand_index([0, 0, 1, 1], [0, 0, 0, 1]) == pytest.approx(0.0)
    assert adjusted_rand_index([0, 0, 0, 1, 1, 1], [0, 1, 2, 0, 1, 2]) < 0
    with pytest.raises(ValueError, match="differ in length"):
        adjusted_rand_index([0, 1], [0])


def test_ari_matches_scikit_learn():
    from sklearn import metrics  # a main dependency (evaluate's baselines): never skipped
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = rng.integers(0, 5, 200), rng.integers(0, 7, 200)
        assert adjusted_rand_index(a, b) == pytest.approx(metrics.adjusted_rand_score(a, b), abs=1e-12)


def test_regions_captured_counts_boxes_with_a_neuron():
    X = np.array([[0.0, 0.0], [1.0, 1.0], [5.0, 5.0], [6.0, 6.0]])
    labels = np.array([0, 0, 1, 1])
    assert regions_captured(X, labels, np.array([[0.5, 0.5]])) == 1
    assert regions_captured(X, labels, np.array([[0.5, 0.5], [5.5, 5.9]])) == 2
    assert regions_captured(X, labels, np.array([[3.0, 3.0]])) == 0
