"""BLSOM (eqs 1-4): the schedule, one epoch by hand, order independence, the quaternion mode."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from kbgrasp.som import BLSOM, quantization_error
from kbgrasp.som.blsom import epoch, sigma_schedule


def test_sigma_schedule_is_eq3():
    assert np.allclose(sigma_schedule(0.1, 3), 0.1 * np.exp(-np.array([0, 1, 2]) / 3))


def test_one_epoch_by_hand():
    X = np.array([[0.0], [1.0], [10.0], [11.0]])
    W = np.array([[0.0], [10.0]])
    sigma = 5.0
    h = np.exp(-100 / (2 * sigma**2))  # neighbourhood between the two neurons, eq 2
    expected0 = (1 * (0 + 1) + h * (10 + 11)) / (2 + 2 * h)  # eq 4
    expected1 = (h * (0 + 1) + 1 * (10 + 11)) / (2 * h + 2)
    assert np.allclose(epoch(X, W, sigma), [[expected0], [expected1]])


def test_shapes_labels_and_qe():
    rng = np.random.default_rng(0)
    X = rng.random((100, 5))
    som = BLSOM(n_iter=3, sigma_h0=0.2).fit(X, init=X[:7])
    assert som.weights_.shape == (7, 5) and som.labels_.shape == (100,)
    assert np.array_equal(som.predict(X), som.labels_)
    d = np.linalg.norm(X - som.weights_[som.labels_], axis=1)
    assert np.all(d <= np.linalg.norm(X[:, None] - som.weights_[None], axis=2).min(axis=1) + 1e-12)
    assert som.quantization_error_ == pytest.approx(d.mean())


def test_quantization_error_hand_value():
    X = np.array([[0.0, 0.0], [3.0, 4.0], [10.0, 0.0]])
    W = np.array([[0.0, 0.0], [10.0, 1.0]])
    assert quantization_error(X, W) == pytest.approx((0 + 5 + 1) / 3)  # unsquared mean


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(3, 40), st.integers(1, 3)), elements=st.floats(-5, 5)),
       st.randoms(use_true_random=False))
def test_result_does_not_depend_on_data_order(X, rnd):
    W0 = X[:3].copy()
    perm = list(range(len(X)))
    rnd.shuffle(perm)
    a = BLSOM(2, 1.0).fit(X, init=W0).weights_
    b = BLSOM(2, 1.0).fit(X[perm], init=W0).weights_
    assert np.allclose(a, b, rtol=1e-9, atol=1e-9)


def test_fit_restarts_and_is_reproducible():
    X = np.random.default_rng(4).random((50, 3))
    som = BLSOM(2, 0.5)
    a = som.fit(X, init=X[:4]).weights_.copy()
    assert np.array_equal(som.fit(X, init=X[:4]).weights_, a)


def test_antipodal_mode_treats_q_and_minus_q_alike():
    rng = np.random.default_rng(2)
    q = rng.normal(size=(40, 4)) * 0.05 + [1, 0, 0, 0]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    flipped = np.where(rng.random(40)[:, None] < 0.5, -q, q)
    a = BLSOM(2, 0.1, antipodal=True).fit(q, init=q[:2])
    b = BLSOM(2, 0.1, antipodal=True).fit(flipped, init=flipped[:2])
    assert np.allclose(a.weights_, b.weights_)
    assert np.allclose(np.linalg.norm(a.weights_, axis=1), 1) and np.all(a.weights_[:, 0] >= 0)
    one = BLSOM(2, 0.1, antipodal=True).fit(flipped, init=flipped[:1]).weights_[0]
    assert np.linalg.norm(one - [1, 0, 0, 0]) < 0.05
    plain = BLSOM(2, 0.1).fit(flipped, init=flipped[:1]).weights_[0]  # the plain mean of q, -q collapses
    assert np.linalg.norm(plain) < 0.9


@pytest.mark.parametrize(
    "kwargs, X, init, words",
    [
        ({}, [[0.0, 1.0]], None, "needs init"),
        ({}, [[0.0, 1.0]], [[0.0, 1.0, 2.0]], "init has 3 columns, expected 2"),
        ({"n_iter": 0}, [[0.0, 1.0]], [[0.0, 1.0]], "n_iter must be >= 1"),
        ({"sigma_h0": 0.0}, [[0.0, 1.0]], [[0.0, 1.0]], "sigma_h0 must be"),
        ({}, [[0.0, float("nan")]], [[0.0, 1.0]], "NaN or inf"),
        ({"antipodal": True}, [[0.0, 2.0]], [[0.0, 1.0]], "unit rows"),
    ],
)
def test_bad_input(kwargs, X, init, words):
    with pytest.raises(ValueError, match=words):
        BLSOM(**kwargs).fit(X, init=init)


def test_predict_checks_width_and_fit():
    with pytest.raises(ValueError, match="not fitted"):
        BLSOM().predict([[0.0]])
    som = BLSOM().fit([[0.0, 0.0], [1.0, 1.0]], init=[[0.0, 0.0]])
    with pytest.raises(ValueError, match="expected 2"):
        som.predict([[0.0]])
