"""Learning into the knowledge base: a replay round's successes update the stored codebook."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from kbgrasp.knowledge.store import KnowledgeBase
from kbgrasp.planner.ours import learn_in_memory
from kbgrasp.som import Codebook


class KnowledgeBaseLearner:
    """Learns a round's successes into the stored codebook, atomically (no update is lost
    when another replay process updates the same codebook at the same time)."""

    def __init__(self, kb: KnowledgeBase, name: str, perception: str = "oracle") -> None:
        self.kb, self.name, self.perception = kb, name, perception
        self.updates = 0

    def __call__(self, _codebook: Codebook, candidates: list[np.ndarray],
                 before_commit: Callable[[], None] | None = None) -> Codebook:
        """Apply ``candidates`` to the stored codebook; ``before_commit`` runs inside the
        transaction just before COMMIT (:meth:`KnowledgeBase.update_codebook`)."""
        updated, _ = self.kb.update_codebook(self.name, lambda cb: learn_in_memory(cb, candidates),
                                             len(candidates), before_commit, self.perception)
        self.updates += len(candidates)
        return updated
