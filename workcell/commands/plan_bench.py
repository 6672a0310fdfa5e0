"""``workcell plan-bench``: OMPL planners on reach queries (:mod:`workcell.bench.reach`)."""

from __future__ import annotations

from workcell.bench.reach import reach_benchmark
from workcell.core.errors import InputError


def run(args) -> int:
    import sys

    from ompl import util as _ou  # noqa: F401  (fail early if OMPL is missing)

    from planning import canonical_planner_name
    from planning.benchlog import write_log
    from workcell.core.output import write_json

    names = []
    for name in args.planners:
        canonical = canonical_planner_name(name)
        if canonical is None:
            from planning import planner_names

            raise InputError("--planners", None, f"unknown planner {name!r}; choose from {', '.join(planner_names())}")
        names.append(canonical)
    doc, runs, setup, total = reach_benchmark(args.scenario, args.queries, names, args.time_limit, args.seed,
                                                world_model=args.world_model or "privileged")
    if args.log:
        from importlib.metadata import version

        write_log(args.log, f"reach_{doc['scenario']}", runs, seed=args.seed, time_limit_s=args.time_limit,
                  total_time_s=total, setup=setup, ompl_version=version("ompl"))
    for name, s in doc["planners"].items():
        sys.stderr.write(
            f"{name}: {s['solved']}/{s['queries']} solved ({s['verified']} verified), median "
            f"{s['time_s_median'] * 1000:.1f} ms, p90 {s['time_s_p90'] * 1000:.1f} ms\n")
    write_json(args.json, doc)
    return 0
