"""Throughput of ``workcell bench``: episodes per hour with 1 and 2 workers, and the realtime factor.

For each shipped scenario it runs the same seeds with the process backend on 1 worker and on 2
workers (and, with ``--dask``, on a 2-worker Dask LocalCluster), then prints episodes per hour, the
2-over-1 speed-up (goal >= 1.7x on 2 cores), the realtime factor per core (goal >= 20x) and whether
Dask gave the same documents as the process pool. The load average before and after is printed
with the figures: timings on a shared machine are only as good as its quietest moment.

    python -m benchmarks.bench_throughput [--episodes 8] [--scenarios apple,citrus] [--dask]
                                          [--json out/bench_throughput.json]
"""

from __future__ import annotations

import argparse
import os
import sys

from benchmarks.bench_quiet import add_quiet_load_option, wait_if_asked
from scenarios import shipped_names
from workcell.bench.results_db import open_results_db
from workcell.bench.runner import RunnerConfig, seed_schedule
from workcell.commands.bench import bench, scenario_identity
from workcell.core.output import write_json
from workcell.referee.metrics import without_wall_clock


def measure(scenario: str, episodes: int, first_seed: int, config: RunnerConfig) -> dict:
    """One bench of ``episodes`` seeds into a throw-away in-memory database."""
    with open_results_db(":memory:", scenario_identity(scenario)) as db:
        return bench(scenario, seed_schedule(first_seed, episodes), config, db)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenarios", default=",".join(shipped_names()))
    parser.add_argument("--dask", action="store_true", help="also run a 2-worker Dask LocalCluster")
    parser.add_argument("--json", metavar="PATH")
    add_quiet_load_option(parser)
    args = parser.parse_args(argv)
    wait_if_asked(args)

    figures: dict[str, dict] = {}
    for scenario in [s for s in args.scenarios.split(",") if s]:
        load_before = os.getloadavg()
        one = measure(scenario, args.episodes, args.seed, RunnerConfig("process", 1))
        two = measure(scenario, args.episodes, args.seed, RunnerConfig("process", 2))
        load_after = os.getloadavg()
        same_1_2 = without_wall_clock(one["episodes"]) == without_wall_clock(two["episodes"])
        row = {
            "episodes": args.episodes,
            "episodes_per_hour_1_worker": one["episodes_per_hour"],
            "episodes_per_hour_2_workers": two["episodes_per_hour"],
            "speedup_2_over_1": two["episodes_per_hour"] / one["episodes_per_hour"],
            "realtime_factor_per_core": one["summary"]["realtime_factor"],
            "realtime_factor_per_core_2_workers": two["summary"]["realtime_factor"],
            "sim_time_s_per_episode": one["summary"]["sim_time_s"] / args.episodes,
            "wall_time_s_1_worker": one["wall_time_s"],
            "wall_time_s_2_workers": two["wall_time_s"],
            "identical_1_vs_2_workers": same_1_2,
            "failures": len(one["failures"]) + len(two["failures"]),
            "success_rate": one["summary"]["success_rate"],
            "load_average_1min_before_after": [load_before[0], load_after[0]],
        }
        if args.dask:
            dask = measure(scenario, args.episodes, args.seed, RunnerConfig("dask", 2))
            row["episodes_per_hour_dask_2_workers"] = dask["episodes_per_hour"]
            row["identical_dask_vs_process"] = without_wall_clock(dask["episodes"]) == without_wall_clock(
                two["episodes"]
            )
        figures[scenario] = row
        print(f"{scenario}: {args.episodes} episodes, load {load_before[0]:.2f} -> {load_after[0]:.2f}")
        for key, value in row.items():
            shown = f"{value:.2f}" if isinstance(value, float) else value
            print(f"  {key:<40} {shown}")
        sys.stdout.flush()
    write_json(args.json, {"benchmark": "bench_throughput", "cpu_count": os.cpu_count(), "scenarios": figures})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
