"""Auto-growing dynamics (Table II), the 2^K rule (eq 10) and the density-based baseline."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kbgrasp.som import DensityGrowing, GrowingSOM, GrowthCapWarning, initial_count
from kbgrasp.som.study.datasets import study_2d
from kbgrasp.som.density import cfs
from kbgrasp.som.growing import assess
from kbgrasp.som.metrics import regions_captured


def blobs(seed, n_blobs=5, spread=0.03):
    rng = np.random.default_rng(seed)
    centres = rng.random((n_blobs, 2)) * 4
    return np.vstack([c + rng.normal(0, spread, (20, 2)) for c in centres])


@pytest.mark.parametrize("n, expected", [(1, 1), (2, 1), (3, 2), (8, 3), (9, 4), (216, 8), (432, 9)])
def test_two_to_the_k_rule_base_2(n, expected):
    assert initial_count(n) == expected


def test_two_to_the_k_rule_other_bases():
    assert initial_count(216, np.e) == 6 and initial_count(216, 10) == 3


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.1, 2.0))
def test_growth_ends_with_both_conditions_or_warns(seed, delta_max):
    X = blobs(seed)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GrowthCapWarning)
        g = GrowingSOM(delta_max, delta_max / 2, 3, 0.1, 0.5, max_steps=60).fit(X)
    a = assess(X, g.weights_, delta_max, delta_max / 2, False)
    if g.converged_:
        assert a.ok.all() and not caught
        assert np.all(np.linalg.norm(X - g.weights_[g.labels_], axis=1) < delta_max)
    else:
        assert any(issubclass(w.category, GrowthCapWarning) for w in caught)


def test_separated_blobs_grow_to_one_neuron_each():
    X = blobs(7, n_blobs=6)
    g = GrowingSOM(0.3, 0.15, 3, 0.1, 0.5, n_init=1).fit(X)
    assert g.converged_ and g.weights_.shape[0] == 6 and g.n_inserted_ >= 5


def test_cap_warns_instead_of_looping():
    X = blobs(1, n_blobs=8)
    with pytest.warns(GrowthCapWarning, match="after 1 steps"):
        g = GrowingSOM(0.01, 0.005, 2, 0.1, 0.5, n_init=1, max_steps=1).fit(X)
    assert not g.converged_ and g.n_steps_ == 1


def test_same_seed_same_result_bit_for_bit():
    X, _ = study_2d(3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GrowthCapWarning)
        a = GrowingSOM().fit(X)
        b = GrowingSOM().fit(X)
        c = DensityGrowing(random_state=5).fit(X)
        d = DensityGrowing(random_state=5).fit(X)
    assert a.weights_.tobytes() == b.weights_.tobytes()
    assert c.weights_.tobytes() == d.weights_.tobytes()
    assert np.array_equal(X[c.medoid_indices_], c.weights_)


def test_warm_start_from_given_neurons():
    X = blobs(2, n_blobs=3)
    g = GrowingSOM(0.3, 0.15, 2, 0.1, 0.5).fit(X, init=X[[0]])
    assert g.converged_ and g.weights_.shape[0] == 3


def test_last_neuron_failing_condition_2_is_split_not_removed():
    # Two tight pairs 1.2 apart: one neuron between them holds condition 1 (0.6 < 1) but not
    # condition 2 (0.6 > 0.5); removing the only neuron would leave nothing, so its furthest
    # member is inserted instead. In the same pass (no refinement yet) the old neuron, no
    # longer the last, still fails condition 2 and is removed; its pair then breaks condition
    # 1 at the new neuron and gets its own: one neuron per pair after a single pass.
    X = np.array([[-0.6, 0.0], [-0.6, 0.01], [0.6, 0.0], [0.6, 0.01]])
    g = GrowingSOM(1.0, 0.5, 2, 0.01, 0.5, n_init=1).fit(X)
    assert g.converged_ and g.weights_.shape[0] == 2 and g.n_passes_ == 1
    assert (g.n_inserted_, g.n_removed_) == (2, 1)
    assert sorted(np.round(g.weights_[:, 0], 6)) == [-0.6, 0.6]


def test_removal_is_followed_by_insertions_before_the_refinement():
    # Tight clusters A, B, C at x = 0, 1, 2.2; the neurons start at 1.6 and 0, so after the
    # first refinement neuron 0 sits between B and C: condition 1 holds (0.6 < 0.7), condition
    # 2 fails (0.6 > 0.3), and it is removed. Its members go (eq 1) to the neuron at A, which
    # the same pass visits next: condition 1 fails, C's furthest point is inserted, then B's;
    # one refinement follows (Section IV-D: "once the process of insertion and removal is
    # completed"). A refinement right after the removal would first drag that neuron to B.
    rng = np.random.default_rng(0)
    X = np.concatenate([c + rng.uniform(-0.01, 0.01, 10) for c in (0.0, 1.0, 2.2)])[:, None]
    g = GrowingSOM(0.7, 0.3, 2, 0.1, 0.5).fit(X, init=[[1.6], [0.0]])
    assert g.converged_ and g.n_passes_ == 1 and (g.n_removed_, g.n_inserted_) == (1, 2)
    assert np.allclose(np.sort(g.weights_[:, 0]), [0.0, 1.0, 2.2], atol=0.02)


@pytest.mark.parametrize("seed", range(10))
def test_study_growth_ends_at_one_neuron_per_region(seed):
    # Section VI-A: delta_max 0.2, delta_min 0.1, n = 3, sigma_h(0) = 0.1 -> 11 neurons covering
    # the 7 dense regions and the 4 corners (docs/paper-notes.md, "Table II").
    X, labels = study_2d(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("error", GrowthCapWarning)
        g = GrowingSOM().fit(X)
    assert g.converged_ and g.weights_.shape[0] == 11
    assert regions_captured(X, labels, g.weights_) == 11


@pytest.mark.parametrize("kwargs, words", [
    ({"delta_max": 0}, "delta_max"), ({"delta_min": -1}, "delta_min"),
    ({"sigma_k": 0}, "sigma_k"), ({"n_init": 500}, "more than"), ({"max_steps": 0}, "max_steps"),
])
def test_bad_parameters(kwargs, words):
    with pytest.raises(ValueError, match=words):
        GrowingSOM(**kwargs).fit(np.zeros((5, 2)))


def test_cfs_finds_two_separated_groups():
    rng = np.random.default_rng(0)
    X = np.vstack([rng.normal(0, 0.05, (30, 2)), rng.normal(3, 0.05, (30, 2))])
    labels = cfs(X, separation=1.0)
    assert set(labels[:30]) == {labels[0]} and set(labels[30:]) == {labels[30]} and labels[0] != labels[30]


def test_density_growing_meets_condition_1():
    X = blobs(4, n_blobs=6)
    d = DensityGrowing(0.3, 0.15).fit(X)
    assert d.converged_
    assert np.all(np.linalg.norm(X - d.weights_[d.labels_], axis=1) < 0.3)
    with pytest.raises(ValueError, match="delta_max"):
        DensityGrowing(delta_max=float("inf")).fit(X)
