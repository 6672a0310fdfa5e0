"""The recorder: its copy of the scene follows the episode, it writes a real MP4, and it keeps the hand in
sight, on the real renderer and the real encoder."""

from __future__ import annotations

import imageio_ffmpeg
import numpy as np
import pybullet as p
import pytest

from tests.helpers.cli import REPO
from workcell.episode.lifecycle import Episode
from workcell.world.replica import SceneCopy

SMALL = REPO / "tests" / "data" / "apple_small.toml"
CENSUS_SIZE_PX = (240, 180)
"""The census counts pixels at this size whatever the recording's (the hand is in sight from 30)."""
PLATFORM_LINKS = (-1, 0, 1)
"""The deck with its camera mast, the lift's column and its carriage: what must not fill the picture."""


@pytest.fixture
def episode(tmp_path):
    ep = Episode(str(SMALL), 3, video_path=tmp_path / "arm.mp4")
    ep.reset()
    yield ep
    ep.close()


def _link_positions(client: int, body: int) -> np.ndarray:
    return np.array([p.getLinkState(body, j, physicsClientId=client)[4]
                     for j in range(p.getNumJoints(body, physicsClientId=client))])


@pytest.fixture
def copy(episode):
    scene_copy = SceneCopy.of(episode.scene, episode._built_from)
    yield scene_copy
    scene_copy.close()


def test_the_copy_stands_where_the_episode_stands_and_follows_it(episode, copy):
    assert copy.client != episode.client
    fruit = episode.scene.fruits
    copied = np.array([f.position_m() for f in copy.scene.fruits])
    assert np.allclose(copied, [f.position_m() for f in fruit], atol=1e-9)  # the same draws: the same scene

    q = np.array(episode.robot.arm_q()) + 0.3
    episode.robot.set_arm_q(q)
    p.resetBasePositionAndOrientation(fruit[0].body_id, (0.3, 0.2, 1.1), (0, 0, 0, 1),
                                      physicsClientId=episode.client)
    fruit[1].stow()
    robot_before = _link_positions(copy.client, copy.scene.robot.body_id)
    copy.sync(episode.scene)
    robot_after = _link_positions(copy.client, copy.scene.robot.body_id)
    truth = _link_positions(episode.client, episode.robot.body_id)
    assert not np.allclose(robot_before, truth, atol=1e-3)  # the move is one the check can see
    assert np.allclose(robot_after, truth, atol=1e-9)
    assert np.allclose(copy.scene.fruits[0].position_m(), (0.3, 0.2, 1.1), atol=1e-9)
    assert copy.scene.fruits[1].stowed


def test_a_copy_from_another_random_state_is_refused_or_differs(episode):
    state = np.random.default_rng(episode.seed + 1).bit_generator.state
    try:
        other = SceneCopy.of(episode.scene, state)
    except RuntimeError:
        return  # other fruit drawn: refused
    try:
        theirs = np.array([f.position_m() for f in episode.scene.fruits])
        assert not np.allclose([f.position_m() for f in other.scene.fruits], theirs, atol=1e-3)
    finally:
        other.close()


def test_the_video_is_a_real_mp4_at_its_own_size_and_rate(episode, tmp_path):
    recorder = episode.video
    episode.skills.settle(1.0)
    assert recorder.close() == tmp_path / "arm.mp4"
    episode.video = None
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "arm.mp4"))
    meta = next(reader)
    frames = sum(1 for _ in reader)
    assert meta["size"] == (recorder.width_px, recorder.height_px)
    assert frames == recorder.frames == pytest.approx(recorder.fps * 1.0, abs=1)
    assert not any(path.name.startswith(".") for path in tmp_path.iterdir())  # no temporary left behind


def _census(recorder, copy: SceneCopy, hand_links: frozenset[int], eye_m=None) -> tuple[int, float]:
    """Pixels of the hand, and the share of the picture the platform covers, in the recorder's view (or
    from ``eye_m``) of ``copy``, by link segmentation."""
    _, _, _, _, seg = p.getCameraImage(*CENSUS_SIZE_PX, recorder.view_matrix(eye_m),
                                       recorder.projection_matrix(), renderer=p.ER_TINY_RENDERER,
                                       flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
                                       physicsClientId=copy.client)
    seg = np.asarray(seg).reshape(-1)
    body, link = seg & ((1 << 24) - 1), (seg >> 24) - 1
    robot = link[(body == copy.scene.robot.body_id) & (seg >= 0)]
    return int(np.isin(robot, list(hand_links)).sum()), float(np.isin(robot, PLATFORM_LINKS).sum()) / seg.size


BEHIND_THE_COLUMN_M = (-0.9, -0.1, 0.1)
"""An eye from the back of the platform, low: the lift's column stands between it and the hand."""


@pytest.mark.slow
def test_the_hand_stays_in_sight_through_a_pick(episode, copy):
    recorder, hand = episode.video, episode.hand.link_indices
    seen, seen_from_behind = [], []
    frames = [0]

    def look(sim):
        if recorder.frames != frames[0]:
            frames[0] = recorder.frames
            copy.sync(episode.scene)
            seen.append(_census(recorder, copy, hand))
            # the case built to trip the check, on the same frames
            seen_from_behind.append(_census(recorder, copy, hand, recorder.target_m + BEHIND_THE_COLUMN_M))

    episode.sim.add_hook(look)
    target = episode.next_target()
    assert target is not None
    episode.pick(target)
    assert len(seen) > 20

    def in_sight(census):
        return float(np.mean([pixels >= 30 for pixels, _ in census]))

    def platform_share(census):
        return float(np.mean([share for _, share in census]))

    print(f"in sight {in_sight(seen):.2f} (behind the column {in_sight(seen_from_behind):.2f}); platform share "
          f"{platform_share(seen):.3f} ({platform_share(seen_from_behind):.3f})")
    assert in_sight(seen) >= 0.8 and platform_share(seen) <= 0.2
    assert in_sight(seen_from_behind) < 0.8 or platform_share(seen_from_behind) > 0.2


def test_an_aborted_recording_leaves_no_file(episode, tmp_path):
    episode.skills.settle(0.3)
    episode.close()  # an interrupted episode aborts its recorder
    assert list(tmp_path.iterdir()) == []


def test_a_render_process_that_fails_is_reported_at_close_and_leaves_no_file(episode, tmp_path):
    recorder = episode.video
    recorder._process.kill()  # the render process dies mid-episode
    recorder._process.join()
    episode.skills.settle(0.3)  # the episode goes on
    with pytest.raises(RuntimeError, match="no video"):
        recorder.close()
    episode.video = None
    assert list(tmp_path.iterdir()) == []
