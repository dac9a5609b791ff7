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

from kbgrasp.som import checks
from kbgrasp.som.codebook import Codebook, validate_rows
from kbgrasp.som.layers import LayerSpec, TreeSpec, build
from kbgrasp.som.layout import PsiLayout

PerLayer = float | Sequence[float]
QUAT = 4  # the orientation block starts with a unit quaternion (w, x, y, z)


def _per_layer(name: str, value: PerLayer, check) -> tuple:
    """A scalar for every layer 2-4, or exactly three values."""
    values = list(value) if isinstance(value, (list, tuple)) else [value] * 3
    if len(values) != 3:
        raise ValueError(f"{name} needs one value or three (layers 2, 3, 4), got {len(values)}")
    return tuple(check(f"{name}[layer {k + 2}]", v) for k, v in enumerate(values))


def _start(name: str, value: object) -> str:
    if value not in ("2^K", "one"):
        raise ValueError(f"{name} must be '2^K' or 'one', got {value!r}")
    return str(value)


class LayeredNetwork:
    """Builds the codebook Omega^c from grasp candidates psi = (T, D, O, G).

    Parameters
    ----------
    layout : PsiLayout
        Columns of T, D, O, G (any task width works) and the task bits of each task name;
        the fitted codebook keeps it.
    n_iter, sigma_h0, sigma_k : float or three values
        BLSOM epochs, sigma_h(0) and the Gaussian-kernel width for layers 2, 3, 4.
    dims_delta, quat_delta, grasp_delta : (delta_max, delta_min)
        Growth thresholds of layers 2, 3, 4 in the units of their columns.
    log_base : float
        Base of the log in the 2^K rule (eq 10).
    grasp_sign_invariant : bool
        Layer 4 compares the hand quaternion inside G (``layout.hand_quat``) sign-invariantly,
        as layer 3 does the orientation (True, the default); False is the plain eq 1 on G,
        the reading before (docs/paper-notes.md, "Quaternion sign").
    start : "2^K" or "one", or three of them (layers 2, 3, 4)
        Initial neurons of every group: the 2^K rule of eq 10 (default), or one neuron grown
        progressively (the Fig. 5 caption).
    update : "rebuild" or "warm"
        How :meth:`Codebook.update` re-runs a changed branch below layer 2: the changed
        knife's branch built afresh (default: an updated codebook has the codes a fresh
        build on the same rows has), or warm from the old neurons (which shrinks the
        codebook; docs/paper-notes.md, "Codebook update").
    max_steps : int
        Cap on insertions + removals per group (warns when reached).

    Attributes
    ----------
    codebook_ : Codebook
    n_codes_, n_features_in_.
    """

    def __init__(
        self,
        layout: PsiLayout,
        n_iter: int | Sequence[int] = 2,
        sigma_h0: PerLayer = 0.1,
        sigma_k: PerLayer = 1.0,
        dims_delta: tuple[float, float] = (3.0, 2.0),
        quat_delta: tuple[float, float] = (0.5, 0.25),
        grasp_delta: tuple[float, float] = (0.15, 0.1),
        log_base: float = 2.0,
        max_steps: int = 1000,
        grasp_sign_invariant: bool = True,
        start: str | Sequence[str] = "2^K",
        update: str = "rebuild",
    ) -> None:
        self.layout = layout
        self.n_iter = n_iter
        self.sigma_h0 = sigma_h0
        self.sigma_k = sigma_k
        self.dims_delta = dims_delta
        self.quat_delta = quat_delta
        self.grasp_delta = grasp_delta
        self.log_base = log_base
        self.max_steps = max_steps
        self.grasp_sign_invariant = grasp_sign_invariant
        self.start = start
        self.update = update

    def tree_spec(self) -> tuple[TreeSpec, int]:
        """The validated parameters as a TreeSpec, and the row width they imply."""
        layout = self.layout
        if not isinstance(layout, PsiLayout):
            raise TypeError(f"layout must be a PsiLayout, got {type(layout).__name__}")
        width = layout.width
        n_iter = _per_layer("n_iter", self.n_iter, checks.positive_int)  # type: ignore[arg-type]
        sigma_h0 = _per_layer("sigma_h0", self.sigma_h0, checks.positive)
        sigma_k = _per_layer("sigma_k", self.sigma_k, checks.positive)
        start = _per_layer("start", self.start, _start)
        layers = []
        for k, (name, cols, delta) in enumerate([("dims", layout.dims, self.dims_delta),
                                                 ("orientation", layout.orientation, self.quat_delta),
                                                 ("grasp", layout.grasp, self.grasp_delta)]):
            try:
                dmax, dmin = delta
            except (TypeError, ValueError):
                raise ValueError(f"{name}_delta must be (delta_max, delta_min), got {delta!r}") from None
            dmax, dmin = checks.deltas(dmax, dmin)
            hand = layout.hand_quat
            quat = (hand.start, hand.stop) if name == "grasp" and self.grasp_sign_invariant else None
            antipodal = name == "orientation"
            if antipodal and cols.stop - cols.start > QUAT:
                # an orientation block with more than its quaternion (a position after it): the
                # quaternion sign-invariant, the rest plainly (kbgrasp.som.distance's partial metric)
                antipodal, quat = False, (0, QUAT)
            layers.append(LayerSpec(name, cols, dmax, dmin, n_iter[k], sigma_h0[k], sigma_k[k],
                                    antipodal=antipodal, quat=quat,
                                    n_init=None if start[k] == "2^K" else 1))
        log_base = checks.positive("log_base", self.log_base)
        if log_base <= 1:
            raise ValueError(f"log_base must be > 1, got {log_base!r}")
        if self.update not in ("warm", "rebuild"):
            raise ValueError(f"update must be 'warm' or 'rebuild', got {self.update!r}")
        tree = TreeSpec(layout.task, tuple(layers), log_base, checks.positive_int("max_steps", self.max_steps),
                        self.update)
        return tree, width  # type: ignore[arg-type]

    def fit(self, X: object) -> "LayeredNetwork":
        """Cluster the candidates X (N x width) layer by layer into ``codebook_``."""
        tree, width = self.tree_spec()
        A = validate_rows(X, tree, width)
        roots = build(A, np.arange(A.shape[0]), 0, tree)
        self.codebook_ = Codebook(A, roots, tree, self.layout)
        self.n_codes_ = self.codebook_.n_codes
        self.n_features_in_ = width
        return self
