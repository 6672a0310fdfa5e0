"""Physics step benchmark: CPU time of one ``Simulation.step`` at rest and with the hand working a fruit.

``python -m benchmarks.physics_step [--scenario NAME ...] [--seed 0] [--solver-iterations N] [--json PATH]``

For each shipped scenario (its own ``fruit_count`` and ``[physics]``), one scene is built on a DIRECT
client and the step is timed in four phases of one scripted run:

* ``rest``: after 3 s of simulation, the robot at its start pose, the idle fruit asleep;
* ``approach``: the arm driven (position control) to a pre-grasp pose 12 cm in front of the fruit
  nearest the platform, then slowly onto it: the hand moves through the canopy's edge;
* ``close``: the hand closes (configuration 1, 10 N) on whatever it reached, with contacts active
  (timed between steps, so the hand's own checks in ``close`` count too);
* ``pull``: the arm drawn back to the pre-grasp pose, loading the stem (it may break).

``--solver-iterations`` overrides the scenarios' ``[physics] solver_iterations`` to price that knob (it
changes the contact physics: fewer iterations are only acceptable if grasp outcomes stay the same).

The times are CPU seconds of this thread (``time.thread_time``) around each ``Simulation.step``
(``stepSimulation`` plus the hooks: stem monitor, hand actuation), reported as median and 90th
percentile per phase, and separately for ``stepSimulation`` alone at rest. The process pins itself to
one CPU where the OS allows; CPU time is what a step costs on one core even when other processes
preempt it, but caches and memory bandwidth are shared, so figures on a loaded machine are noisy: the
load average is printed beside them.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
import tomllib

import numpy as np
import pybullet as p

from scenarios import shipped_names, shipped_path
from workcell.core.output import write_json
from workcell.core.scenario import scenario_from_dict
from workcell.core.sim import connect
from workcell.world.scene import Scene, build

SETTLE_S = 3.0
REST_STEPS = 1200
PRE_GRASP_OFFSET_M = 0.12
TCP_ALONG_PLUS_X = (0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))  # tcp z (approach) = world +x
GRIP_FORCE_N = 10.0


class _Timer:
    """Per-step CPU time, from a hook called after every ``Simulation.step``: the time between two calls
    is one step (``stepSimulation``, the other hooks, and whatever the caller checks between steps, as
    the hand's ``close`` does)."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.phases: dict[str, list[float]] = {}
        self._phase: list[float] | None = None
        self._last = 0.0
        scene.sim.add_hook(self._tick)

    def _tick(self, sim: object) -> None:
        now = time.thread_time()
        if self._phase is not None:
            self._phase.append(now - self._last)
        self._last = now

    def phase(self, name: str) -> None:
        """Steps from now on count for ``name`` (the first one after the switch starts the clock)."""
        self._phase = None
        self._last = time.thread_time()
        self._phase = self.phases.setdefault(name, [])

    def run(self, name: str, duration_s: float) -> None:
        self.phase(name)
        self.scene.sim.run_for(duration_s)

    def summary(self) -> dict[str, dict[str, float]]:
        return {name: {"steps": len(t), "cpu_us_median": float(np.median(t) * 1e6),
                       "cpu_us_p90": float(np.percentile(t, 90) * 1e6), "cpu_us_mean": float(np.mean(t) * 1e6)}
                for name, t in self.phases.items() if t and name != "untimed"}


def _arm_q_for(scene: Scene, position_m: np.ndarray) -> np.ndarray:
    """pybullet's damped-least-squares IK for the TCP at ``position_m`` pointing along +x (arm q only)."""
    robot = scene.robot
    movable = [i.jointIndex for i in robot.joint_infos if i.jointType in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC)]
    solution = p.calculateInverseKinematics(
        robot.body_id, robot.link_index(robot.spec.tcp_link), position_m.tolist(), TCP_ALONG_PLUS_X,
        maxNumIterations=200, residualThreshold=1e-4, physicsClientId=scene.client)
    by_joint = dict(zip(movable, solution, strict=True))
    return np.clip([by_joint[j] for j in robot.arm_joint_indices], robot.arm_lower, robot.arm_upper)


def _stepsimulation_only_us(client: int, steps: int) -> float:
    c0 = time.thread_time()
    for _ in range(steps):
        p.stepSimulation(physicsClientId=client)
    return (time.thread_time() - c0) / steps * 1e6


def bench_scenario(name: str, seed: int, solver_iterations: int | None = None) -> dict:
    data = tomllib.loads(shipped_path(name).read_text())
    if solver_iterations is not None:
        data["physics"]["solver_iterations"] = solver_iterations
    scenario = scenario_from_dict(data, source=str(shipped_path(name)))
    client = connect()
    try:
        scene = build(client, scenario, np.random.default_rng(seed), seed=seed)
        timer = _Timer(scene)
        scene.sim.run_for(SETTLE_S)
        timer.run("rest", REST_STEPS * scene.sim.time_step_s)
        timer.phase("untimed")
        raw_rest_us = _stepsimulation_only_us(client, REST_STEPS)  # no hooks; the arm holds still
        robot = scene.robot
        base = robot.base_position_m
        target = min(scene.fruits, key=lambda f: float(np.linalg.norm((f.position_m() - base)[:2])))
        centre = target.position_m()
        pre_grasp = centre - (PRE_GRASP_OFFSET_M, 0.0, 0.0)
        timer.phase("preshape")
        robot.hand.preshape(1, scene.sim)
        robot.command_arm_q(_arm_q_for(scene, pre_grasp))
        timer.run("approach", 2.5)
        robot.command_arm_q(_arm_q_for(scene, centre), max_velocity=0.3)
        timer.run("approach", 1.5)
        timer.phase("close")
        grasp = robot.hand.close(GRIP_FORCE_N, scene.sim, timeout_s=1.5)
        timer.run("close", 0.5)  # holding
        robot.command_arm_q(_arm_q_for(scene, pre_grasp), max_velocity=0.3)
        timer.run("pull", 1.5)
        tcp_error_m = float(np.linalg.norm(robot.tcp_pose().position_m - pre_grasp))
        return {"scenario": name, "seed": seed, "fruit": len(scene.fruits),
                "solver_iterations": scenario.physics.solver_iterations,
                "stepsimulation_only_rest_cpu_us": raw_rest_us, "phases": timer.summary(),
                "target_fruit": target.id, "grasp_settled": grasp.settled,
                "hand_contacts_on_target": len(robot.hand.contacts(target.body_id)), "target_attached_after": target.attached,
                "fruit_attached_after": sum(f.attached for f in scene.fruits),
                "tcp_error_after_pull_m": tcp_error_m}
    finally:
        p.disconnect(physicsClientId=client)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", choices=shipped_names(), help="default: all shipped")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--solver-iterations", type=int, help="override [physics] solver_iterations")
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        try:
            os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[-1]})
        except OSError:
            pass
    load = os.getloadavg()[0]
    results = [bench_scenario(name, args.seed, args.solver_iterations) for name in (args.scenario or shipped_names())]
    load_after = os.getloadavg()[0]
    for r in results:
        sys.stdout.write(f"{r['scenario']:7s} seed {r['seed']}, {r['fruit']} fruit, {r['solver_iterations']} solver "
                         f"iterations; stepSimulation alone at rest {r['stepsimulation_only_rest_cpu_us']:.0f} us CPU\n")
        for phase, s in r["phases"].items():
            sys.stdout.write(f"   {phase:9s} {s['steps']:5d} steps: median {s['cpu_us_median']:5.0f} us, "
                             f"p90 {s['cpu_us_p90']:5.0f} us, mean {s['cpu_us_mean']:5.0f} us CPU per step\n")
        sys.stdout.write(f"   target {r['target_fruit']}: {r['hand_contacts_on_target']} phalanges on it, attached after the pull: "
                         f"{r['target_attached_after']}; "
                         f"{r['fruit_attached_after']}/{r['fruit']} fruit attached\n")
    sys.stdout.write(f"load average {load:.2f} before, {load_after:.2f} after (2 cores shared)\n")
    write_json(args.json, {"results": results, "load_average_before": load, "load_average_after": load_after})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
