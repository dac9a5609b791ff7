"""Density-based growing baseline: our reconstruction of the incremental CFS of ref. [22].

The full text of Zhang et al. (IEEE TII 13(3), 2017) could not be found; this is rebuilt
from its abstract and the follow-ups that describe it (docs/paper-notes.md, "Sources of the
clustering figures"). It is a reconstruction, not the authors' code:

1. The rows are split, in a seeded random order, into ``n_chunks`` chunks.
2. Each chunk is clustered by CFS (Rodriguez & Laio 2014): cutoff d_c = the 2 % quantile
   of the chunk's pairwise distances, Gaussian density rho, separation delta to the
   nearest denser row; a row is a centre when its separation is >= delta_max (a cluster
   "far away from others"); every other row follows its nearest denser row.
3. Each new pattern (with its medoid) merges into the nearest existing cluster when the
   medoids are closer than delta_max, else it creates a cluster (a neuron is inserted).
   Existing clusters whose medoids are closer than delta_min merge (a neuron is removed).
4. To meet condition 1 of Table II on all rows, while some cluster holds a row at
   distance >= delta_max from its medoid, that furthest row becomes a new medoid; rows
   are reassigned to the nearest medoid and every medoid is recomputed (one k-medoids
   step), then close clusters merge as in 3.
Centres are medoids (real rows). Cost O(m^2) per chunk of m rows and O(|C|^2) per medoid.
"""

from __future__ import annotations

import warnings

import numpy as np

from kbgrasp.som import checks
from kbgrasp.som.distance import dist_to, sq_dist, winners
from kbgrasp.som.growing import GrowthCapWarning
from kbgrasp.som.metrics import quantization_error


def pairwise(X: np.ndarray) -> np.ndarray:
    """Euclidean distance matrix with an exact zero diagonal."""
    D = np.sqrt(sq_dist(X, X))
    np.fill_diagonal(D, 0.0)
    return D


def cfs(X: np.ndarray, separation: float, fraction: float = 0.02) -> np.ndarray:
    """CFS labels 0..k-1 of the rows of X; centres are rows with separation >= ``separation``."""
    n = X.shape[0]
    if n == 1:
        return np.zeros(1, dtype=np.intp)
    D = pairwise(X)
    off = D[np.triu_indices(n, 1)]
    d_c = float(np.quantile(off, fraction))
    if d_c <= 0:
        d_c = float(off[off > 0].min()) if np.any(off > 0) else 1.0
    rho = np.exp(-((D / d_c) ** 2)).sum(axis=1) - 1.0
    order = np.lexsort((np.arange(n), -rho))
    rank = np.empty(n, dtype=np.intp)
    rank[order] = np.arange(n)
    Dm = np.where(rank[None, :] < rank[:, None], D, np.inf)
    nearest = np.argmin(Dm, axis=1)
    delta = Dm[np.arange(n), nearest]
    top = order[0]
    delta[top], nearest[top] = D[top].max(), top
    centre = delta >= separation
    centre[top] = True
    parent = np.where(centre, np.arange(n), nearest)
    while True:  # pointer jumping: every row reaches its centre in O(log n) passes
        nxt = parent[parent]
        if np.array_equal(nxt, parent):
            break
        parent = nxt
    return np.searchsorted(np.flatnonzero(centre), parent)


def medoid(X: np.ndarray, rows: np.ndarray) -> int:
    """The row (of ``rows``) with the smallest sum of distances to the others."""
    return int(rows[np.argmin(pairwise(X[rows]).sum(axis=1))])


class DensityGrowing:
    """Incremental density-based growing (reconstruction of ref. [22], see module doc).

    Attributes
    ----------
    weights_ : (K, d) the medoids; medoid_indices_ : their rows; labels_ : nearest medoid.
    n_created_, n_merged_, converged_, quantization_error_.
    """

    def __init__(self, delta_max: float = 0.2, delta_min: float = 0.1, n_chunks: int = 4,
                 random_state: int = 0, max_steps: int = 1000) -> None:
        self.delta_max = delta_max
        self.delta_min = delta_min
        self.n_chunks = n_chunks
        self.random_state = random_state
        self.max_steps = max_steps

    def _merge_close(self, X: np.ndarray, medoids: list[int], members: list[np.ndarray], delta_min: float) -> int:
        merged = 0
        while len(medoids) > 1:
            D = pairwise(X[medoids])
            D[np.tril_indices(len(medoids))] = np.inf
            a, b = np.unravel_index(np.argmin(D), D.shape)
            if D[a, b] >= delta_min:
                break
            members[a] = np.sort(np.concatenate([members[a], members[b]]))
            medoids[a] = medoid(X, members[a])
            del medoids[b], members[b]
            merged += 1
        return merged

    def fit(self, X: object) -> "DensityGrowing":
        """Grow medoids over the chunks of X, then enforce condition 1 of Table II."""
        X = checks.as_data(X)
        delta_max, delta_min = checks.deltas(self.delta_max, self.delta_min)
        n_chunks = min(checks.positive_int("n_chunks", self.n_chunks), X.shape[0])
        max_steps = checks.positive_int("max_steps", self.max_steps)
        rng = np.random.default_rng(self.random_state)
        medoids: list[int] = []
        members: list[np.ndarray] = []
        created = merged = 0
        for chunk in np.array_split(rng.permutation(X.shape[0]), n_chunks):
            labels = cfs(X[chunk], delta_max)
            for k in range(labels.max() + 1):
                rows = np.sort(chunk[labels == k])
                m = medoid(X, rows)
                if medoids:
                    d = np.linalg.norm(X[medoids] - X[m], axis=1)
                    c = int(np.argmin(d))
                    if d[c] < delta_max:
                        members[c] = np.sort(np.concatenate([members[c], rows]))
                        medoids[c] = medoid(X, members[c])
                        merged += 1
                        continue
                medoids.append(m)
                members.append(rows)
                created += 1
            merged += self._merge_close(X, medoids, members, delta_min)
        converged, seen = False, set()
        for _ in range(max_steps + 1):
            labels = winners(X, X[medoids])
            dist = dist_to(X, X[medoids], labels)
            furthest = np.zeros(len(medoids))
            np.maximum.at(furthest, labels, dist)
            bad = np.flatnonzero(furthest >= delta_max)
            if bad.size == 0:
                converged = True
                break
            key = tuple(medoids)
            if key in seen:
                break
            seen.add(key)
            inside = np.flatnonzero(labels == bad[0])
            medoids.append(int(inside[np.argmax(dist[inside])]))
            created += 1
            labels = winners(X, X[medoids])
            members = [np.flatnonzero(labels == k) for k in range(len(medoids))]
            keep = [k for k in range(len(medoids)) if members[k].size]
            medoids = [medoid(X, members[k]) for k in keep]
            members = [members[k] for k in keep]
            merged += self._merge_close(X, medoids, members, delta_min)
        if not converged:
            warnings.warn(f"density-based growing stopped with clusters wider than delta_max={delta_max:g}",
                          GrowthCapWarning, stacklevel=2)
        W = X[medoids]
        self.weights_ = W
        self.medoid_indices_ = np.asarray(medoids, dtype=np.intp)
        self.labels_ = winners(X, W)
        self.quantization_error_ = quantization_error(X, W)
        self.n_created_, self.n_merged_, self.converged_ = created, merged, converged
        self.n_features_in_ = X.shape[1]
        return self

    def predict(self, X: object) -> np.ndarray:
        """Nearest medoid of each row of X."""
        if not hasattr(self, "weights_"):
            raise ValueError("this DensityGrowing is not fitted yet; call fit first")
        return winners(checks.as_data(X, width=self.n_features_in_), self.weights_)
