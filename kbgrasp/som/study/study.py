"""The simulation study of Section VI-A: Fig. 4 (initializations + BLSOM) and Fig. 5 (growth).

Every method runs on the same data and is scored by the same functions (metrics.py):
regions captured (a region counts when a neuron lies in its points' bounding box),
quantization error, adjusted Rand index against the region labels, neurons, seconds.
"""

from __future__ import annotations

import csv
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kbgrasp.som.blsom import BLSOM
from kbgrasp.som.density import DensityGrowing
from kbgrasp.som.distance import winners
from kbgrasp.som.growing import GrowingSOM, GrowthCapWarning
from kbgrasp.som.init import init_gaussian_kernel, init_kaufman
from kbgrasp.som.metrics import adjusted_rand_index, quantization_error, regions_captured


@dataclass(frozen=True)
class StudyParams:
    """The paper's Section VI-A settings."""

    sigma_k: float = 0.1
    init_n_iter: int = 2
    sigma_h0: float = 0.1
    delta_max: float = 0.2
    delta_min: float = 0.1
    grow_n_iter: int = 3


def score(X: np.ndarray, labels: np.ndarray, W: np.ndarray, seconds: float, **extra: object) -> dict:
    """The shared metrics of one method's neurons W."""
    return {
        "regions_captured": regions_captured(X, labels, W),
        "regions": int(np.unique(labels).size),
        "quantization_error": quantization_error(X, W),
        "ari": adjusted_rand_index(labels, winners(X, W)),
        "neurons": int(W.shape[0]),
        "seconds": seconds,
        **extra,
        "weights": W.tolist(),
    }


def _timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def run_study(X: np.ndarray, labels: np.ndarray, params: StudyParams = StudyParams(), seed: int = 0) -> dict:
    """Fig. 4 and Fig. 5 methods on (X, labels); returns metrics and neurons per method."""
    n = int(np.unique(labels).size)
    out: dict = {"n_points": int(X.shape[0]), "n_regions": n, "params": params.__dict__, "seed": seed}
    for name, init in (("proposed", lambda: init_gaussian_kernel(X, n, params.sigma_k)),
                       ("kaufman", lambda: init_kaufman(X, n))):
        idx, t_init = _timed(init)
        som, t_fit = _timed(lambda: BLSOM(params.init_n_iter, params.sigma_h0).fit(X, init=X[idx]))
        out[f"fig4_{name}_initial"] = score(X, labels, X[idx], t_init)
        out[f"fig4_{name}_blsom"] = score(X, labels, som.weights_, t_init + t_fit)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GrowthCapWarning)
        grow, t = _timed(lambda: GrowingSOM(params.delta_max, params.delta_min, params.grow_n_iter,
                                            params.sigma_h0, params.sigma_k).fit(X))
        out["fig5_growing"] = score(X, labels, grow.weights_, t, converged=grow.converged_,
                                    steps=grow.n_steps_, inserted=grow.n_inserted_, removed=grow.n_removed_,
                                    passes=grow.n_passes_)
        dens, t = _timed(lambda: DensityGrowing(params.delta_max, params.delta_min, random_state=seed).fit(X))
        out["fig5_density"] = score(X, labels, dens.weights_, t, converged=dens.converged_,
                                    created=dens.n_created_, merged=dens.n_merged_)
    out["warnings"] = [str(w.message) for w in caught]
    return out


def read_csv(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """A user's 2-D data: a CSV with columns x, y, label (any label text)."""
    if not path.is_file():
        raise ValueError(f"data file {str(path)!r} does not exist")
    try:
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            missing = {"x", "y", "label"} - set(reader.fieldnames or [])
            if missing:
                raise ValueError(f"{path}: missing column(s) {', '.join(sorted(missing))} (need x, y, label)")
            rows = list(reader)
    except (UnicodeDecodeError, csv.Error) as exc:  # a binary file, or a broken quote
        raise ValueError(f"{path}: not a readable CSV text file ({type(exc).__name__}: {exc})") from None
    if len(rows) < 2:
        raise ValueError(f"{path}: need at least 2 data rows, got {len(rows)}")
    try:
        X = np.array([[float(r["x"]), float(r["y"])] for r in rows])
    except (TypeError, ValueError):
        raise ValueError(f"{path}: x and y must be numbers") from None
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{path}: x and y must be finite (found NaN or inf)")
    labels = np.unique([r["label"] for r in rows], return_inverse=True)[1].ravel()
    if np.unique(labels).size > X.shape[0]:
        raise ValueError(f"{path}: more regions than points")
    return X, labels
