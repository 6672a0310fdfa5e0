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


@pytest.mark.slow
def test_the_referees_reachability_does_not_depend_on_perception(monkeypatch):
    """A robot whose free-space setting blocks every direction (a 1 m hand) calls every fruit unreachable;
    the referee's verdict, from the exact geometry, is the same as with the shipped setting, and the
    fruit it can reach are scored missed, not unreachable."""
    import dataclasses

    import workcell.episode.lifecycle as lifecycle
    from workcell.episode.lifecycle import run_episode

    shipped = run_episode(str(SMALL), 1)
    settings = lifecycle.perception_settings

    def blind(scenario, close_up=False):
        s = settings(scenario, close_up)
        fs = dataclasses.replace(s.measure.free_space, hand_radius_m=1.0)
        return dataclasses.replace(s, measure=dataclasses.replace(s.measure, free_space=fs))

    monkeypatch.setattr(lifecycle, "perception_settings", blind)
    pessimist = run_episode(str(SMALL), 1)
    verdicts = {f.id: f.referee_reachable for f in shipped.fruits}
    assert {f.id: f.referee_reachable for f in pessimist.fruits} == verdicts
    assert any(verdicts.values())
    for f in pessimist.fruits:
        assert f.outcome != "picked"
        assert (f.outcome == "unreachable") == (not f.referee_reachable), (f.id, f.outcome, f.failures)
