"""Reach-query planning benchmark on every shipped scenario (issue 6's must-show figures).

``python -m benchmarks.planning_reach [--queries 100] [--planners RRTConnect,RRT*,PRM,KPIECE1,BIT*]
[--time-limit 1] [--goals K] [--quiet-load L] [--json PATH]`` runs ``workcell plan-bench``'s query set per scenario and prints, per
planner: solved fraction, median / p90 query time (building the goal set, planning, simplification and the
5 mm re-check included),
median collision checks, and the same times as CPU time of this process (what one quiet core would take;
wall time on a shared machine includes waiting for a core). Timings depend on machine load.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from benchmarks.bench_quiet import add_quiet_load_option, wait_if_asked
from workcell.bench.reach import reach_benchmark


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=100)
    parser.add_argument("--planners", default="RRTConnect,RRT*,PRM,KPIECE1,BIT*")
    parser.add_argument("--time-limit", type=float, default=1.0)
    parser.add_argument("--scenarios", default="apple,citrus")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sim-world", action="store_true",
                        help="check in the simulated world itself (the old way) instead of a planning world")
    parser.add_argument("--goals", type=int, default=None,
                        help="goals per query (the query's goal + other lift heights); 1 = the query's goal alone")
    parser.add_argument("--json", default=None)
    add_quiet_load_option(parser)
    args = parser.parse_args(argv)
    wait_if_asked(args)
    planners = [name.strip() for name in args.planners.split(",")]
    figures = {}
    for scenario in args.scenarios.split(","):
        doc, _, _, total = reach_benchmark(scenario, args.queries, planners, args.time_limit, args.seed,
                                              planning_world=not args.sim_world, max_goals=args.goals)
        figures[scenario] = {}
        for name, s in doc["planners"].items():
            checks = [r["validity_checks"] for r in s["runs"]]
            row = {"queries": s["queries"], "solved": s["solved"], "solved_fraction": s["solved_fraction"],
                   "verified": s["verified"], "time_s_median": s["time_s_median"], "time_s_p90": s["time_s_p90"],
                   "checks_median": float(np.median(checks)) if checks else float("nan"),
                   "failures": s["failures"]}
            figures[scenario][name] = row
            for key in ("solved_within_limit", "solved_within_limit_cpu", "cpu_time_s_median", "cpu_time_s_p90"):
                row[key] = s[key]
            sys.stdout.write(f"{scenario:7s} {name:10s} solved {s['solved']:3d}/{s['queries']:3d} "
                             f"({s['solved_within_limit']:3d} within {args.time_limit:g} s) "
                             f"median {s['time_s_median'] * 1e3:7.1f} ms  p90 {s['time_s_p90'] * 1e3:7.1f} ms  "
                             f"checks median {row['checks_median']:6.0f}  CPU median {s['cpu_time_s_median'] * 1e3:6.1f} ms "
                             f"p90 {s['cpu_time_s_p90'] * 1e3:6.1f} ms ({s['solved_within_limit_cpu']} within the limit)  "
                             f"failures {s['failures']}\n")
        sys.stdout.write(f"{scenario}: {total:.1f} s in all\n")
        sys.stdout.flush()
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(figures, handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
