"""Scene benchmark: time to build a scene with 60 fruit, and the physics step with 60 fruit on stems.

``python -m benchmarks.scene_perf [--seeds 10] [--steps 2000] [--json PATH]``

For each shipped scenario with ``fruit_count`` raised to 60: ``workcell.world.scene.build`` (ground, orchard,
fruit, stems, bins and the robot) is timed per seed on a fresh DIRECT client; then the physics step
(``Simulation.step``: ``stepSimulation`` plus the stem monitor hook that reads every stem's reaction)
is timed step by step over ``--steps`` steps in three states:

* ``settled``: after 3 s of simulation, the idle fruit asleep (Bullet deactivation), the usual state
  while the arm works on one fruit;
* ``swaying``: every fruit pushed sideways first, so all 60 swing on their stems and stay awake;
* the same two without the robot, to separate the scene's cost from the arm's.

Goals (issue 3): build <= 1 s, step <= 300 us median on one core. The process is pinned to one CPU
where the OS allows; the machine's load average is printed beside the figures (timings are noisy on
a shared machine).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import tomllib

import numpy as np
import pybullet as p

from benchmarks.bench_quiet import wait_for_quiet
from scenarios import shipped_names, shipped_path
from workcell.core.output import write_json
from workcell.core.scenario import scenario_from_dict
from workcell.core.sim import connect
from workcell.world.scene import build

FRUIT = 60


def _scenario_with(name: str, fruit: int):
    data = tomllib.loads(shipped_path(name).read_text())
    data["orchard"]["fruit_count"] = fruit
    return scenario_from_dict(data, source=f"{name} ({fruit} fruit)")


def _time_steps(scene, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Wall and CPU (this thread) time of each step: CPU time is what the step costs on one core when
    other processes preempt it on a shared machine."""
    wall, cpu = np.empty(steps), np.empty(steps)
    clock, cpu_clock = time.perf_counter, time.thread_time
    for i in range(steps):
        t0, c0 = clock(), cpu_clock()
        scene.sim.step()
        wall[i], cpu[i] = clock() - t0, cpu_clock() - c0
    return wall, cpu


def _push_all(scene) -> None:
    """A sideways shove to every fruit so that all of them sway (and stay awake) while timed."""
    for k, fruit in enumerate(scene.fruits):
        fruit.wake()
        direction = (0.0, 0.4 if k % 2 else -0.4, 0.0)
        p.applyExternalForce(fruit.body_id, -1, direction, tuple(fruit.position_m()), p.WORLD_FRAME,
                             physicsClientId=scene.client)


def bench_scenario(name: str, seeds: int, steps: int) -> dict:
    scenario = _scenario_with(name, FRUIT)
    build_s, build_cpu_s = [], []
    for seed in range(seeds):
        client = connect()
        t0, c0 = time.perf_counter(), time.process_time()
        build(client, scenario, np.random.default_rng(seed), seed=seed)
        build_s.append(time.perf_counter() - t0)
        build_cpu_s.append(time.process_time() - c0)
        p.disconnect(physicsClientId=client)
    result = {"scenario": name, "fruit": FRUIT, "build_s": build_s, "build_s_median": float(np.median(build_s)),
              "build_s_max": float(np.max(build_s)), "build_cpu_s_median": float(np.median(build_cpu_s))}
    for robot in (True, False):
        client = connect()
        scene = build(client, scenario, np.random.default_rng(0), seed=0, with_robot=robot)
        scene.sim.run_for(3.0)
        settled, settled_cpu = _time_steps(scene, steps)
        _push_all(scene)
        scene.sim.step()
        swaying, swaying_cpu = _time_steps(scene, steps // 4)
        still_attached = sum(f.attached for f in scene.fruits)
        hook = scene.monitor
        t0 = time.perf_counter()
        for _ in range(200):
            hook(scene.sim)
        hook_us = (time.perf_counter() - t0) / 200 * 1e6
        p.disconnect(physicsClientId=client)
        key = "with_robot" if robot else "without_robot"
        result[key] = {
            "step_us_median_settled": float(np.median(settled) * 1e6),
            "step_us_p90_settled": float(np.percentile(settled, 90) * 1e6),
            "step_us_median_swaying": float(np.median(swaying) * 1e6),
            "step_cpu_us_median_settled": float(np.median(settled_cpu) * 1e6),
            "step_cpu_us_median_swaying": float(np.median(swaying_cpu) * 1e6),
            "stem_hook_us": hook_us,
            "fruit_attached_after": still_attached,
        }
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--json", metavar="PATH")
    parser.add_argument("--max-load", type=float, default=1.5, help="wait (up to 2 min) for a load below this")
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
        except OSError:
            pass
    load = wait_for_quiet(args.max_load, 120.0)
    results = [bench_scenario(name, args.seeds, args.steps) for name in shipped_names()]
    load_after = os.getloadavg()[0]
    for r in results:
        sys.stdout.write(
            f"{r['scenario']:7s} {FRUIT} fruit: build median {r['build_s_median']:.3f} s wall (max {r['build_s_max']:.3f}),"
            f" {r['build_cpu_s_median']:.3f} s CPU  (goal <= 1 s)\n")
        for key in ("with_robot", "without_robot"):
            s = r[key]
            sys.stdout.write(
                f"   step {key:13s}: settled median {s['step_us_median_settled']:5.0f} us wall,"
                f" {s['step_cpu_us_median_settled']:5.0f} us CPU; all swaying {s['step_us_median_swaying']:5.0f} us wall,"
                f" {s['step_cpu_us_median_swaying']:5.0f} us CPU; stem hook {s['stem_hook_us']:.0f} us"
                f"  (goal <= 300 us median)\n")
    sys.stdout.write(f"load average {load:.2f} before, {load_after:.2f} after (2 cores shared)\n")
    write_json(args.json, {"results": results, "load_average_before": load, "load_average_after": load_after})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
