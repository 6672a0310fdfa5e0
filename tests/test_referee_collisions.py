"""The referee records the robot's collisions with the world: a case built to hit wood, and one that
touches nothing."""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers.cli import REPO
from workcell.episode.lifecycle import Episode
from workcell.referee.metrics import summarize

SMALL = REPO / "tests" / "data" / "apple_small.toml"


def _branch_point(episode) -> np.ndarray:
    """A point on a branch inside the working section, near the arm's sweet spot."""
    a, b, r = (np.concatenate(parts) for parts in zip(*(t.geometry.arrays() for t in episode.scene.trees),
                                                       strict=True))
    mids = 0.5 * (a + b)
    section = episode.scenario.episode.working_section
    inside = np.array([section.contains(m) for m in mids]) & (r > 0.008)
    goal = np.array([0.7, 0.0, 1.6])
    k = np.flatnonzero(inside)[np.argmin(np.linalg.norm(mids[inside] - goal, axis=1))]
    return mids[k]


@pytest.mark.slow
def test_driving_the_hand_into_a_branch_is_a_recorded_wood_collision():
    with Episode(str(SMALL), 2) as episode:
        mover = episode.mover
        checker = mover.checker()
        try:
            here = episode.robot.tcp_pose()
            start = mover.current_q()
            goal = checker.local_ik(_branch_point(episode), np.asarray(here.quaternion_xyzw), start)
            assert np.linalg.norm(checker.tcp_position_m(goal) - _branch_point(episode)) < 0.03
        finally:
            checker.close()
        mover.execute(np.linspace(start, goal, 12), velocity_scale=0.3)  # unchecked: into the branch
        episode.skills.settle(0.3)
        result = episode.result()
    wood = [c for c in result.collisions if c["kind"] == "wood"]
    assert wood, result.collisions
    assert max(c["peak_force_n"] for c in wood) > 20.0
    assert {c["stage"] for c in wood} == {"travel"}
    summary = summarize([result.to_json()])
    assert summary["collisions"]["wood"] == len(wood)


@pytest.mark.slow
def test_holding_still_at_the_ready_pose_collides_with_nothing():
    with Episode(str(SMALL), 2) as episode:
        episode.skills.settle(1.0)
        assert episode.result().collisions == []
