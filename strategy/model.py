"""The trained grasp-strategy model: discretizer, reduct, rules and the three networks, and how to train it.

Training follows the paper's off-line section: rough-set reduction of the decision table (Table 1 by
default), the reduced table (our Table 2) as training set, then BP, RBF and PNN, each with its
hyper-parameters chosen by leave-one-out on that table alone (:mod:`strategy.loo`). The fuzzy c-means
discretizer is fitted on the shipped object space (:mod:`strategy.object_space`), its a1 classes
numbered by the model option ``a1_order`` (:mod:`strategy.a1_order`). One seed drives everything
through one ``numpy.random.Generator``, so the same seed gives the same model bit for bit.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from strategy import bp, fcm, object_space, pnn, rbf
from strategy.a1_order import DEFAULT_A1_ORDER
from strategy.errors import TableError
from strategy.loo import LooResult
from strategy.roughsets import Rule, analyse
from strategy.tables import ATTRIBUTE_LEVELS, DecisionTable

log = logging.getLogger(__name__)
NETWORKS = ("bp", "rbf", "pnn")


@dataclass(frozen=True)
class StrategyModel:
    """Everything the chooser and ``strategy evaluate`` need, and what it was trained on."""

    discretizer: fcm.Discretizer
    reduct: tuple[str, ...]
    core: tuple[str, ...]
    rules: tuple[Rule, ...]
    table: DecisionTable
    """The reduced training table (reduct attributes only)."""
    pnn: pnn.PNN
    rbf: rbf.RBFNetwork
    bp: bp.BPNetwork
    selection: dict[str, dict]
    """Per network: the chosen hyper-parameters and the leave-one-out score of each candidate."""
    seed: int
    table_source: str

    @property
    def a1_order(self) -> str:
        """How the a1 class numbers map to shapes (:mod:`strategy.a1_order`)."""
        return self.discretizer.a1_order

    def inputs(self, table: DecisionTable) -> np.ndarray:
        """The reduct columns of ``table`` as network inputs; raises ``TableError`` if one is missing."""
        missing = [a for a in self.reduct if a not in table.attributes]
        if missing:
            raise TableError(table.source, missing[0], f"missing column; the model uses {', '.join(self.reduct)}")
        return np.stack([table.column(a) for a in self.reduct], axis=1).astype(np.float64)


def _summary(results: tuple[LooResult, ...], chosen: dict) -> dict:
    best = next(r for r in results if r.params == chosen)
    return {"chosen": chosen, "loo_correct": best.correct, "loo_total": best.total,
            "loo_accuracy": best.accuracy, "fit_correct": best.fit_correct,
            "loo_predictions": list(best.predictions),
            "candidates": [r.as_dict() for r in results]}


def train(table: DecisionTable, seed: int = 0, a1_order: str = DEFAULT_A1_ORDER) -> StrategyModel:
    """Reduce ``table`` by rough sets and train the three networks on the reduced table.

    ``a1_order`` says how ``table``'s a1 numbers read (:mod:`strategy.a1_order`); it only changes which
    shape cluster of the discretizer gets which number, never the networks, which see the numbers.

    An inconsistent table is refused with its boundary region: a network would silently pick one of
    the conflicting decisions.
    """
    report = analyse(table)
    if not report.consistent:
        described = "; ".join(f"samples {'/'.join(b.samples)} share {b.values} but have decisions "
                              f"{list(b.decisions)}" for b in report.boundary)
        raise TableError(table.source, "decision", f"inconsistent table, boundary region: {described}")
    reduced = report.reduced
    rng = np.random.default_rng(seed)
    space = object_space.load()
    discretizer = fcm.fit(space.dims_m, space.mass_kg, space.volume_m3, rng, a1_order)
    x = np.stack([reduced.column(a) for a in report.reduct], axis=1).astype(np.float64)
    y = reduced.decisions
    sigma, pnn_results = pnn.select_sigma(x, y)
    pnn_net = pnn.PNN(x, y, sigma)
    rbf_net, rbf_results = rbf.select(x, y)
    high = np.array([ATTRIBUTE_LEVELS[a] - 1 for a in report.reduct], dtype=np.float64)
    bp_seed = int(rng.integers(0, 2**31 - 1))
    bp_net, bp_results = bp.select(x, y, np.zeros_like(high), high, bp_seed)
    selection = {
        "pnn": _summary(pnn_results, {"sigma": sigma}),
        "rbf": _summary(rbf_results, {"spread": rbf_net.spread, "goal": rbf_net.goal}),
        "bp": _summary(bp_results, {"restarts": bp_net.restarts, "iterations": bp_net.iterations})
        | {"seed": bp_seed},
    }
    for name in NETWORKS:
        s = selection[name]
        log.info("%s: %s, leave-one-out %d/%d", name, s["chosen"], s["loo_correct"], s["loo_total"])
    return StrategyModel(discretizer, report.reduct, report.core, report.rules, reduced, pnn_net, rbf_net, bp_net,
                         selection, seed, table.source)
