"""Scaling of the bench runner itself: a fixed CPU-bound pybullet episode on 1 and 2 workers.

This isolates the runner (process start-up, pickling, result hand-off, the parent's SQLite commits)
from the workcell's episodes: each "episode" drops a pile of spheres in a fresh DIRECT client for a
fixed number of steps. On an idle 2-core machine the 2-worker pool should come close to 2x.

    python -m benchmarks.bench_runner_scaling [--episodes 12] [--bodies 60] [--steps 1500] [--json PATH]
"""

from __future__ import annotations

import argparse
import functools
import os
import time

from benchmarks.bench_quiet import add_quiet_load_option, wait_if_asked
from workcell.bench.results_db import DbIdentity, open_results_db
from workcell.bench.runner import RunnerConfig, seed_schedule
from workcell.commands.bench import bench
from workcell.core.output import write_json


def pile_episode(scenario: str, seed: int, *, bodies: int = 60, steps: int = 1500) -> dict:
    """Drop ``bodies`` spheres on a plane and step ``steps`` times: a CPU-bound stand-in episode."""
    import numpy as np
    import pybullet as p

    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    client = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=client)
        p.createMultiBody(0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client), physicsClientId=client)
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=0.04, physicsClientId=client)
        for position in rng.uniform([-0.3, -0.3, 0.1], [0.3, 0.3, 1.5], size=(bodies, 3)):
            p.createMultiBody(0.2, shape, basePosition=position.tolist(), physicsClientId=client)
        for _ in range(steps):
            p.stepSimulation(physicsClientId=client)
    finally:
        p.disconnect(physicsClientId=client)
    wall_s = time.perf_counter() - started
    return {"seed": seed, "sim_time_s": steps / 240.0, "wall_time_s": wall_s, "fruits": [],
            "stage_wall_time_s": {"execution": wall_s}}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--bodies", type=int, default=60)
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--json", metavar="PATH")
    add_quiet_load_option(parser)
    args = parser.parse_args(argv)
    wait_if_asked(args)
    episode_fn = functools.partial(pile_episode, bodies=args.bodies, steps=args.steps)
    identity = DbIdentity("pile", "-", "benchmark")
    figures = {"load_average_1min_before": os.getloadavg()[0]}
    for workers in (1, 2):
        with open_results_db(":memory:", identity) as db:
            doc = bench("pile", seed_schedule(0, args.episodes), RunnerConfig("process", workers), db,
                        episode_fn=episode_fn)
        figures[f"episodes_per_hour_{workers}"] = doc["episodes_per_hour"]
        figures[f"wall_time_s_{workers}"] = doc["wall_time_s"]
        figures[f"episode_wall_time_s_mean_{workers}"] = sum(e["wall_time_s"] for e in doc["episodes"]) / args.episodes
    figures["speedup_2_over_1"] = figures["episodes_per_hour_2"] / figures["episodes_per_hour_1"]
    figures["load_average_1min_after"] = os.getloadavg()[0]
    for key, value in figures.items():
        print(f"{key:<34} {value:.3f}")
    write_json(args.json, {"benchmark": "bench_runner_scaling", "episodes": args.episodes, **figures})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
