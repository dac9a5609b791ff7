"""Batch-learning SOM (Section III, eqs 1-4) with the paper's input-space neighbourhood.

Unlike grid SOMs (MiniSom, somoclu), the neighbourhood h of eq 2 is a Gaussian of the
distance between the neurons' own locations in input space. One epoch costs one winner
search, O(N J d), plus O(J^2 d) for h; the batch update (eq 4) is computed from per-neuron
sums, sum_i h[alpha_i, j] psi_i = sum_k h[k, j] S_k, so no N x J weight matrix is formed.
"""

from __future__ import annotations

import numpy as np

from kbgrasp.som import checks
from kbgrasp.som.distance import align_to, canonical_sign, neuron_sq_dist, winners
from kbgrasp.som.metrics import quantization_error


def sigma_schedule(sigma_h0: float, n_iter: int) -> np.ndarray:
    """sigma_h(n) = sigma_h(0) exp(-(n - 1) / n_max), n = 1..n_max (eq 3)."""
    n = np.arange(1, n_iter + 1, dtype=float)
    return sigma_h0 * np.exp(-(n - 1.0) / n_iter)


def member_sums(X: np.ndarray, labels: np.ndarray, n_neurons: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-neuron sum of member rows (J x d) and member count (J,)."""
    S = np.empty((n_neurons, X.shape[1]))
    for c in range(X.shape[1]):  # a loop over features, not data points
        S[:, c] = np.bincount(labels, weights=X[:, c], minlength=n_neurons)
    return S, np.bincount(labels, minlength=n_neurons).astype(float)


def epoch(X: np.ndarray, W: np.ndarray, sigma: float, antipodal: bool = False) -> np.ndarray:
    """One batch update (eqs 1, 2, 4) of the neurons W at neighbourhood width ``sigma``.

    A neuron whose eq-4 denominator underflows to 0 (no data near it) keeps its location.
    With ``antipodal`` (unit quaternions, q ~ -q) members are sign-aligned to their winner,
    each neighbour's sum is aligned to the updated neuron, and the result is renormalised
    to unit length with the canonical sign.
    """
    labels = winners(X, W, antipodal)
    Xa = align_to(X, W, labels) if antipodal else X
    S, c = member_sums(Xa, labels, W.shape[0])
    H = np.exp(-neuron_sq_dist(W, antipodal) / (2.0 * sigma * sigma))
    if antipodal:
        H = H * np.where(W @ W.T < 0, -1.0, 1.0)
    num = H @ S
    den = np.abs(H) @ c
    ok = den > 0
    W_new = W.copy()
    W_new[ok] = num[ok] / den[ok, None]
    if antipodal:
        norm = np.linalg.norm(W_new, axis=1)
        good = ok & (norm > 1e-12)
        W_new[good] = canonical_sign(W_new[good] / norm[good, None])
        W_new[~good] = W[~good]
    return W_new


def refine(X: np.ndarray, W: np.ndarray, n_iter: int, sigma_h0: float, antipodal: bool = False) -> np.ndarray:
    """``n_iter`` BLSOM epochs from the neurons W on the eq-3 schedule (no validation)."""
    for sigma in sigma_schedule(sigma_h0, n_iter):
        W = epoch(X, W, float(sigma), antipodal)
    return W


def check_unit_rows(X: np.ndarray, name: str) -> None:
    """Antipodal mode needs unit vectors (quaternions)."""
    bad = np.abs(np.linalg.norm(X, axis=1) - 1.0) > 1e-6
    if np.any(bad):
        raise ValueError(f"{name}: antipodal mode needs unit rows (quaternions); {int(bad.sum())} row(s) are not")


class BLSOM:
    """Batch-learning SOM (eqs 1-4).

    Parameters
    ----------
    n_iter : int
        n_max of eq 3, the number of batch epochs.
    sigma_h0 : float
        sigma_h(0) of eq 3, the initial neighbourhood width, in the units of X.
    antipodal : bool
        Rows are unit quaternions and q ~ -q (layer 3 of the network).

    Attributes
    ----------
    weights_ : (J, d) neuron locations after training.
    labels_ : (N,) winner of each training row (eq 1).
    quantization_error_ : mean over rows of the unsquared distance to the winner.
    n_iter_, n_features_in_.
    """

    def __init__(self, n_iter: int = 2, sigma_h0: float = 0.1, antipodal: bool = False) -> None:
        self.n_iter = n_iter
        self.sigma_h0 = sigma_h0
        self.antipodal = antipodal

    def fit(self, X: object, init: object = None) -> "BLSOM":
        """Train from the initial neurons ``init`` (J x d), e.g. rows chosen by an init method."""
        X = checks.as_data(X)
        if init is None:
            raise ValueError("BLSOM.fit needs init: the initial neuron locations (J x d)")
        W0 = checks.as_data(init, "init", width=X.shape[1])
        n_iter = checks.positive_int("n_iter", self.n_iter)
        sigma_h0 = checks.positive("sigma_h0", self.sigma_h0)
        if self.antipodal:
            check_unit_rows(X, "X")
            check_unit_rows(W0, "init")
            W0 = canonical_sign(W0)
        W = refine(X, W0.copy(), n_iter, sigma_h0, bool(self.antipodal))
        self.weights_ = W
        self.labels_ = winners(X, W, bool(self.antipodal))
        self.quantization_error_ = quantization_error(X, W, bool(self.antipodal))
        self.n_iter_ = n_iter
        self.n_features_in_ = X.shape[1]
        return self

    def predict(self, X: object) -> np.ndarray:
        """Winner (eq 1) of each row of X."""
        if not hasattr(self, "weights_"):
            raise ValueError("this BLSOM is not fitted yet; call fit first")
        X = checks.as_data(X, width=self.n_features_in_)
        return winners(X, self.weights_, bool(self.antipodal))
