"""Approach candidates: every free direction with the thumb down first, then the same directions rolled."""

from __future__ import annotations

import math

import numpy as np
import pytest

from perception.types import ApproachClearance
from workcell.robot.grasp_poses import approach_poses
from workcell.skills.mover import APPROACH_ROLLS_RAD, candidate_approaches


def test_a_roll_turns_the_hand_about_its_approach_axis_only():
    centre = np.array([1.0, 0.2, 1.5])
    plain = approach_poses("front", centre, np.array([-1.0, 0.0, 0.0]), 0.12, 0.01)
    rolled = approach_poses("front", centre, np.array([-1.0, 0.0, 0.0]), 0.12, 0.01, roll_rad=math.radians(60))
    r0, r1 = plain.grasp.rotation(), rolled.grasp.rotation()
    np.testing.assert_allclose(r1[:, 2], r0[:, 2], atol=1e-12)  # same approach axis
    np.testing.assert_allclose(rolled.pre_grasp.position_m, plain.pre_grasp.position_m, atol=1e-12)
    np.testing.assert_allclose(rolled.grasp.position_m, plain.grasp.position_m, atol=1e-12)
    assert math.isclose(float(np.dot(r0[:, 0], r1[:, 0])), 0.5, abs_tol=1e-9)  # x turned by 60 deg
    assert r0[2, 0] > 0.99  # thumb-down default: the TCP x axis is world up for a level approach


def test_candidates_are_the_free_directions_most_open_first_then_rolled():
    free = [ApproachClearance("front", (-1.0, 0.0, 0.0), 0.05, True),
            ApproachClearance("t25_up", (-0.9, 0.0, 0.42), 0.09, True),
            ApproachClearance("t45_left", (-0.7, 0.7, 0.0), 0.0, False)]
    out = candidate_approaches(np.array([1.0, 0.0, 1.5]), 0.035, free)
    names = [a.name for a in out]
    assert names[:2] == ["t25_up", "front"]  # blocked directions never appear
    assert len(out) == 2 * len(APPROACH_ROLLS_RAD)
    assert names[2:4] == ["t25_up@+60", "front@+60"] and names[4:] == ["t25_up@-60", "front@-60"]


def test_the_detaching_pull_leads_out_of_the_canopy():
    """Straight back first (full, then half length); tilted down and straight down only where they still
    lead back out, never further in."""
    from workcell.skills.mover import PULL_BACK_M, PULL_MIN_BACKWARD, pull_moves

    level = pull_moves(np.array([1.0, 0.0, 0.0]))  # a level approach into the canopy
    np.testing.assert_allclose(level[0][0], [-1.0, 0.0, 0.0])
    assert [m for _, m in level[:2]] == [PULL_BACK_M, 0.5 * PULL_BACK_M]
    assert len(level) == 4  # straight down is square to a level approach: not "back" enough
    np.testing.assert_allclose(level[2][0], np.array([-1.0, 0.0, -1.0]) / np.sqrt(2))
    from_below = pull_moves(np.array([1.0, 0.0, 1.0]))  # coming up from below: down leads back out
    assert len(from_below) == 6
    from_above = pull_moves(np.array([1.0, 0.0, -1.5]))  # coming down from above: down leads further in
    assert len(from_above) == 2
    for approach in (np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 1.0]), np.array([0.2, 0.7, -0.1])):
        back = -approach / np.linalg.norm(approach)
        for d, _ in pull_moves(approach):
            assert np.linalg.norm(d) == pytest.approx(1.0)
            assert d @ back >= PULL_MIN_BACKWARD - 1e-12
