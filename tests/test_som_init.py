"""Gaussian-kernel (eqs 6-9, Table I) and Kaufman (PAM BUILD) initializations."""

import kmedoids
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from kbgrasp.som import init_gaussian_kernel, init_kaufman


def naive_gaussian_init(X, n, sigma):
    """Table I row by row, with the full N x N kernel (small N only)."""
    D = ((X[:, None, :] - X[None, :, :]) ** 2).sum(-1)
    K = np.exp(-D / (2 * sigma**2))
    N = len(X)
    selected = []
    for J in range(n):
        free = [i for i in range(N) if i not in selected]
        if J == 0:
            score = {i: (K[i].sum() - 1) / (N - 1) for i in free}
        else:
            score = {}
            for i in free:
                num = K[i, selected].mean()
                others = [r for r in free if r != i]
                den = K[i, others].mean() if others else 1.0
                score[i] = num / den
        selected.append(min(free, key=lambda i: (score[i], i)))
    return np.array(selected)


data = arrays(np.float64, st.tuples(st.integers(2, 40), st.integers(1, 4)),
              elements=st.floats(-3, 3, allow_nan=False, allow_infinity=False))


@settings(max_examples=60, deadline=None)
@given(data, st.data())
def test_gaussian_init_picks_distinct_rows_first_least_dense(X, draw):
    n = draw.draw(st.integers(1, len(X)))
    sigma = draw.draw(st.sampled_from([0.3, 1.0, 3.0]))
    picks = init_gaussian_kernel(X, n, sigma)
    assert picks.shape == (n,) and len(set(picks.tolist())) == n
    K = np.exp(-((X[:, None] - X[None]) ** 2).sum(-1) / (2 * sigma**2))
    density = K.sum(axis=1) - 1
    assert density[picks[0]] <= density.min() + 1e-9


def test_gaussian_init_matches_row_by_row_reference():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(60, 3))
    for sigma in (0.5, 1.0, 2.0):
        assert np.array_equal(init_gaussian_kernel(X, 12, sigma), naive_gaussian_init(X, 12, sigma))


def test_gaussian_init_duplicates_taken_in_row_order():
    # Three copies of each of 4 values: merged internally, yet the result equals the row version.
    rng = np.random.default_rng(1)
    X = np.repeat(rng.normal(size=(4, 2)) * 3, 3, axis=0)[rng.permutation(12)]
    got = init_gaussian_kernel(X, 12, 1.0)
    assert sorted(got.tolist()) == list(range(12))
    for value in np.unique(X, axis=0):
        copies = [i for i in got if np.array_equal(X[i], value)]
        assert copies == sorted(copies)
    assert np.array_equal(got[:4], naive_gaussian_init(X, 4, 1.0))


def test_gaussian_init_takes_a_sparse_group_and_the_blob():
    # A dense blob and a sparse group of 3 far points: the sparse group (least dense) comes
    # first, then the blob, which is most dissimilar to it and most similar to the rest.
    rng = np.random.default_rng(0)
    X = np.vstack([rng.normal(0, 0.1, (50, 2)), [5.0, 5.0] + rng.normal(0, 0.3, (3, 2))])
    picks = init_gaussian_kernel(X, 2, 0.5)
    assert picks[0] >= 50 and picks[1] < 50


def test_kaufman_matches_kmedoids_pam_build():
    rng = np.random.default_rng(0)
    for n_rows, dim, k in ((432, 24, 36), (150, 2, 11), (80, 5, 7)):
        X = rng.random((n_rows, dim))
        D = np.sqrt(((X[:, None] - X[None]) ** 2).sum(-1))
        oracle = kmedoids.pam_build(D, k).medoids.astype(int)
        assert init_kaufman(X, k).tolist() == oracle.tolist()


@pytest.mark.parametrize("fn", [lambda X, n: init_gaussian_kernel(X, n, 1.0), init_kaufman])
@pytest.mark.parametrize(
    "X, n, words",
    [
        (np.array([[0.0, np.nan], [1.0, 1.0]]), 1, "NaN or inf"),
        (np.array([[0.0, np.inf], [1.0, 1.0]]), 1, "NaN or inf"),
        (np.zeros((3, 2)), 4, "more than the 3 rows"),
        (np.zeros((3, 2)), 0, "n_neurons must be >= 1"),
        (np.zeros(3), 1, "must be 2-D"),
    ],
)
def test_bad_input_names_the_problem(fn, X, n, words):
    with pytest.raises(ValueError, match=words):
        fn(X, n)


@pytest.mark.parametrize("sigma", [0.0, -1.0, float("nan")])
def test_bad_sigma_k(sigma):
    with pytest.raises(ValueError, match="sigma_k"):
        init_gaussian_kernel(np.zeros((3, 2)), 2, sigma)
