"""Leave-one-out bookkeeping shared by the three networks' hyper-parameter searches.

Every hyper-parameter is chosen on the training table alone. The ranking key is lexicographic:

1. ``fit_correct``: training rows reproduced by the network trained on all rows (the paper keeps
   the decision scheme: "the strategy decisions are not affected"), so a setting that contradicts
   its own table is never preferred to one that keeps it;
2. ``correct``: leave-one-out hits, each row predicted by a network trained on the other rows;
3. ``score``: a continuous leave-one-out tie-breaker (larger is better);
4. ``prefer``: a last, documented preference between exact ties (e.g. the smoother setting).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class LooResult:
    """Leave-one-out score of one hyper-parameter setting."""

    params: dict
    correct: int
    total: int
    fit_correct: int
    """Training rows reproduced when trained on all rows."""
    score: float
    """Continuous tie-breaker, larger is better (mean log posterior of the true class, or -MSE)."""
    predictions: tuple[int, ...]
    """The leave-one-out prediction of every row, in table order."""
    prefer: float = 0.0

    @property
    def accuracy(self) -> float:
        return self.correct / self.total

    def key(self) -> tuple:
        return (self.fit_correct, self.correct, round(self.score, 12), self.prefer)

    def as_dict(self) -> dict:
        return {"params": self.params, "correct": self.correct, "total": self.total,
                "accuracy": self.accuracy, "fit_correct": self.fit_correct, "score": self.score}


def best(results: Sequence[LooResult]) -> LooResult:
    """The winning setting by :meth:`LooResult.key`; the first in grid order on a complete tie."""
    top = results[0]
    for r in results[1:]:
        if r.key() > top.key():
            top = r
    return top
