"""Real episodes on both backends: the Dask cluster gives the process pool's documents, seed for seed."""

from __future__ import annotations

import pytest

from tests.helpers.bench import small_scenario, without_wall_clock
from workcell.bench.runner import RunnerConfig, run_seeds, scenario_episode

SEEDS = [0, 1]


@pytest.mark.slow
def test_dask_and_process_pool_give_identical_real_episodes(tmp_path):
    scenario = str(small_scenario("apple", tmp_path))
    by_backend = {}
    for config in (RunnerConfig("process", 2), RunnerConfig("dask", 2)):
        documents: list[dict] = []
        stats = run_seeds(scenario_episode, scenario, SEEDS, config, documents.append)
        assert not stats.failures, stats.failures
        by_backend[config.backend] = {d["seed"]: without_wall_clock(d) for d in documents}
    process, dask = by_backend["process"], by_backend["dask"]
    assert sorted(process) == SEEDS
    assert process[0] != process[1], "two seeds should differ, or the comparison proves nothing"
    for seed in SEEDS:
        assert dask[seed] == process[seed], f"seed {seed}: Dask and the process pool disagree"
