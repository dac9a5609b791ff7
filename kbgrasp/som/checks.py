"""Input validation shared by the estimators: every bad input is a ValueError naming the problem."""

from __future__ import annotations

import math

import numpy as np


def as_data(X: object, name: str = "X", width: int | None = None, min_rows: int = 1) -> np.ndarray:
    """``X`` as a C-contiguous float64 matrix, rejecting NaN/inf, a wrong width or too few rows."""
    try:
        A = np.asarray(X, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric matrix") from None
    if A.ndim != 2:
        raise ValueError(f"{name} must be 2-D (rows x features), got {A.ndim}-D")
    if width is not None and A.shape[1] != width:
        raise ValueError(f"{name} has {A.shape[1]} columns, expected {width}")
    if A.shape[1] == 0:
        raise ValueError(f"{name} has no columns")
    if A.shape[0] < min_rows:
        raise ValueError(f"{name} has {A.shape[0]} rows, need at least {min_rows}")
    if not np.all(np.isfinite(A)):
        bad = int(np.count_nonzero(~np.isfinite(A).all(axis=1)))
        raise ValueError(f"{name} holds NaN or inf in {bad} row(s)")
    return np.ascontiguousarray(A)


def positive(name: str, value: object) -> float:
    """``value`` as a finite float > 0."""
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def positive_int(name: str, value: object) -> int:
    """``value`` as an int >= 1 (bools are refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")
    return int(value)


def n_neurons_for(X: np.ndarray, n_neurons: object) -> int:
    """``n_neurons`` checked against the rows of X."""
    n = positive_int("n_neurons", n_neurons)
    if n > X.shape[0]:
        raise ValueError(f"n_neurons = {n} is more than the {X.shape[0]} rows of X")
    return n


def deltas(delta_max: object, delta_min: object) -> tuple[float, float]:
    """The growth thresholds, both > 0."""
    return positive("delta_max", delta_max), positive("delta_min", delta_min)
