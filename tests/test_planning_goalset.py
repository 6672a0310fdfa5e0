"""Planning to a goal set: several goal configurations of one task, the path ends on one of them."""

from __future__ import annotations

import numpy as np
import pytest

from planning import PlanFailure, plan, recheck_path
from planning.goal_set import build_goal_set, lift_offsets_m
from tests.helpers.planning import Box, PointWorld, wall_with_gap


def pocket_world() -> PointWorld:
    """A closed ring of walls around (0.8, 0.8): a point inside is free but unreachable from outside."""
    ring = (Box((0.65, 0.65), (0.95, 0.7)), Box((0.65, 0.9), (0.95, 0.95)),
            Box((0.65, 0.65), (0.7, 0.95)), Box((0.9, 0.65), (0.95, 0.95)))
    return PointWorld(ring)


@pytest.mark.parametrize("name", ["RRTConnect", "RRT", "KPIECE1"])
def test_an_unreachable_first_goal_is_skipped_for_a_reachable_one(name):
    world = pocket_world()
    goals = np.array([[0.8, 0.8], [0.8, 0.2], [0.2, 0.8]])  # the first is inside the ring
    start = [0.1, 0.1]
    result = plan(start, goals, world.is_valid, world.lower, world.upper, planner=name, resolution=0.005,
                  seed=3, try_direct=False, time_limit_s=5.0)
    assert result.ok, (result.failure, result.reason)
    assert result.goals == 3
    assert result.goal_index in (1, 2)
    np.testing.assert_array_equal(result.path_q[-1], goals[result.goal_index])  # bit-exact end on that goal
    np.testing.assert_array_equal(result.goal_q, goals[result.goal_index])
    np.testing.assert_array_equal(result.path_q[0], start)
    assert recheck_path(result.path_q, world.is_valid, [1.0, 1.0], tcp_step_m=0.001).ok


def test_prm_plans_to_the_first_valid_goal_without_deadlock():
    """PRM's second thread would run the Python checker for further goals while solve() holds the GIL."""
    world = wall_with_gap()
    goals = np.array([[0.5, 0.5], [0.9, 0.1], [0.2, 0.8]])  # in the wall (dropped), then two free goals
    result = plan([0.1, 0.1], goals, world.padded(0.005).is_valid, world.lower, world.upper, planner="PRM",
                  resolution=0.005, seed=0, try_direct=False, time_limit_s=2.0)
    assert result.ok, result.reason
    assert result.goals == 1 and result.goal_index == 1
    np.testing.assert_array_equal(result.path_q[-1], goals[1])


@pytest.mark.parametrize("name", ["RRT*", "BIT*"])
def test_anytime_planners_take_a_goal_set(name):
    world = pocket_world()
    goals = np.array([[0.8, 0.8], [0.8, 0.2], [0.2, 0.8]])
    result = plan([0.1, 0.1], goals, world.is_valid, world.lower, world.upper, planner=name, resolution=0.005,
                  seed=3, try_direct=False, time_limit_s=5.0, max_iterations={"RRT*": 300, "BIT*": 3000}[name])
    assert result.ok, (result.failure, result.reason)
    assert result.goal_index in (1, 2)
    np.testing.assert_array_equal(result.path_q[-1], goals[result.goal_index])


def test_the_same_pocket_as_a_single_goal_times_out():
    world = pocket_world()
    result = plan([0.1, 0.1], [0.8, 0.8], world.is_valid, world.lower, world.upper, resolution=0.005, seed=3,
                  max_iterations=300)
    assert result.failure is PlanFailure.TIMEOUT


def test_direct_motion_is_tried_to_each_goal_in_order():
    world = wall_with_gap()
    goals = np.array([[0.9, 0.1], [0.3, 0.2], [0.2, 0.3]])  # behind the wall, then two in the open
    result = plan([0.1, 0.1], goals, world.is_valid, world.lower, world.upper, resolution=0.005)
    assert result.ok and result.status == "Direct motion valid"
    assert result.goal_index == 1 and result.path_q.shape == (2, 2)


def test_goals_in_collision_or_out_of_bounds_are_dropped():
    world = wall_with_gap()
    goals = np.array([[0.5, 0.5], [1.5, 0.2], [0.9, 0.1]])  # in the wall, outside, fine
    result = plan([0.1, 0.1], goals, world.is_valid, world.lower, world.upper, resolution=0.005, seed=0)
    assert result.ok and result.goals == 1 and result.goal_index == 2
    np.testing.assert_array_equal(result.path_q[-1], goals[2])


@pytest.mark.parametrize(
    ("goals", "failure"),
    [([[0.5, 0.5], [0.5, 0.3]], PlanFailure.GOAL_IN_COLLISION),
     ([[1.5, 0.5], [0.5, -0.3]], PlanFailure.GOAL_OUT_OF_BOUNDS),
     ([[0.9, 0.1, 0.0]], PlanFailure.INVALID_INPUT),
     (np.empty((0, 2)), PlanFailure.INVALID_INPUT),
     ([[0.9, np.nan]], PlanFailure.INVALID_INPUT)],
)
def test_goal_set_failures_are_typed(goals, failure):
    world = wall_with_gap()
    result = plan([0.1, 0.1], goals, world.is_valid, world.lower, world.upper, time_limit_s=0.2)
    assert not result.ok and result.failure is failure and result.reason


def test_the_callers_goal_set_is_not_changed():
    goals = np.array([[0.9, 1.0 + 1e-12], [0.2, 0.2]])  # float noise past a limit is clipped, in a copy
    before = goals.copy()
    result = plan([0.1, 0.1], goals, lambda q: True, [0, 0], [1, 1])
    assert result.ok
    np.testing.assert_array_equal(goals, before)


def test_same_seed_same_path_to_a_goal_set():
    world = pocket_world()
    goals = np.array([[0.8, 0.8], [0.8, 0.2], [0.2, 0.8]])
    runs = [plan([0.1, 0.1], goals, world.is_valid, world.lower, world.upper, resolution=0.005, seed=11,
                 try_direct=False) for _ in range(2)]
    assert runs[0].ok and runs[1].ok
    np.testing.assert_array_equal(runs[0].path_q, runs[1].path_q)
    assert runs[0].goal_index == runs[1].goal_index
    assert runs[0].validity_checks == runs[1].validity_checks


def test_lift_offsets_closest_first():
    offsets = lift_offsets_m(0.15, 0.05)
    np.testing.assert_allclose(offsets, [0.0, -0.05, 0.05, -0.1, 0.1, -0.15, 0.15])


def test_goal_set_keeps_the_first_valid_solution_per_lift_and_stops_at_k():
    lower, upper = np.array([0.0, -3.0]), np.array([1.0, 3.0])

    def solutions_at(lift):  # two "branches" per lift; the first one collides at lift 0.45
        return [np.array([lift, 1.0 + lift]), np.array([lift, -1.0])]

    def is_valid(q):
        return not (abs(q[0] - 0.45) < 1e-9 and q[1] > 0)

    built = build_goal_set(np.array([0.5, 1.5]), solutions_at, is_valid, lower, upper,
                           offsets_m=lift_offsets_m(0.15, 0.05), max_goals=4)
    np.testing.assert_array_equal(built.goals_q[0], [0.5, 1.5])  # the given goal first
    np.testing.assert_allclose(built.goals_q[:, 0], [0.5, 0.45, 0.55, 0.4])
    np.testing.assert_allclose(built.goals_q[1], [0.45, -1.0])  # the first branch collided there
    assert built.checks == 5  # given goal + 4 candidates (the colliding one counted)


def test_goal_set_skips_lifts_outside_the_limits_and_duplicates():
    lower, upper = np.array([0.0, -3.0]), np.array([1.0, 3.0])
    built = build_goal_set(np.array([0.98, 0.0]), lambda lift: [np.array([lift, 0.0])], lambda q: True, lower,
                           upper, offsets_m=lift_offsets_m(0.15, 0.05), max_goals=10)
    assert np.all(built.goals_q[:, 0] <= 1.0)
    assert len(built.goals_q) == 4  # 0.98 (given), 0.93, 0.88, 0.83: the offsets up leave the limits
    assert len(set(built.lifts_m)) == len(built.lifts_m)
