"""Time parameterization: limits respected, stays on the checked segments, matches closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from planning import time_parameterize


def _distance_to_polyline(p: np.ndarray, path: np.ndarray) -> float:
    best = math.inf
    for a, b in zip(path[:-1], path[1:], strict=True):
        d = b - a
        denom = float(d @ d)
        t = 0.0 if denom == 0 else float(np.clip((p - a) @ d / denom, 0.0, 1.0))
        best = min(best, float(np.linalg.norm(p - (a + t * d))))
    return best


@st.composite
def paths(draw):
    dof = draw(st.integers(1, 7))
    n = draw(st.integers(2, 10))
    steps = draw(arrays(np.float64, (n - 1, dof), elements=st.floats(-1.0, 1.0)))
    scale = draw(st.floats(0.002, 2.0))
    start = draw(arrays(np.float64, (dof,), elements=st.floats(-2.0, 2.0)))
    path = np.vstack([start, start + np.cumsum(steps * scale, axis=0)])
    # Known limitation (documented in planning/timing.py): two corners inside one control period can add
    # their velocity jumps; planner waypoints are millimetres apart or more, so test that regime.
    assume(np.all(np.linalg.norm(np.diff(path, axis=0), axis=1) >= 1e-3))
    vmax = draw(arrays(np.float64, (dof,), elements=st.floats(0.1, 3.0)))
    amax = draw(arrays(np.float64, (dof,), elements=st.floats(0.5, 20.0)))
    return path, vmax, amax


@settings(max_examples=60, deadline=None)
@given(paths())
def test_limits_endpoints_and_path_are_respected(case):
    path, vmax, amax = case
    dt = 1.0 / 240.0
    traj = time_parameterize(path, vmax, amax, dt)
    np.testing.assert_allclose(traj.q[0], path[0], atol=1e-12)
    np.testing.assert_array_equal(traj.q[-1], path[-1])
    np.testing.assert_array_equal(traj.qd[0], 0.0)
    np.testing.assert_array_equal(traj.qd[-1], 0.0)
    assert np.all(np.diff(traj.times_s) > 0)
    assert np.all(np.diff(traj.times_s) <= dt + 1e-12)
    # velocity limits, per joint
    assert np.all(np.abs(traj.qd) <= vmax * (1 + 1e-9) + 1e-12)
    # finite-difference acceleration of what a controller sees, corners included
    intervals = np.diff(traj.times_s)
    full = intervals > 0.5 * dt  # the last, shorter interval only brings the arm to rest
    accel = np.abs(np.diff(traj.qd, axis=0))[full] / intervals[full, None]
    assert np.all(accel <= amax * (1 + 1e-6) + 1e-9)
    # every sample lies on the planned (collision-checked) segments
    scale = max(1.0, float(np.abs(path).max()))
    for q in traj.q[:: max(1, len(traj.q) // 50)]:
        assert _distance_to_polyline(q, path) < 1e-9 * scale
    # the samples advance monotonically along the path: the q-differences match the velocities
    mid = 0.5 * (traj.qd[1:] + traj.qd[:-1]) * intervals[:, None]
    np.testing.assert_allclose(np.diff(traj.q, axis=0), mid, atol=1e-9 + float(amax.max()) * dt * dt)


@pytest.mark.parametrize(("length", "v", "a"), [(1.0, 0.5, 2.0), (0.05, 0.5, 2.0), (2.0, 1.0, 1.0)])
def test_single_segment_matches_the_closed_form(length, v, a):
    """One joint, one segment: a trapezoid when there is room to cruise, else a triangle."""
    traj = time_parameterize(np.array([[0.0], [length]]), [v], [a], dt=1e-3, corner_fraction=0.0)
    if length >= v * v / a:
        expected = length / v + v / a
    else:
        expected = 2.0 * math.sqrt(length / a)
    assert traj.duration_s == pytest.approx(expected, rel=1e-9)
    assert np.abs(traj.qd).max() == pytest.approx(min(v, math.sqrt(length * a)), rel=1e-2)


def test_the_slowest_joint_sets_the_pace():
    """Joint 1 moves twice as far with the same limits: it saturates, joint 0 moves at half speed."""
    traj = time_parameterize(np.array([[0.0, 0.0], [1.0, 2.0]]), [1.0, 1.0], [10.0, 10.0], dt=1e-3,
                             corner_fraction=0.0)
    assert np.abs(traj.qd[:, 1]).max() == pytest.approx(1.0, rel=1e-6)
    assert np.abs(traj.qd[:, 0]).max() == pytest.approx(0.5, rel=1e-6)


def test_a_sharp_corner_is_taken_slowly_and_a_gentle_bend_fast():
    dt = 1.0 / 240.0
    sharp = time_parameterize(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), 1.0, 5.0, dt)
    k = int(np.argmin(np.linalg.norm(sharp.q - [1.0, 0.0], axis=1)))
    assert np.linalg.norm(sharp.qd[k]) < 0.05
    # a dense gentle arc (like a Cartesian approach): keeps its speed through the bends
    theta = np.linspace(0.0, 0.3, 40)
    arc = np.stack([np.sin(theta), 1.0 - np.cos(theta)], axis=1)
    gentle = time_parameterize(arc, 1.0, 5.0, dt)
    speeds = np.linalg.norm(gentle.qd, axis=1)
    assert speeds.max() > 0.5


def test_a_single_point_or_repeated_points_give_a_resting_trajectory():
    traj = time_parameterize(np.array([[0.3, 0.4], [0.3, 0.4]]), 1.0, 1.0, 0.01)
    assert traj.duration_s == 0.0 and traj.q.shape == (1, 2)


@pytest.mark.parametrize(
    ("path", "v", "a", "dt"),
    [
        (np.zeros((2, 2)), [1.0], 1.0, 0.01),  # wrong number of limits
        (np.zeros((2, 2)), 1.0, -1.0, 0.01),
        (np.zeros((2, 2)), float("nan"), 1.0, 0.01),
        (np.zeros((2, 2)), 1.0, 1.0, 0.0),
        (np.array([[0.0, np.nan]]), 1.0, 1.0, 0.01),
        (np.zeros(3), 1.0, 1.0, 0.01),
    ],
)
def test_bad_input_raises_value_error(path, v, a, dt):
    with pytest.raises(ValueError):
        time_parameterize(path, v, a, dt)


def test_a_corner_blend_lets_a_dense_gently_bending_path_run_at_speed():
    """A quarter circle in 20 waypoints (every one a 4.5 degree bend): with the strict one-step corner
    bound the path crawls; spread over 20 ms the jumps allow cruising, and the path is still exact."""
    angles = np.linspace(0.0, np.pi / 2, 21)
    path = np.column_stack([np.cos(angles), np.sin(angles)])
    strict = time_parameterize(path, 2.0, 10.0, 1 / 240)
    blended = time_parameterize(path, 2.0, 10.0, 1 / 240, corner_blend_s=0.02)
    assert blended.duration_s < 0.7 * strict.duration_s
    np.testing.assert_allclose(blended.q[-1], path[-1])
    with pytest.raises(ValueError):
        time_parameterize(path, 2.0, 10.0, 1 / 240, corner_blend_s=0.001)  # shorter than one step
