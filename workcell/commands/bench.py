"""``workcell bench SCENARIO``: many seeded episodes in parallel, resumable results, a report.

Seeds ``--seed .. --seed + --episodes - 1`` run on ``--workers`` processes (or a Dask cluster). With
``--db PATH`` every finished episode is committed to SQLite at once, so a killed bench started again
with the same arguments runs only the missing seeds. The JSON has the ``run`` fields plus
``workers``, ``backend``, ``episodes_per_hour`` and the recorded bench ``runs``.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import logging
import sys
import time
from pathlib import Path
from typing import Any

from workcell import __version__
from workcell.bench.results_db import DbIdentity, ResultsDb, RunStats, open_results_db
from workcell.bench.runner import RunnerConfig, run_seeds, scenario_episode, seed_schedule
from workcell.core.errors import InputError
from workcell.core.output import write_json
from workcell.core.progress import progress_enabled
from workcell.referee.metrics import summarize

log = logging.getLogger(__name__)


def scenario_identity(scenario: str) -> DbIdentity:
    """Name (or resolved path) and SHA-256 of the scenario file: what a results DB belongs to."""
    from scenarios import shipped_path

    shipped = shipped_path(scenario) if "/" not in scenario and not scenario.endswith(".toml") else None
    if shipped is not None:
        name, file = scenario, shipped
    else:
        file = Path(scenario)
        if not file.is_file():
            raise InputError(scenario, None, "no such shipped scenario or scenario file")
        name = str(file.resolve())
    digest = hashlib.sha256(file.read_bytes()).hexdigest()
    return DbIdentity(scenario=name, scenario_digest=digest, workcell_version=__version__)


def _validate_scenario(scenario: str):
    """Load the scenario once in the parent, so a bad file is an exit-2 error before any worker starts."""
    from workcell.core.scenario import load_scenario

    return load_scenario(scenario)


def _episodes_per_hour(runs: list[RunStats], this_run: int) -> float | None:
    """This invocation's throughput; when it ran nothing (all seeds stored), that of the stored runs."""
    current = [r for r in runs if r.run_id == this_run and r.episodes > 0]
    chosen = current or [r for r in runs if r.episodes > 0]
    elapsed_s = sum(r.elapsed_s for r in chosen)
    return 3600.0 * sum(r.episodes for r in chosen) / elapsed_s if elapsed_s > 0 else None


def _run_rows(runs: list[RunStats]) -> list[dict[str, Any]]:
    return [
        {
            "run_id": r.run_id,
            "backend": r.backend,
            "workers": r.workers,
            "episodes": r.episodes,
            "elapsed_s": r.elapsed_s,
            "episodes_per_hour": 3600.0 * r.episodes / r.elapsed_s if r.elapsed_s > 0 else None,
        }
        for r in runs
    ]


def bench(
    scenario: str,
    seeds: list[int],
    config: RunnerConfig,
    db: ResultsDb,
    *,
    episode_fn=scenario_episode,
    show_progress: bool = False,
) -> dict[str, Any]:
    """Run the missing seeds into ``db`` and return the bench document (library entry point)."""
    missing = db.missing_seeds(seeds)
    log.info("%d of %d seeds already stored; running %d", len(seeds) - len(missing), len(seeds), len(missing))
    run_id = db.start_run(config.backend, config.workers)
    bar = None
    if show_progress:
        from tqdm import tqdm

        bar = tqdm(total=len(seeds), initial=len(seeds) - len(missing), desc="episodes", unit="ep",
                   file=sys.stderr, dynamic_ncols=True, leave=False)

    def on_result(document: dict[str, Any]) -> None:
        db.add_episode(document)
        if bar is not None:
            bar.update(1)

    started = time.monotonic()
    try:
        stats = run_seeds(episode_fn, scenario, missing, config, on_result)
    finally:
        if bar is not None:
            bar.close()
    wall_s = time.monotonic() - started
    episodes = db.episodes(seeds)
    runs = db.runs()
    summary = summarize(episodes)
    episodes_per_hour = _episodes_per_hour(runs, run_id)
    summary["episodes_per_hour"] = episodes_per_hour
    return {
        "scenario": scenario,
        "workcell_version": __version__,
        "seeds": f"{seeds[0]}..{seeds[-1]}",
        "backend": config.backend,
        "workers": stats.workers or config.workers,
        "episodes_per_hour": episodes_per_hour,
        "episodes_run": stats.completed,
        "episodes_resumed": len(seeds) - len(missing),
        "wall_time_s": wall_s,
        "db": None if db.path == ":memory:" else db.path,
        "runs": _run_rows(runs),
        "failures": [{"seed": f.seed, "error": f.error} for f in stats.failures],
        "episodes": episodes,
        "summary": summary,
    }


def _print_summary(doc: dict[str, Any]) -> None:
    s = doc["summary"]
    rtf = s.get("realtime_factor")
    eph = doc.get("episodes_per_hour")
    rows = [
        ("episodes", f"{len(doc['episodes'])} ({doc['episodes_resumed']} from the database)"),
        ("fruits / picked", f"{s['fruits']} / {s['picked']} ({100 * s['success_rate']:.1f} %)"),
        ("cycle time median", "–" if s["cycle_time_s_median"] is None else f"{s['cycle_time_s_median']:.2f} s"),
        ("episodes per hour", "–" if eph is None else f"{eph:.1f} ({doc['backend']}, {doc['workers']} workers)"),
        ("realtime factor", "–" if rtf is None else f"{rtf:.1f}x per core"),
    ]
    if doc["failures"]:
        rows.append(("failed seeds", ", ".join(str(f["seed"]) for f in doc["failures"])))
    width = max(len(k) for k, _ in rows)
    sys.stderr.write("".join(f"{k:<{width}}  {v}\n" for k, v in rows))


def run(args: argparse.Namespace) -> int:
    config = RunnerConfig(backend=args.backend, workers=args.workers, scheduler=args.scheduler)
    seeds = seed_schedule(args.seed, args.episodes)
    identity = scenario_identity(args.scenario)
    world_model = args.world_model or _validate_scenario(args.scenario).episode.world_model
    # the two world models' results are different benchmarks: a database holds one of them
    identity = dataclasses.replace(identity, scenario=f"{identity.scenario} ({world_model} world model)")
    if args.report and Path(args.report).exists() and not Path(args.report).is_dir():
        raise InputError("--report", None, f"{args.report} exists and is not a directory")
    db_path = args.db if args.db else ":memory:"
    with open_results_db(db_path, identity) as db:
        document = bench(args.scenario, seeds, config, db, show_progress=progress_enabled(),
                         episode_fn=functools.partial(scenario_episode, world_model=world_model))
    write_json(args.json, document)
    if args.report:
        from workcell.bench.report import write_report

        path = write_report(args.report, document)
        sys.stderr.write(f"report: {path}\n")
    _print_summary(document)
    return 1 if document["failures"] else 0
