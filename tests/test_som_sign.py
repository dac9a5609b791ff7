"""Layer 4 compares the hand quaternion inside psi^G sign-invariantly (q and -q alike)."""

import warnings

import numpy as np
import pytest

from kbgrasp import psi
from kbgrasp.planner.codes import close_siblings, code_table, codes_csv, same_up_to_sign, sign_siblings
from kbgrasp.som import GrowingSOM, LayeredNetwork, init_gaussian_kernel
from kbgrasp.som.distance import dist_to, sq_dist, winners
from kbgrasp.som.study.datasets import knife_like

H = psi.LAYOUT.hand_quat_columns
HG = psi.LAYOUT.hand_quat  # inside G


def _near_w0(seed: int = 0) -> np.ndarray:
    """Knife-like rows whose palm is a 180 deg turn about x plus noise: the w >= 0 rule puts
    similar palms on both sides, ~2 apart in the plain metric."""
    X = knife_like(seed=seed)
    rng = np.random.default_rng(seed)
    q = np.array([0.0, 1.0, 0.0, 0.0]) + rng.normal(0, 0.02, (len(X), 4))
    X[:, H] = psi.canonical_quat(q)
    return X


def _flip(X: np.ndarray, seed: int, cols: slice = H) -> np.ndarray:
    Y = X.copy()
    f = np.random.default_rng(seed).random(len(X)) < 0.5
    assert f.any()
    Y[f, cols] = -Y[f, cols]
    return Y


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_layer4_metric_ignores_the_hand_quaternion_sign(seed):
    rng = np.random.default_rng(seed)
    G = _near_w0(seed)[:40, psi.SLICE_G]
    W = G[rng.choice(40, 5, replace=False)]
    Gf, Wf = _flip(G, seed, HG), _flip(W, seed + 10, HG)
    block = slice(HG.start, HG.stop)
    assert np.allclose(sq_dist(G, W, block), sq_dist(Gf, Wf, block))
    assert np.array_equal(winners(G, W, block), winners(Gf, Wf, block))
    lab = winners(G, W, block)
    assert np.allclose(dist_to(G, W, lab, block), dist_to(Gf, Wf, lab, block))
    plain = sq_dist(G, W)
    assert not np.allclose(plain, sq_dist(Gf, Wf))  # the plain metric does see the sign
    assert np.array_equal(init_gaussian_kernel(G, 5, 1.0, block), init_gaussian_kernel(Gf, 5, 1.0, block))


@pytest.mark.parametrize("seed", [0, 3])
def test_layer4_treats_q_and_minus_q_alike(seed):
    X = _near_w0(seed)
    Y = _flip(X, seed + 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = LayeredNetwork(psi.LAYOUT).fit(X).codebook_
        b = LayeredNetwork(psi.LAYOUT).fit(Y).codebook_
    assert a.n_codes == b.n_codes
    assert np.array_equal(a.code_of_row, b.code_of_row)
    ga, gb = a.grasps.copy(), b.grasps.copy()
    same = np.sign(np.sum(ga[:, HG] * gb[:, HG], axis=1))
    gb[:, HG] *= same[:, None]
    assert np.allclose(ga, gb, atol=1e-9)
    assert np.allclose(np.linalg.norm(ga[:, HG], axis=1), 1.0)  # eq 4's mean renormalised, as layer 3


def test_plain_layer4_splits_one_palm_into_sign_siblings_and_ours_does_not():
    X = _near_w0(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = LayeredNetwork(psi.LAYOUT, grasp_sign_invariant=False).fit(X).codebook_
        ours = LayeredNetwork(psi.LAYOUT).fit(X).codebook_
    assert sign_siblings(plain) > 0
    assert sign_siblings(ours) == 0
    assert ours.n_codes < plain.n_codes


def test_growing_som_partial_metric_needs_a_unit_block():
    X = np.array([[0.0, 2.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="unit quaternion"):
        GrowingSOM(antipodal=slice(1, 5)).fit(X)


def test_code_table_lists_every_code_with_its_members():
    X = knife_like(seed=0)
    cb = LayeredNetwork(psi.LAYOUT).fit(X).codebook_
    t = code_table(cb)
    assert t["code"].size == cb.n_codes and t["members"].sum() == len(X)
    assert set(t["task"]) == {"delivery", "tool-use"}
    assert np.array_equal(t["grasp"], cb.grasps)
    text = codes_csv(t).splitlines()
    assert len(text) == cb.n_codes + 1 and text[0].startswith("code,task,dims_neuron")
    yaws = t["pose_yaw_deg"]
    assert np.all((yaws >= 0) & (yaws < 360))


def test_the_flip_test_tells_ours_from_the_plain_layer_4():
    """What the claims table judges layer 4's sign by (kbgrasp.evaluation.claims.sign_study):
    the build on rows with a seeded half of their hand quaternions negated is the same
    codebook up to the codes' signs for ours, and not for the plain layer 4."""
    from kbgrasp.evaluation.claims import flipped

    X = _near_w0(1)
    Y = flipped(X, 1)
    assert np.array_equal(np.abs(Y), np.abs(X)) and not np.array_equal(Y, X)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fits = {inv: [LayeredNetwork(psi.LAYOUT, grasp_sign_invariant=inv).fit(Z).codebook_ for Z in (X, Y)]
                for inv in (True, False)}
    assert same_up_to_sign(*fits[True])
    assert not same_up_to_sign(*fits[False])
    for a, _ in fits.values():  # a sign-sibling pair is a close sibling pair across w = 0
        close = close_siblings(a)
        assert close["opposite_hemisphere"] == sign_siblings(a)
        assert close["pairs"] == close["same_hemisphere"] + close["opposite_hemisphere"] <= close["sibling_pairs"]
