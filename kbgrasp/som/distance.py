"""The one place distances are computed, so winner search, metrics and selection agree.

Two metrics: plain Euclidean (eq 1), and the sign-invariant one for unit quaternions,
``min(|q - o|, |q + o|)``, because q and -q are the same rotation (docs/paper-notes.md).
Squared distances use the expansion |x|^2 - 2 x.w + |w|^2 (one matrix product) and are
clipped at 0; rows are processed in blocks so memory stays bounded for any N.
"""

from __future__ import annotations

import numpy as np

# Elements of one (rows x neurons) block; 2^22 float64 = 32 MiB.
BLOCK_ELEMENTS = 1 << 22
# Rows per block of the winner search: a (rows x J) block stays in the CPU cache.
WINNER_ROWS = 4096


def block_rows(n_cols: int) -> int:
    """Rows per block so that a (rows x n_cols) float64 block stays near BLOCK_ELEMENTS."""
    return max(1, BLOCK_ELEMENTS // max(1, n_cols))


def sq_dist(X: np.ndarray, W: np.ndarray, antipodal: bool = False) -> np.ndarray:
    """Squared distances (len(X) x len(W)); sign-invariant when ``antipodal``."""
    G = X @ W.T
    if antipodal:
        np.abs(G, out=G)
    G *= -2.0
    G += np.einsum("ij,ij->i", X, X)[:, None]
    G += np.einsum("ij,ij->i", W, W)[None, :]
    np.maximum(G, 0.0, out=G)
    return G


def winners(X: np.ndarray, W: np.ndarray, antipodal: bool = False) -> np.ndarray:
    """Index of the nearest neuron for each row of X (eq 1); ties go to the lowest index.

    argmin_j |x - w_j|^2 = argmin_j (|w_j|^2 - 2 x.w_j): the |x|^2 term is the same for
    every neuron and is left out; blocks of WINNER_ROWS rows keep the work in cache.
    """
    out = np.empty(X.shape[0], dtype=np.intp)
    norms = np.einsum("ij,ij->i", W, W)
    Wt = W.T if antipodal else -2.0 * W.T
    step = min(WINNER_ROWS, block_rows(W.shape[0]))
    for start in range(0, X.shape[0], step):
        G = X[start:start + step] @ Wt
        if antipodal:
            np.abs(G, out=G)
            G *= -2.0
        G += norms
        out[start:start + step] = np.argmin(G, axis=1)
    return out


def dist_to(X: np.ndarray, W: np.ndarray, labels: np.ndarray, antipodal: bool = False) -> np.ndarray:
    """Exact distance from each row of X to the neuron ``labels[i]`` (no expansion round-off)."""
    V = W[labels]
    if antipodal:
        return np.minimum(np.linalg.norm(X - V, axis=1), np.linalg.norm(X + V, axis=1))
    return np.linalg.norm(X - V, axis=1)


def align_to(X: np.ndarray, W: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Rows of X sign-flipped onto the hemisphere of their neuron (for antipodal means)."""
    s = np.einsum("ij,ij->i", X, W[labels])
    return np.where(s[:, None] < 0, -X, X)


def neuron_sq_dist(W: np.ndarray, antipodal: bool = False) -> np.ndarray:
    """Squared distances between neurons (J x J), exactly 0 on the diagonal."""
    D = sq_dist(W, W, antipodal)
    np.fill_diagonal(D, 0.0)
    return D


def canonical_sign(V: np.ndarray) -> np.ndarray:
    """Rows of V flipped so that their first non-negligible component is positive.

    For quaternions (w, x, y, z) this is the w >= 0 convention of
    :func:`kbgrasp.som.layout.canonical_quat`.
    """
    first = np.argmax(np.abs(V) > 1e-12, axis=1)
    lead = V[np.arange(V.shape[0]), first]
    return np.where(lead[:, None] < 0, -V, V) + 0.0
