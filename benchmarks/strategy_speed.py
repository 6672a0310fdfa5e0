"""Grasp-strategy speed: PNN choice per object and training time.

Run: ``python -m benchmarks.strategy_speed [--json PATH]``. Prints the median of repeated timings.
Targets from issue 5: PNN choice <= 100 us per object, training <= 1 s: the PNN's training including
its leave-one-out sigma search is ``train_pnn_with_loo_sigma_ms``; ``train_with_loo_selection_s`` is
the whole ``strategy train`` (c-means, rough sets, all three networks with all their searches).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import numpy as np

from strategy import bp, pnn, rbf
from strategy.chooser import GraspChooser, ObjectAttributes
from strategy.model import train
from strategy.tables import ATTRIBUTE_LEVELS, load_table, shipped_table_path


def _median_s(fn, repeat: int, number: int = 1, clock=time.perf_counter) -> float:
    times = []
    for _ in range(repeat):
        t0 = clock()
        for _ in range(number):
            fn()
        times.append((clock() - t0) / number)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args()
    chooser = GraspChooser.load()
    m = chooser.model
    apple = ObjectAttributes((0.075, 0.073, 0.07), 0.18, math.pi / 6 * 0.075 * 0.073 * 0.07, True, True)
    x = m.table.values.astype(float)
    y = m.table.decisions
    high = np.array([ATTRIBUTE_LEVELS[a] - 1 for a in m.reduct], dtype=float)
    table1 = load_table(shipped_table_path("table1_decision_scheme"))
    results = {
        "pnn_log_scores_us": 1e6 * _median_s(lambda: m.pnn.log_scores(x[5]), 7, 2000),
        "choose_us": 1e6 * _median_s(lambda: chooser.choose(apple, explain=False), 7, 2000),
        "choose_with_reason_us": 1e6 * _median_s(lambda: chooser.choose(apple), 7, 1000),
        "fit_pnn_ms": 1e3 * _median_s(lambda: pnn.PNN(x, y, m.pnn.sigma), 7, 50),
        "fit_rbf_ms": 1e3 * _median_s(lambda: rbf.fit(x, y, m.rbf.spread, m.rbf.goal), 7, 5),
        "fit_bp_ms": 1e3 * _median_s(lambda: bp.fit(x, y, np.zeros(len(high)), high, m.bp.restarts, m.bp.iterations,
                                                     m.selection["bp"]["seed"]), 5, 1),
        "select_pnn_ms": 1e3 * _median_s(lambda: pnn.select_sigma(x, y), 3),
        "train_pnn_with_loo_sigma_ms": 1e3 * _median_s(lambda: pnn.PNN(x, y, pnn.select_sigma(x, y)[0]), 5),
        "select_rbf_s": _median_s(lambda: rbf.select(x, y), 1),
        "select_bp_s": _median_s(lambda: bp.select(x, y, np.zeros(len(high)), high, 1), 1),
        "train_with_loo_selection_s": _median_s(lambda: train(table1), 1),
        # CPU seconds of this process: on a shared machine closer to the quiet wall time than the wall time
        "train_with_loo_selection_cpu_s": _median_s(lambda: train(table1), 1, clock=time.process_time),
    }
    results["fit_all_three_ms"] = results["fit_pnn_ms"] + results["fit_rbf_ms"] + results["fit_bp_ms"]
    for key, value in results.items():
        print(f"{key:30s} {value:10.3f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(results, handle, indent=2)


if __name__ == "__main__":
    main()
