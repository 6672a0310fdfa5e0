"""``workcell plan-bench SCENARIO``: OMPL planners on random reach queries to pre-grasp poses of fruit.

The query generator uses the scene's ground-truth fruit positions (a benchmark poses queries; it is not
perception). A query: from the arm's current configuration (the "ready" keyframe, then the previous
query's goal, as when the arm goes from fruit to fruit) to an IK goal whose TCP stands 8-10 cm in front
of a fruit on the free side (TCP z along +x into the canopy, hand as in "ready"). The goal is the
verified IK solution nearest the "ready" posture at the fruit's height (the episode's working posture
family, as ``workcell.pick.Mover`` asks for it); solutions that wind a joint more than a half turn away
from "ready" (another elbow or wrist branch) are rejected. Fruit that have no such collision-free IK goal
are out of reach and are not counted as queries. Every solved path is re-checked at 5 mm TCP
resolution (in the planning world: against the inflated obstacles).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from workcell.errors import InputError

log = logging.getLogger(__name__)

STANDOFF_M = (0.08, 0.10)
"""Pre-grasp distance from the fruit's surface along the approach axis."""
CLEARANCE_M = 0.01
"""The planning world's obstacle inflation (``workcell.planning_world``): planned states keep 1 cm."""
WINDOW_RAD = math.pi
"""Multi-turn wrist joints are sampled within a half turn beyond start and goal."""
VERIFY_STEP_M = 0.005
BRANCH_LIMIT_RAD = math.pi
"""A goal joint farther than this from the "ready" posture is on another IK branch (rejected)."""


@dataclass(frozen=True)
class ReachQuery:
    index: int
    fruit_id: str
    start_q: np.ndarray
    goal_q: np.ndarray
    pregrasp_position_m: np.ndarray


def iteration_budget(planner: str) -> int | None:
    """The deterministic iteration budget for planners that stop at their first solution (RRTConnect, RRT);
    None (stop on the time limit) for the others: anytime planners would use a whole budget, KPIECE1 and
    PRM need far more checks per iteration, and PRM cannot stop on a count at all (its second thread)."""
    from planning.ompl_planner import DEFAULT_MAX_ITERATIONS, PLANNERS

    info = PLANNERS[planner]
    return DEFAULT_MAX_ITERATIONS if planner in ("RRTConnect", "RRT") and not info.threaded else None


def generate_queries(scene, checker, count: int, rng: np.random.Generator, max_attempts_factor: int = 6):
    """Up to ``count`` reach queries to fruit with a verified IK goal; (queries, fruit tried)."""
    from planning.ik import solve_ik

    robot = scene.robot
    ready = np.asarray(robot.spec.keyframes["ready"], dtype=float)
    ready_tcp, quat = checker.tcp_pose(ready)
    approach = np.array([1.0, 0.0, 0.0])
    queries: list[ReachQuery] = []
    start = ready
    tried = 0
    fruits = list(scene.fruits)
    while len(queries) < count and tried < max_attempts_factor * count and fruits:
        fruit = fruits[int(rng.integers(len(fruits)))]
        tried += 1
        centre = fruit.position_m()
        standoff = float(rng.uniform(*STANDOFF_M))
        target = centre - approach * (0.5 * fruit.true_diameter_m + standoff)
        at_height = ready.copy()  # "ready" with the lift carrying the TCP to the fruit's height
        at_height[0] = np.clip(ready[0] + target[2] - ready_tcp[2], checker.lower[0], checker.upper[0])
        ik = solve_ik(checker, target, quat, [at_height, ready, start], rng, checker.is_valid, random_seeds=6)
        if not ik.ok or np.max(np.abs(ik.q - ready)[1:]) > BRANCH_LIMIT_RAD:
            continue
        queries.append(ReachQuery(len(queries), fruit.id, start.copy(), ik.q, target))
        start = ik.q
    return queries, tried


def reach_benchmark(scenario_name: str, queries: int, planners: list[str], time_limit_s: float, seed: int, *,
                    planning_world: bool = True, clearance_m: float = CLEARANCE_M):
    """Run the benchmark; returns (summary document, benchlog PlannerRuns list, setup text, total time).

    ``planning_world``: check collisions in a separate planning world with obstacles inflated by
    ``clearance_m`` (the default); False checks in the simulated world itself (no clearance, 1 cm step).
    """
    import pybullet as p

    from planning import CollisionChecker, plan, recheck_path_tcp
    from planning.benchlog import PlannerRuns, status_index
    from workcell.planning_world import PlanningWorld
    from workcell.robot import disabled_collision_pairs
    from workcell.scenario import load_scenario
    from workcell.scene import build
    from workcell.sim import connect

    scenario = load_scenario(scenario_name)
    started = time.perf_counter()
    client = connect()
    try:
        rng = np.random.default_rng(seed)
        scene = build(client, scenario, rng, seed=seed)
        robot = scene.robot
        obstacles = tuple(scene.obstacle_body_ids()) + tuple(scene.fruit_body_ids())
        world = PlanningWorld.from_scene(scene, clearance_m) if planning_world else None
        checker = CollisionChecker(client, robot, obstacles, disabled_collision_pairs(robot.spec.srdf_path),
                                   world=world)
        options = checker.plan_options(None, WINDOW_RAD, VERIFY_STEP_M)
        motion_step_m = options["motion_step_m"]
        with checker.session():
            query_list, tried = generate_queries(scene, checker, queries, rng)
            results = {}
            runs = []
            for name in planners:
                per = []
                bench_runs = PlannerRuns(name=name.replace("*", "star"), settings={
                    "motion_step_m": repr(motion_step_m), "clearance_m": repr(checker.clearance_m), "window_rad": repr(WINDOW_RAD),
                    "time_limit_s": repr(time_limit_s), "simplify": "fast",
                    "max_iterations": repr(iteration_budget(name))})
                for q in query_list:
                    cpu0 = time.process_time()
                    r = plan(q.start_q, q.goal_q, checker.is_valid, checker.lower, checker.upper, planner=name,
                             time_limit_s=time_limit_s, max_iterations=iteration_budget(name), simplify=True,
                             seed=seed * 100003 + q.index, **options)
                    cpu_s = time.process_time() - cpu0
                    # plan() re-checked the path (5 mm TCP steps, no margin); an independent count here
                    verified, verify_checks = False, 0
                    if r.ok:
                        check = recheck_path_tcp(r.path_q, checker.is_valid_exact, checker.tcp_position_m,
                                                 VERIFY_STEP_M)
                        verified, verify_checks = check.ok, check.checks
                    per.append((q, r, verified, cpu_s))
                    bench_runs.runs.append({
                        "time": r.planning_time_s - r.simplify_time_s, "simplification time": r.simplify_time_s,
                        "solved": r.ok, "status": status_index(r.status),
                        "solution length": r.raw_path_length if r.ok else None,
                        "simplified solution length": r.path_length if r.ok else None,
                        "solution segments": len(r.path_q) - 1 if r.ok else None,
                        "valid segment fraction": None, "collision checks": r.validity_checks,
                        "verified": verified, "verify checks": verify_checks, "query": q.index,
                    })
                results[name] = per
                runs.append(bench_runs)
        checker.close()
        if world is not None:
            world.close()
        p.resetSimulation(physicsClientId=client)
    finally:
        p.disconnect(physicsClientId=client)
    total = time.perf_counter() - started

    def summary(per):
        times = np.array([r.planning_time_s for _, r, _, _ in per if r.ok])
        cpu = np.array([c for _, r, _, c in per if r.ok])
        lengths = np.array([r.path_length for _, r, _, _ in per if r.ok])
        solved = sum(1 for _, r, _, _ in per if r.ok)
        failures: dict[str, int] = {}
        for _, r, _, _ in per:
            if not r.ok:
                failures[r.failure.value] = failures.get(r.failure.value, 0) + 1
        return {
            "queries": len(per), "solved": solved,
            "solved_fraction": solved / len(per) if per else float("nan"),
            "verified": sum(1 for _, r, v, _ in per if r.ok and v),
            "solved_within_limit": int(np.sum(times <= time_limit_s)),
            "time_s_median": float(np.median(times)) if len(times) else float("nan"),
            "time_s_p90": float(np.percentile(times, 90)) if len(times) else float("nan"),
            "time_s_max": float(times.max()) if len(times) else float("nan"),
            "cpu_time_s_median": float(np.median(cpu)) if len(cpu) else float("nan"),
            "cpu_time_s_p90": float(np.percentile(cpu, 90)) if len(cpu) else float("nan"),
            "solved_within_limit_cpu": int(np.sum(cpu <= time_limit_s)),
            "path_length_median": float(np.median(lengths)) if len(lengths) else float("nan"),
            "failures": failures,
            "runs": [{"query": q.index, "fruit_id": q.fruit_id, "ok": r.ok, "verified": v,
                      "failure": None if r.ok else r.failure.value, "time_s": r.planning_time_s,
                      "simplify_time_s": r.simplify_time_s, "path_length": r.path_length if r.ok else None,
                      "cpu_time_s": c, "validity_checks": r.validity_checks, "iterations": r.iterations,
                      "status": r.status} for q, r, v, c in per],
        }

    per_planner = {name: summary(per) for name, per in results.items()}
    first = per_planner[planners[0]]
    doc = {
        "scenario": scenario.name, "seed": seed, "time_limit_s": time_limit_s,
        "queries": first["queries"], "solved": first["solved"], "time_s_median": first["time_s_median"],
        "time_s_p90": first["time_s_p90"], "path_length_median": first["path_length_median"],
        "fruit_tried": tried, "planners": per_planner,
        "settings": {"motion_step_m": motion_step_m, "window_rad": WINDOW_RAD, "planning_world": planning_world,
                     "clearance_m": clearance_m if planning_world else 0.0, "verify_step_m": VERIFY_STEP_M,
                     "standoff_m": list(STANDOFF_M)},
        "total_time_s": total,
    }
    setup = (f"workcell plan-bench {scenario.name} --queries {queries} --seed {seed}: reach queries to "
             f"pre-grasp poses 8-10 cm in front of fruit; 7-dof lift + UR5e-class arm; motion step "
             f"{motion_step_m} m of robot-point travel in the lever-arm metric, paths re-checked at {VERIFY_STEP_M} m TCP steps")
    return doc, runs, setup, total


def run(args) -> int:
    import sys

    from ompl import util as _ou  # noqa: F401  (fail early if OMPL is missing)

    from planning import canonical_planner_name
    from planning.benchlog import write_log
    from workcell.output import write_json

    names = []
    for name in args.planners:
        canonical = canonical_planner_name(name)
        if canonical is None:
            from planning import planner_names

            raise InputError("--planners", None, f"unknown planner {name!r}; choose from {', '.join(planner_names())}")
        names.append(canonical)
    doc, runs, setup, total = reach_benchmark(args.scenario, args.queries, names, args.time_limit, args.seed)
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
