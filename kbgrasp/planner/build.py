"""Build the codebook from the knowledge base's candidates (the paper's Section VI-B network)."""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import numpy as np

from kbgrasp.errors import UserError
from kbgrasp.knowledge.store import KnowledgeBase, check_one_mujoco
from kbgrasp.psi import POSITION_WEIGHT, check_pose, layout_of, variant_row
from kbgrasp.som import Codebook, GrowthCapWarning, LayeredNetwork

DEFAULT_NAME = "som"


@dataclass(frozen=True)
class NetworkParameters:
    """The network's settings; the defaults are the paper's (docs/paper-notes.md on the deltas)."""

    n_iter: int = 2
    sigma_h0: float = 0.1
    sigma_k: float = 1.0
    dims_delta: tuple[float, float] = (3.0, 2.0)
    quat_delta: tuple[float, float] = (0.5, 0.25)
    grasp_delta: tuple[float, float] = (0.15, 0.1)
    start: tuple[str, str, str] = ("2^K", "2^K", "2^K")  # initial neurons of layers 2, 3, 4
    log_base: float = 2.0
    update: str = "rebuild"  # how an update re-runs a changed branch (docs/paper-notes.md, "Codebook update")

    def network(self, pose: str = "psi") -> LayeredNetwork:
        """The network for rows of pose variant ``pose`` (its layout: :func:`kbgrasp.psi.layout_of`)."""
        return LayeredNetwork(layout_of(pose), n_iter=self.n_iter, sigma_h0=self.sigma_h0, sigma_k=self.sigma_k,
                              dims_delta=self.dims_delta, quat_delta=self.quat_delta, grasp_delta=self.grasp_delta,
                              start=self.start, log_base=self.log_base, update=self.update)


def layer_sizes(codebook: Codebook) -> dict[str, int]:
    """Neurons per layer: task, dims, orientation, grasp (= codes)."""
    dims = [d for t in codebook.roots for d in t.children]
    orientation = [o for d in dims for o in d.children]
    return {"task": len(codebook.roots), "dims": len(dims), "orientation": len(orientation),
            "grasp": codebook.n_codes}


@dataclass
class BuildSummary:
    candidates: int
    layers: dict[str, int]
    seconds: float
    growth_warnings: int
    budget: dict | None = None  # the --codes search: target, delta scale, builds tried


def training_rows(table, pose: str = "psi", weight: float | None = None):
    """The rows the network is fitted on: psi itself (``pose="psi"``, the paper's), or psi
    in another pose variant (:func:`kbgrasp.psi.variant_row`): its O block taken relative to
    the bearing of each knife (``"bearing"``), or followed by the knife's position times
    ``weight`` [1/m] (``"position"``, 26 columns; default :data:`kbgrasp.psi.POSITION_WEIGHT`)."""
    check_pose(pose)
    if pose == "psi":
        return table.psi
    w = POSITION_WEIGHT if weight is None else float(weight)
    rows = [variant_row(row, float(yaw), float(x), float(y), pose, w)
            for row, yaw, (x, y) in zip(table.psi, table.yaw_deg, table.axis_xy)]
    return np.array(rows, dtype=float).reshape(len(table.psi), layout_of(pose).width)


# The code budget (``kbgrasp build --codes N``) is reached through one knob: layers 3 and 4
# start from one neuron and grow (the Fig. 5 caption's "progressively select"), and their
# delta pairs are scaled by a common factor s; larger s, fewer codes. Layer 2 (the
# generalized models) keeps its own setting. s is searched on a log scale in BUDGET_RANGE.
BUDGET_RANGE = (1.0 / 8.0, 16.0)
BUDGET_BISECTIONS = 10


def scaled(params: NetworkParameters, scale: float) -> NetworkParameters:
    """``params`` with layers 3 and 4 grown from one neuron and their deltas times ``scale``."""
    q, g = params.quat_delta, params.grasp_delta
    return replace(params, start=(params.start[0], "one", "one"),
                   quat_delta=(q[0] * scale, q[1] * scale), grasp_delta=(g[0] * scale, g[1] * scale))


def fit_to_budget(psi_rows, params: NetworkParameters, n_codes: int,
                  fit: Callable[[NetworkParameters], LayeredNetwork] | None = None) -> tuple[LayeredNetwork, dict]:
    """A network with exactly ``n_codes`` codes, by the delta scale s (see BUDGET_RANGE).

    Codes fall (not always strictly) as s grows; s is bracketed by doubling from 1 and then
    bisected on log s. Returns the network and ``{"target", "scale", "tried": [[s, codes]]}``.

    Raises:
        UserError: no s in BUDGET_RANGE gives exactly ``n_codes``; the message names the
            nearest counts reached and their s (never rounded silently).
    """
    fit = fit or (lambda p: p.network().fit(psi_rows))
    tried: dict[float, tuple[int, LayeredNetwork]] = {}

    def codes(s: float) -> int:
        if s not in tried:
            net = fit(scaled(params, s))
            tried[s] = (net.n_codes_, net)
        return tried[s][0]

    lo, hi = 1.0, 1.0  # codes(lo) > n >= codes(hi) once bracketed
    if codes(1.0) > n_codes:
        while codes(hi) > n_codes and hi < BUDGET_RANGE[1]:
            lo, hi = hi, min(hi * 2.0, BUDGET_RANGE[1])
    else:
        while codes(lo) <= n_codes and lo > BUDGET_RANGE[0]:
            lo, hi = max(lo / 2.0, BUDGET_RANGE[0]), lo
    if codes(lo) > n_codes >= codes(hi):
        for _ in range(BUDGET_BISECTIONS):
            if codes(hi) == n_codes:
                break
            mid = math.sqrt(lo * hi)
            if codes(mid) > n_codes:
                lo = mid
            else:
                hi = mid
    exact = sorted(s for s, (c, _) in tried.items() if c == n_codes)
    record = {"target": n_codes, "tried": [[s, tried[s][0]] for s in sorted(tried)]}
    if exact:
        s = exact[0]
        return tried[s][1], {**record, "scale": s}
    above = [(c, s) for s, (c, _) in tried.items() if c > n_codes]
    below = [(c, s) for s, (c, _) in tried.items() if c < n_codes]
    where = (f"scaling the layer-3/4 deltas by s in [{BUDGET_RANGE[0]:g}, {BUDGET_RANGE[1]:g}] "
             "(grown from one neuron)")
    if above and below:
        (ca, sa), (cb, sb) = min(above), max(below)
        found = f"gives {ca} codes at s = {sa:.4g} and {cb} at s = {sb:.4g}, nothing in between"
    elif above:
        c, s = min(above)
        found = f"gives at least {c} codes (s = {s:.4g})"
    else:
        c, s = max(below)
        found = f"gives at most {c} codes (s = {s:.4g})"
    raise UserError(f"--codes {n_codes} cannot be met: {where} {found}")


def build_codebook(kb: KnowledgeBase, params: NetworkParameters = NetworkParameters(),
                   name: str = DEFAULT_NAME, pose: str = "psi",
                   n_codes: int | None = None,
                   allow_mixed_mujoco: bool = False) -> tuple[Codebook, BuildSummary]:
    """Fit the network on every candidate of ``kb`` and store the codebook as ``name``;
    ``pose`` picks psi^O (:data:`kbgrasp.psi.POSE_VARIANTS`; a codebook of another variant
    than "psi" records it in its parameters, "position" its weight too, and its queries must
    be given the same way: :class:`kbgrasp.planner.ours.CodebookPlanner` with ``pose``).

    ``n_codes``: a code budget, met exactly through :func:`fit_to_budget` (the stored
    parameters are the scaled ones) or refused.

    Raises:
        UserError: the knowledge base holds no candidates, or the budget cannot be met
            (nothing is stored then), or the candidates come from several MuJoCo
            versions (unless ``allow_mixed_mujoco``).
    """
    table = kb.candidates()
    if len(table) == 0:
        raise UserError(f"{kb.path} holds no grasp candidates; run kbgrasp collect first")
    check_one_mujoco(kb, allow_mixed_mujoco)
    rows = training_rows(table, pose)
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", GrowthCapWarning)
        budget = None
        if n_codes is None:
            network = params.network(pose).fit(rows)
        else:
            network, budget = fit_to_budget(rows, params, n_codes, fit=lambda p: p.network(pose).fit(rows))
            params = scaled(params, budget["scale"])
    summary = BuildSummary(len(table), layer_sizes(network.codebook_), time.perf_counter() - start,
                           sum(issubclass(w.category, GrowthCapWarning) for w in caught), budget)
    extra = {} if pose == "psi" else {"pose": pose}  # the paper's build stores what it always stored
    if pose == "position":
        extra["position_weight"] = POSITION_WEIGHT
    if budget:
        extra["budget"] = budget
    kb.save_codebook(name, network.codebook_, {**asdict(params), "built": True, "updates": 0,
                                               "candidates": len(table), "layers": summary.layers, **extra})
    return network.codebook_, summary
