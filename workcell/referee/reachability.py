"""The referee's own verdict on whether a fruit can be reached, from the exact geometry.

A fruit is reachable when some pre-grasp pose in front of it has a verified, collision-free IK solution
whose straight line to the grasp is collision-free with the hand preshaped for some configuration. The
test uses the truth: the fruit's true centre and radius, a copy of the true wood, fruit, ground and
bins (:class:`workcell.world.planning_world.PlanningWorld`), IK on the planner's twin. It shares with the
robot only the hand's geometry (the approach and grasp poses of :mod:`workcell.robot.grasp_poses`) and
the planning library, not its reach skill, its perception or its settings: a robot that skips or fails
a fruit the referee can reach scores a failure.

What the referee tries, most open first: the 25 directions of a ring template (straight from the arm's
shoulder, and rings tilted 25, 45 and 65 degrees from it, eight around), three hand rolls (0, +-60 deg)
and the six configurations; the straight line may brush other hanging fruit aside (within
``NEIGHBOUR_ALLOWANCE_M``), never wood. The same rules as the robot's by design, so that a reachable
verdict means the robot's hand could do it.
"""

from __future__ import annotations

import math

import numpy as np

from perception.free_space import approach_directions
from planning.checker_model import TargetAllowance
from planning.ik import solve_ik
from planning.pybullet_checker import CollisionChecker
from workcell.robot.configurations import CONFIGURATIONS
from workcell.robot.grasp_poses import approach_poses, grasp_pose
from workcell.world.fruit import Fruit
from workcell.world.planning_world import PlanningWorld

STANDOFF_M = 0.085
"""The pre-grasp TCP stands this far beyond the fruit's surface (the open hand's reach)."""
LINE_STEPS = 6
"""Waypoints of the straight line from the pre-grasp pose to the grasp, each a verified IK solution."""
ROLLS_RAD = (0.0, math.radians(60.0), math.radians(-60.0))
NEIGHBOUR_ALLOWANCE_M = 0.12
"""Hanging fruit whose centres lie this close to the target's may be touched on the straight line."""
TARGET_ALLOWANCE_M = 0.10
"""The target may be touched while the TCP is this close to its surface."""
RANDOM_IK_SEEDS = 4


def reachable(world: PlanningWorld, robot, fruit: Fruit, others: list[Fruit], rng: np.random.Generator) -> bool:
    """The referee's verdict for ``fruit`` (see the module docstring); ``others``: the other fruit on stems."""
    centre = fruit.position_m()
    radius = fruit.traits.bounding_radius_m
    neighbours = tuple(f.body_id for f in others if f.attached and f is not fruit
                       and float(np.linalg.norm(f.position_m() - centre)) < NEIGHBOUR_ALLOWANCE_M)
    target = TargetAllowance(fruit.body_id, tuple(centre), radius + TARGET_ALLOWANCE_M)
    shoulder = robot.link_pose("shoulder_link").position_m
    seeds = [np.asarray(q, dtype=float) for q in robot.spec.keyframes.values()]
    checker = CollisionChecker(robot.client, robot, None, allowed_body_ids=neighbours, target=target, world=world)
    try:
        with checker.session():
            for roll in ROLLS_RAD:
                for _, direction in approach_directions(centre, shoulder):
                    poses = approach_poses("", centre, direction, radius + STANDOFF_M, roll_rad=roll)
                    pre = poses.pre_grasp
                    if not solve_ik(checker, pre.position_m, pre.quaternion_xyzw, seeds, rng, lambda q: True,
                                    random_seeds=RANDOM_IK_SEEDS, stop_after=1).ok:
                        continue  # out of the arm's reach whatever the hand's shape
                    for configuration in CONFIGURATIONS:
                        checker.set_hand_q(robot.hand.preshape_q(configuration))
                        if _line_is_open(checker, poses, configuration, centre, 2 * radius, seeds, rng):
                            return True
    finally:
        checker.close()
    return False


def _line_is_open(checker: CollisionChecker, poses, configuration: int, centre: np.ndarray, diameter_m: float,
                  seeds: list[np.ndarray], rng: np.random.Generator) -> bool:
    pre = poses.pre_grasp
    res = solve_ik(checker, pre.position_m, pre.quaternion_xyzw, seeds, rng, checker.is_valid,
                   random_seeds=RANDOM_IK_SEEDS, stop_after=1)
    if not res.ok:
        return False
    grasp = grasp_pose(configuration, centre, diameter_m, poses.grasp.quaternion_xyzw)
    q = res.q
    for k in range(1, LINE_STEPS + 1):
        s = k / LINE_STEPS
        position = (1 - s) * pre.position_m + s * grasp.position_m
        step = solve_ik(checker, position, grasp.quaternion_xyzw, [q], rng, checker.is_valid, random_seeds=0,
                        stop_after=1)
        if not step.ok or np.max(np.abs(step.q - q)[1:]) > 0.5:
            return False
        q = step.q
    return True
