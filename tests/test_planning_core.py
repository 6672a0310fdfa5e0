"""The OMPL planner core on synthetic worlds: known solutions, no solution, typed failures, seeds."""

from __future__ import annotations

import time

import numpy as np
import pytest

from planning import PlanFailure, plan, planner_names, recheck_path
from tests.helpers.planning import arm_behind_pillar, cube_with_slot, wall_with_gap

# Anytime planners are given an iteration budget so they stop (and repeat) independently of load.
ITERATIONS = {"RRT*": 500, "BIT*": 5000}


@pytest.mark.parametrize("name", planner_names())
def test_every_planner_solves_the_wall_with_a_gap(name):
    world = wall_with_gap(gap=True)
    padded = world.padded(0.005)  # the planner keeps a margin of its check step; the re-check uses none
    result = plan([0.1, 0.1], [0.9, 0.1], padded.is_valid, world.lower, world.upper, planner=name,
                  time_limit_s=2.0, resolution=0.005, seed=1, max_iterations=ITERATIONS.get(name))
    assert result.ok, (name, result.failure, result.reason)
    assert result.failure is None
    np.testing.assert_array_equal(result.path_q[0], [0.1, 0.1])
    np.testing.assert_array_equal(result.path_q[-1], [0.9, 0.1])
    # the only way through is over the top of the wall (y > 0.8)
    assert result.path_q[:, 1].max() > 0.8
    # independent dense re-check: the point moves <= 1 mm between checks
    assert recheck_path(result.path_q, world.is_valid, [1.0, 1.0], tcp_step_m=0.001).ok
    assert result.path_length >= 0.8 * 2 - 1e-9  # at least up-and-over: 2 x sqrt(0.4^2 + 0.7^2) > 1.6


def test_no_solution_is_a_timeout_not_an_exception():
    world = wall_with_gap(gap=False)
    started = time.perf_counter()
    result = plan([0.1, 0.1], [0.9, 0.1], world.is_valid, world.lower, world.upper, time_limit_s=0.3, seed=0)
    elapsed = time.perf_counter() - started
    assert not result.ok
    assert result.failure is PlanFailure.TIMEOUT
    assert "no exact solution" in result.reason
    assert result.path_q.shape == (0, 2)
    assert elapsed < 3.0  # the time limit is honoured (generous bound: shared machine)


def test_three_d_slot_and_simplification_shortens():
    world = cube_with_slot()
    padded = world.padded(0.005)
    start, goal = [0.1, 0.2, 0.2], [0.9, 0.2, 0.2]
    raw = plan(start, goal, padded.is_valid, world.lower, world.upper, resolution=0.005, seed=5, simplify=False,
               time_limit_s=5.0)
    simp = plan(start, goal, padded.is_valid, world.lower, world.upper, resolution=0.005, seed=5, time_limit_s=5.0)
    assert raw.ok and simp.ok
    assert simp.path_length <= raw.path_length + 1e-9
    full = plan(start, goal, padded.is_valid, world.lower, world.upper, resolution=0.005, seed=5, time_limit_s=5.0,
                simplify="full")
    assert full.ok and full.path_length <= raw.path_length + 1e-9
    assert simp.raw_path_length == pytest.approx(raw.path_length)
    for r in (raw, simp):
        assert recheck_path(r.path_q, world.is_valid, [1, 1, 1], tcp_step_m=0.001).ok
        # it went through the hole
        assert np.any((r.path_q[:, 1] > 0.7) & (r.path_q[:, 2] > 0.7))


def test_planar_arm_swings_around_the_pillar():
    arm = arm_behind_pillar()
    start = np.array([-0.6, 0.3, 0.3])
    goal = np.array([1.2, 0.3, 0.3])
    assert arm.is_valid(start) and arm.is_valid(goal)
    assert not recheck_path(np.stack([start, goal]), arm.is_valid, arm.lever_arms_m(), 0.005).ok
    result = plan(start, goal, arm.is_valid, arm.lower, arm.upper, resolution=0.01, seed=2,
                  lever_arms_m=arm.lever_arms_m(), verify_tcp_step_m=0.005, time_limit_s=5.0)
    assert result.ok, result.reason
    assert recheck_path(result.path_q, arm.is_valid, arm.lever_arms_m(), 0.002).ok


def test_a_thin_wall_needs_a_fine_resolution():
    """A 4 mm wall: a 5 cm check step jumps over it, a 2 mm step does not."""
    world = wall_with_gap(gap=True, thickness=0.004)
    coarse = plan([0.1, 0.1], [0.9, 0.1], world.is_valid, world.lower, world.upper, resolution=0.05, seed=0)
    fine = plan([0.1, 0.1], [0.9, 0.1], world.padded(0.002).is_valid, world.lower, world.upper,
                resolution=0.002, seed=0)
    assert coarse.ok and fine.ok
    assert not recheck_path(coarse.path_q, world.is_valid, [1, 1], 0.001).ok  # passed through the wall
    assert recheck_path(fine.path_q, world.is_valid, [1, 1], 0.001).ok
    assert fine.path_q[:, 1].max() > 0.8


def test_the_fine_recheck_catches_a_coarse_path():
    world = wall_with_gap(gap=True, thickness=0.004)
    result = plan([0.1, 0.1], [0.9, 0.1], world.is_valid, world.lower, world.upper, resolution=0.05, seed=0,
                  lever_arms_m=[1.0, 1.0], verify_tcp_step_m=0.001)
    assert not result.ok
    assert result.failure is PlanFailure.PATH_INVALID


@pytest.mark.parametrize(
    ("start", "goal", "failure"),
    [
        ([0.5, 0.5], [0.9, 0.1], PlanFailure.START_IN_COLLISION),
        ([0.1, 0.1], [0.5, 0.5], PlanFailure.GOAL_IN_COLLISION),
        ([1.5, 0.1], [0.9, 0.1], PlanFailure.START_OUT_OF_BOUNDS),
        ([0.1, 0.1], [0.9, -0.2], PlanFailure.GOAL_OUT_OF_BOUNDS),
        ([0.1, float("nan")], [0.9, 0.1], PlanFailure.INVALID_INPUT),
        ([0.1, 0.1, 0.1], [0.9, 0.1], PlanFailure.INVALID_INPUT),
    ],
)
def test_typed_failures(start, goal, failure):
    world = wall_with_gap()
    result = plan(start, goal, world.is_valid, world.lower, world.upper, time_limit_s=0.2)
    assert not result.ok
    assert result.failure is failure
    assert result.reason


@pytest.mark.parametrize(
    "kwargs",
    [{"planner": "NoSuchPlanner"}, {"time_limit_s": -1.0}, {"time_limit_s": float("nan")},
     {"resolution": 0.0}, {"max_iterations": 0}, {"lever_arms_m": [1.0]}],
)
def test_bad_options_are_invalid_input(kwargs):
    world = wall_with_gap()
    result = plan([0.1, 0.1], [0.9, 0.1], world.is_valid, world.lower, world.upper, **kwargs)
    assert result.failure is PlanFailure.INVALID_INPUT, result


def test_inverted_bounds_are_invalid_input():
    result = plan([0.1, 0.1], [0.9, 0.1], lambda q: True, [0, 1], [1, 0])
    assert result.failure is PlanFailure.INVALID_INPUT


def test_a_raising_checker_is_an_outcome():
    def explode(q):
        if q[0] > 0.3:
            raise RuntimeError("checker lost its client")
        return True

    result = plan([0.1, 0.1], [0.9, 0.1], explode, [0, 0], [1, 1], try_direct=False, time_limit_s=0.5)
    assert result.failure is PlanFailure.CHECKER_ERROR
    assert "checker lost its client" in result.reason


def test_direct_motion_shortcut():
    result = plan([0.1, 0.1], [0.3, 0.2], lambda q: True, [0, 0], [1, 1])
    assert result.ok and result.path_q.shape == (2, 2)
    assert result.status == "Direct motion valid"


def test_planner_names_accept_ompl_spelling():
    world = wall_with_gap()
    result = plan([0.1, 0.1], [0.9, 0.1], world.is_valid, world.lower, world.upper, planner="rrtstar",
                  max_iterations=200, seed=0)
    assert result.ok and result.planner == "RRT*"


@pytest.mark.parametrize("name", ["RRTConnect", "KPIECE1", "RRT*", "BIT*"])
def test_same_seed_same_path(name):
    world = wall_with_gap()
    args = ([0.1, 0.1], [0.9, 0.1], world.is_valid, world.lower, world.upper)
    kwargs = dict(planner=name, resolution=0.01, time_limit_s=10.0, max_iterations=ITERATIONS.get(name))
    a = plan(*args, seed=11, **kwargs)
    b = plan(*args, seed=11, **kwargs)
    c = plan(*args, seed=12, **kwargs)
    assert a.ok and b.ok and c.ok, (a.reason, b.reason, c.reason)
    assert np.array_equal(a.path_q, b.path_q), f"{name}: same seed gave different paths"
    assert a.validity_checks == b.validity_checks
    assert not np.array_equal(a.path_q, c.path_q), f"{name}: different seeds gave the same path"


def _slowed(is_valid, delay_s: float):
    """The same validity function on a 'loaded machine': every check takes ``delay_s`` longer."""

    def slow(q):
        end = time.perf_counter() + delay_s
        while time.perf_counter() < end:
            pass
        return is_valid(q)

    return slow


def _slot_query(is_valid=None):
    """Through the one hole of a 3-D slab, with the default (counted) budgets."""
    world = cube_with_slot()
    return plan([0.2, 0.2, 0.2], [0.8, 0.2, 0.2], is_valid or world.is_valid, world.lower, world.upper, seed=4,
                resolution=0.01, time_limit_s=5.0)


def test_default_budgets_do_not_depend_on_machine_load():
    """Iteration and shortcut budgets: a checker many times slower gives the same path bit for bit."""
    fast = _slot_query()
    slow = _slot_query(_slowed(cube_with_slot().is_valid, 1e-4))
    assert fast.ok and slow.ok, (fast.reason, slow.reason)
    assert slow.planning_time_s >= slow.validity_checks * 1e-4  # it really was slower
    assert fast.iterations > 0 and fast.simplify_checks > 0
    assert np.array_equal(fast.path_q, slow.path_q)
    assert (fast.validity_checks, fast.iterations) == (slow.validity_checks, slow.iterations)


def test_no_solution_stops_on_the_iteration_budget():
    world = wall_with_gap(gap=False)
    args = ([0.1, 0.1], [0.9, 0.1], world.is_valid, world.lower, world.upper)
    a = plan(*args, max_iterations=200, time_limit_s=5.0, resolution=0.01, seed=2)
    b = plan(*args[:2], _slowed(world.is_valid, 2e-5), *args[3:], max_iterations=200, time_limit_s=5.0,
             resolution=0.01, seed=2)
    assert a.failure is PlanFailure.TIMEOUT and b.failure is PlanFailure.TIMEOUT
    assert "200 iterations" in a.reason
    assert a.iterations == b.iterations == 201  # OMPL asks once more: the call that says stop
    assert a.validity_checks == b.validity_checks


def test_same_seed_same_path_in_another_process():
    import subprocess
    import sys

    script = ("import sys; sys.path.insert(0, 'tests'); import hashlib; "
              "from test_planning_core import _slot_query; r = _slot_query(); "
              "print(hashlib.sha256(r.path_q.tobytes()).hexdigest(), r.validity_checks)")
    import hashlib

    here = _slot_query()
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    digest, checks = done.stdout.split()
    assert digest == hashlib.sha256(here.path_q.tobytes()).hexdigest()
    assert int(checks) == here.validity_checks


def _planar_tcp(q: np.ndarray) -> np.ndarray:
    """TCP of a planar two-link arm (1 m and 0.5 m links): it moves on arcs, never on the chord."""
    return np.array([np.cos(q[0]) + 0.5 * np.cos(q[0] + q[1]), np.sin(q[0]) + 0.5 * np.sin(q[0] + q[1]), 0.0])


def _along_path(path: np.ndarray, q: np.ndarray) -> float:
    """The path parameter (segment index + fraction) of a state lying on the polyline ``path``."""
    for i, (a, b) in enumerate(zip(path[:-1], path[1:], strict=True)):
        t = float(np.dot(q - a, b - a) / np.dot(b - a, b - a))
        if -1e-12 <= t <= 1 + 1e-12 and np.linalg.norm(a + (b - a) * t - q) < 1e-9:
            return i + t
    raise AssertionError(f"{q} is not on the path")


@pytest.mark.parametrize("step_m", [0.005, 0.02])
def test_tcp_recheck_leaves_no_gap_longer_than_the_step(step_m):
    """Ordered along the path, consecutive checked states put the TCP at most one step apart, even on long
    segments whose TCP arc is far from the chord; and it costs close to arc length / step checks."""
    from planning import recheck_path_tcp

    path = np.array([[0.0, 0.0], [2.5, -1.0], [2.6, 1.5], [2.6, 1.5 + 1e-4]])
    checked: list[np.ndarray] = []

    def valid(q: np.ndarray) -> bool:
        checked.append(np.array(q))
        return True

    result = recheck_path_tcp(path, valid, _planar_tcp, step_m)
    assert result.ok and result.checks == len(checked)
    order = sorted(checked, key=lambda q: _along_path(path, q))
    gaps = [np.linalg.norm(_planar_tcp(b) - _planar_tcp(a)) for a, b in zip(order[:-1], order[1:], strict=True)]
    assert max(gaps) <= step_m + 1e-12
    dense = [_planar_tcp(a + (b - a) * t) for a, b in zip(path[:-1], path[1:], strict=True)
             for t in np.linspace(0.0, 1.0, 4001)]
    arc_m = float(np.sum(np.linalg.norm(np.diff(dense, axis=0), axis=1)))
    assert result.checks <= 1.25 * arc_m / step_m + len(path)


def test_tcp_recheck_finds_a_collision_inside_a_long_segment():
    from planning import recheck_path_tcp

    path = np.array([[0.0, 0.0], [2.5, -1.0]])
    bad = path[0] + 0.48 * (path[1] - path[0])  # a blocked spot on the way: 6 mm across, wider than a step

    result = recheck_path_tcp(path, lambda q: np.linalg.norm(_planar_tcp(q) - _planar_tcp(bad)) > 0.003,
                              _planar_tcp, 0.005)
    assert not result.ok and result.segment_index == 0
    assert np.linalg.norm(_planar_tcp(result.first_invalid_q) - _planar_tcp(bad)) <= 0.003
