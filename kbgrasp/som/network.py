"""The four-layer network (Section IV-C/D): task -> dimensions -> orientation -> grasp.

Defaults are the paper's Section VI-B settings: n = 2, sigma_h(0) = 0.1, sigma_k = 1 on
every layer; delta = (3, 2) on layer 2 (dims, cm), (0.5, 0.25) on layer 3 (orientation)
and (0.15, 0.1) on layer 4 (grasp). The paper's sentence names the layers "second, third,
third"; docs/paper-notes.md says why we give (3, 2) to the dims and (0.5, 0.25) to the
orientation.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from kbgrasp import psi
from kbgrasp.som import checks
from kbgrasp.som.codebook import Codebook, validate_rows
from kbgrasp.som.layers import LayerSpec, TreeSpec, build

PerLayer = float | Sequence[float]


def _per_layer(name: str, value: PerLayer, check) -> tuple:
    """A scalar for every layer 2-4, or exactly three values."""
    values = list(value) if isinstance(value, (list, tuple)) else [value] * 3
    if len(values) != 3:
        raise ValueError(f"{name} needs one value or three (layers 2, 3, 4), got {len(values)}")
    return tuple(check(f"{name}[layer {k + 2}]", v) for k, v in enumerate(values))


def _check_slices(slices: Sequence[slice]) -> int:
    """The T, D, O, G column slices must be contiguous, non-empty and in that order; returns the width."""
    stop = 0
    for name, s in zip("TDOG", slices):
        if not isinstance(s, slice) or s.step not in (None, 1) or s.start != stop or s.stop <= s.start:
            raise ValueError(f"the {name} columns must be a non-empty slice starting at column {stop}")
        stop = s.stop
    return stop


class LayeredNetwork:
    """Builds the codebook Omega^c from grasp candidates psi = (T, D, O, G).

    Parameters
    ----------
    task_slice, dims_slice, quat_slice, grasp_slice : slice
        Columns of T, D, O, G; default the :mod:`kbgrasp.psi` layout (any task width works).
    n_iter, sigma_h0, sigma_k : float or three values
        BLSOM epochs, sigma_h(0) and the Gaussian-kernel width for layers 2, 3, 4.
    dims_delta, quat_delta, grasp_delta : (delta_max, delta_min)
        Growth thresholds of layers 2, 3, 4 in the units of their columns.
    log_base : float
        Base of the log in the 2^K rule (eq 10).
    max_steps : int
        Cap on insertions + removals per group (warns when reached).

    Attributes
    ----------
    codebook_ : Codebook
    n_codes_, n_features_in_.
    """

    def __init__(
        self,
        task_slice: slice = psi.SLICE_T,
        dims_slice: slice = psi.SLICE_D,
        quat_slice: slice = psi.SLICE_O,
        grasp_slice: slice = psi.SLICE_G,
        n_iter: int | Sequence[int] = 2,
        sigma_h0: PerLayer = 0.1,
        sigma_k: PerLayer = 1.0,
        dims_delta: tuple[float, float] = (3.0, 2.0),
        quat_delta: tuple[float, float] = (0.5, 0.25),
        grasp_delta: tuple[float, float] = (0.15, 0.1),
        log_base: float = 2.0,
        max_steps: int = 1000,
    ) -> None:
        self.task_slice = task_slice
        self.dims_slice = dims_slice
        self.quat_slice = quat_slice
        self.grasp_slice = grasp_slice
        self.n_iter = n_iter
        self.sigma_h0 = sigma_h0
        self.sigma_k = sigma_k
        self.dims_delta = dims_delta
        self.quat_delta = quat_delta
        self.grasp_delta = grasp_delta
        self.log_base = log_base
        self.max_steps = max_steps

    def tree_spec(self) -> tuple[TreeSpec, int]:
        """The validated parameters as a TreeSpec, and the row width they imply."""
        width = _check_slices([self.task_slice, self.dims_slice, self.quat_slice, self.grasp_slice])
        n_iter = _per_layer("n_iter", self.n_iter, checks.positive_int)  # type: ignore[arg-type]
        sigma_h0 = _per_layer("sigma_h0", self.sigma_h0, checks.positive)
        sigma_k = _per_layer("sigma_k", self.sigma_k, checks.positive)
        layers = []
        for k, (name, cols, delta) in enumerate([("dims", self.dims_slice, self.dims_delta),
                                                 ("orientation", self.quat_slice, self.quat_delta),
                                                 ("grasp", self.grasp_slice, self.grasp_delta)]):
            try:
                dmax, dmin = delta
            except (TypeError, ValueError):
                raise ValueError(f"{name}_delta must be (delta_max, delta_min), got {delta!r}") from None
            dmax, dmin = checks.deltas(dmax, dmin)
            layers.append(LayerSpec(name, cols, dmax, dmin, n_iter[k], sigma_h0[k], sigma_k[k],
                                    antipodal=(name == "orientation")))
        log_base = checks.positive("log_base", self.log_base)
        if log_base <= 1:
            raise ValueError(f"log_base must be > 1, got {log_base!r}")
        tree = TreeSpec(self.task_slice, tuple(layers), log_base, checks.positive_int("max_steps", self.max_steps))
        return tree, width  # type: ignore[arg-type]

    def fit(self, X: object) -> "LayeredNetwork":
        """Cluster the candidates X (N x width) layer by layer into ``codebook_``."""
        tree, width = self.tree_spec()
        A = validate_rows(X, tree, width)
        roots = build(A, np.arange(A.shape[0]), 0, tree)
        self.codebook_ = Codebook(A, roots, tree)
        self.n_codes_ = self.codebook_.n_codes
        self.n_features_in_ = width
        return self
