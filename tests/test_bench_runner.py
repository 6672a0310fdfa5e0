"""The bench runner: seeds on worker processes or Dask give the same documents as running them in turn.

The episodes here are ``tests.helpers.bench.toy_episode``: real pybullet physics, small enough to run
dozens of times; the real workcell episodes are exercised in ``test_bench_cli.py``.
"""

from __future__ import annotations

import pytest

from tests.helpers.bench import failing_episode, toy_episode, without_wall_clock
from workcell.bench.results_db import DbIdentity, open_results_db
from workcell.bench.runner import RunnerConfig, run_seeds, seed_schedule
from workcell.commands.bench import bench
from workcell.core.errors import InputError

SEEDS = list(range(10, 18))
IDENTITY = DbIdentity(scenario="toy", scenario_digest="0" * 64, workcell_version="test")


def _collect(config: RunnerConfig, episode_fn=toy_episode, seeds=SEEDS):
    results: list[dict] = []
    stats = run_seeds(episode_fn, "toy", seeds, config, results.append)
    return stats, {r["seed"]: without_wall_clock(r) for r in results}


@pytest.fixture(scope="module")
def in_turn() -> dict[int, dict]:
    return {s: without_wall_clock(toy_episode("toy", s)) for s in SEEDS}


def test_seed_schedule_and_bad_config():
    assert seed_schedule(5, 3) == [5, 6, 7]
    with pytest.raises(InputError):
        seed_schedule(-1, 3)
    with pytest.raises(InputError):
        RunnerConfig(workers=0)
    with pytest.raises(InputError):
        RunnerConfig(backend="threads")  # type: ignore[arg-type]
    with pytest.raises(InputError):
        RunnerConfig(backend="process", scheduler="tcp://127.0.0.1:8786")


def test_toy_episodes_differ_by_seed(in_turn):
    # otherwise the comparisons below would prove nothing
    assert len({str(d["fruits"][0]["rest_position_m"]) for d in in_turn.values()}) == len(SEEDS)


@pytest.mark.parametrize("workers", [1, 2])
def test_process_pool_gives_the_same_documents_as_running_in_turn(in_turn, workers):
    stats, results = _collect(RunnerConfig("process", workers))
    assert stats.workers == workers and stats.completed == len(SEEDS) and not stats.failures
    assert results == in_turn


def test_dask_local_cluster_gives_the_same_documents_as_the_process_pool(in_turn):
    stats, results = _collect(RunnerConfig("dask", 2))
    assert stats.workers == 2 and not stats.failures
    assert results == in_turn


def test_dask_runs_on_a_given_scheduler_address(in_turn):
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        stats, results = _collect(RunnerConfig("dask", 1, scheduler=cluster.scheduler_address), seeds=SEEDS[:4])
    assert stats.workers == 2  # the cluster's workers, not the --workers asked for a LocalCluster
    assert results == {s: in_turn[s] for s in SEEDS[:4]}


def test_an_unreachable_scheduler_is_an_input_error():
    with pytest.raises(InputError, match="--scheduler"):
        _collect(RunnerConfig("dask", 1, scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0), seeds=[0])


def test_a_failing_episode_is_recorded_and_the_others_finish():
    stats, results = _collect(RunnerConfig("process", 2), failing_episode, seeds=[1, 2, 3, 4])
    assert sorted(results) == [1, 2, 4]
    assert [f.seed for f in stats.failures] == [3]
    assert "seed 3 is broken on purpose" in stats.failures[0].error


def test_a_resumed_bench_runs_only_missing_seeds(tmp_path):
    path = tmp_path / "r.sqlite"
    config = RunnerConfig("process", 2)
    with open_results_db(path, IDENTITY) as db:
        first = bench("toy", seed_schedule(0, 4), config, db, episode_fn=toy_episode)
    assert first["episodes_run"] == 4 and first["episodes_resumed"] == 0
    with open_results_db(path, IDENTITY) as db:
        second = bench("toy", seed_schedule(0, 6), config, db, episode_fn=toy_episode)
        runs_by_seed = db.episode_runs()
    assert second["episodes_run"] == 2 and second["episodes_resumed"] == 4
    assert [e["seed"] for e in second["episodes"]] == list(range(6))
    assert runs_by_seed == {0: 1, 1: 1, 2: 1, 3: 1, 4: 2, 5: 2}
    assert without_wall_clock(second["episodes"][:4]) == without_wall_clock(first["episodes"])
    assert second["episodes_per_hour"] > 0
    assert second["workers"] == 2 and second["backend"] == "process"
    assert second["summary"]["fruits"] == 6
    with open_results_db(path, IDENTITY) as db:  # nothing missing: nothing runs, figures still there
        third = bench("toy", seed_schedule(0, 6), config, db, episode_fn=toy_episode)
    assert third["episodes_run"] == 0 and third["episodes_per_hour"] > 0
