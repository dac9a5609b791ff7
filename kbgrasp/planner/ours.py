"""Our planner: the four-layer codebook's eq-13 selection, with or without Section V-B's updates."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Self

import numpy as np

from kbgrasp.planner.interface import Choice, Outcome, Planner, Pose, Request
from kbgrasp.psi import POSITION_WEIGHT, check_pose, pose_orientation, variant_row
from kbgrasp.som import Codebook

Learner = Callable[[Codebook, list[np.ndarray]], Codebook]


def learn_in_memory(codebook: Codebook, candidates: list[np.ndarray]) -> Codebook:
    """Section V-B: each executed success updates the codebook, in trial order (the one
    learn loop; :class:`~kbgrasp.planner.learner.KnowledgeBaseLearner` runs it inside a
    database transaction)."""
    for psi in candidates:
        codebook.update(psi)
    return codebook


class CodebookPlanner(Planner):
    """Eq 13 on the codebook (the task's code nearest in dims and orientation); with
    ``learn``, each round's successes update it (their psi: what the planner was told, G as
    measured).

    Args:
        codebook: a built codebook to start from (``fit`` takes a copy of it, so the
            caller's is never changed); None: ``fit`` builds one from the candidates with
            ``params`` (:class:`kbgrasp.planner.build.NetworkParameters`, default the paper's).
        learn: update after each round.
        learner: how a round's successes are learned (default :func:`learn_in_memory`;
            replay passes one that writes into the knowledge base).
        pose: what psi^O is (the build's pose variant, ``kbgrasp build --pose``): "psi",
            the paper's orientation in the base frame, or another variant of
            ``kbgrasp.psi.POSE_VARIANTS`` (the orientation relative to the bearing of the
            knife, "position": the position added to it): the codebook is built, queried
            and updated with it.
        weight: the position's weight in psi^O [1/m] (pose "position"; default
            :data:`kbgrasp.psi.POSITION_WEIGHT`, or what a stored codebook records).
    """

    def __init__(self, codebook: Codebook | None = None, params: Any = None, learn: bool = True,
                 learner: Learner | None = None, pose: str = "psi", weight: float = POSITION_WEIGHT) -> None:
        self.codebook = codebook
        self.params = params
        self.learn = learn
        self.learner = learner
        self.pose = check_pose(pose)
        self.weight = weight

    @classmethod
    def prefit(cls, codebook: Codebook, learn: bool = True, learner: Learner | None = None,
               params: dict | None = None) -> CodebookPlanner:
        """A planner on ``codebook`` itself (no copy, no fit): a replay against a knowledge base.
        ``params``: the stored codebook's parameters (its pose variant and weight, if any)."""
        params = params or {}
        planner = cls(codebook, learn=learn, learner=learner, pose=params.get("pose", "psi"),
                      weight=float(params.get("position_weight", POSITION_WEIGHT)))
        planner.codebook_ = codebook
        return planner

    def fit(self, table: Any) -> Self:
        if self.codebook is not None:
            self.codebook_ = Codebook.from_bytes(self.codebook.to_bytes(), self.codebook.layout)
        else:
            from kbgrasp.planner.build import NetworkParameters

            params = self.params if self.params is not None else NetworkParameters()
            rows = table.psi
            if self.pose != "psi":
                from kbgrasp.planner.build import training_rows  # the build's own variant rows

                rows = training_rows(table, self.pose, self.weight)
            self.codebook_ = params.network(self.pose).fit(rows).codebook_
        return self

    def orientation(self, pose: Pose) -> np.ndarray:
        """psi^O of ``pose`` in this planner's pose variant."""
        if self.pose == "psi":
            return pose.quat
        return pose_orientation(pose.yaw_deg, pose.x, pose.y, self.pose, self.weight)

    def plan(self, request: Request) -> Choice:
        code = self.codebook_.select(request.task, request.dims_cm, self.orientation(request.pose))
        return Choice(self.codebook_.grasps[code].copy(), int(code))

    def alternatives(self, request: Request, n: int) -> list[Choice]:
        """The ``n`` best codes of the task by eq 13, distinct, best first (exploration on failure)."""
        codes = self.codebook_.rank(request.task, request.dims_cm, self.orientation(request.pose))[:n]
        return [Choice(self.codebook_.grasps[c].copy(), int(c)) for c in codes]

    def _candidate(self, outcome: Outcome) -> np.ndarray:
        psi = outcome.candidate()
        if self.pose != "psi":
            p = outcome.request.pose
            psi = variant_row(psi, p.yaw_deg, p.x, p.y, self.pose, self.weight)
        return psi

    def update(self, outcomes: Sequence[Outcome]) -> None:
        if not self.learn:
            return
        successes = [self._candidate(o) for o in outcomes if o.success]
        if successes:
            self.codebook_ = (self.learner or learn_in_memory)(self.codebook_, successes)

    @property
    def learns(self) -> bool:
        return self.learn
