"""The robot's occupancy map from depth (perception/occupancy.py): ray casting on synthetic and rendered
frames, the box cover the planner gets, and the robot's own body kept out of the map."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from perception.camera import CameraModel, look_at
from perception.capture import capture, tiny_renderer
from perception.occupancy import FOLIAGE, OTHER, OccupancyMap, OccupancySettings, boxes
from perception.types import Frame

CAMERA = CameraModel(160, 120, 60.0, 0.05, 4.0)
EYE_M = np.array([0.0, 0.0, 1.0])
LOOKING_ALONG_X = look_at(EYE_M, EYE_M + [1.0, 0.0, 0.0], np.array([0.0, 0.0, 1.0]))


def _wall_frame(depth_m: float) -> Frame:
    """A camera at EYE_M looking along +x at a wall ``depth_m`` away (depth along the optical axis)."""
    depth = np.full((CAMERA.height_px, CAMERA.width_px), depth_m, dtype=np.float32)
    rgb = np.zeros((CAMERA.height_px, CAMERA.width_px, 3), dtype=np.uint8)
    return Frame(rgb, depth, CAMERA.intrinsic_cv, LOOKING_ALONG_X, "synthetic")


def _map() -> OccupancyMap:
    return OccupancyMap([-0.2, -1.0, 0.0], [2.8, 1.0, 2.0], OccupancySettings(pixel_stride=2))


def test_a_wall_is_occupied_the_air_before_it_free_and_behind_it_unknown():
    m = _map()
    m.integrate(_wall_frame(1.0))
    states = m.state_at(np.array([[1.005, 0.0, 1.0], [0.5, 0.0, 1.0], [0.95 - 0.02, 0.1, 1.05], [1.3, 0.0, 1.0],
                                  [0.5, 0.0, 0.2]]))
    # on the wall; half way; just in front of it; behind it; outside the view (below it)
    assert states.tolist() == [2, 1, 1, 0, 0]


def test_nothing_in_view_clears_to_the_trusted_range_and_marks_nothing():
    m = _map()
    m.integrate(_wall_frame(np.inf))
    assert not m.occupied().any()
    assert m.state_at(np.array([[2.3, 0.0, 1.0]])).tolist() == [1]
    assert m.state_at(np.array([[2.7, 0.0, 1.0]])).tolist() == [0]  # beyond max_range_m (2.5 m)


def test_a_voxel_changes_its_mind_after_enough_looks_through_it():
    """A wall that went away (a fruit picked, a branch pushed aside) is cleared by rays passing through
    its place; one look is not enough against several hits (the clamped log-odds)."""
    m = _map()
    for _ in range(3):
        m.integrate(_wall_frame(1.0))
    on_wall = np.array([[1.005, 0.0, 1.0]])
    m.integrate(_wall_frame(2.0))
    assert m.state_at(on_wall).tolist() == [2]
    for _ in range(6):
        m.integrate(_wall_frame(2.0))
    assert m.state_at(on_wall).tolist() == [1]


def test_ignored_pixels_mark_nothing_and_labels_go_with_their_hits():
    m = _map()
    frame = _wall_frame(1.0)
    ignore = np.zeros(frame.depth_m.shape, dtype=bool)
    ignore[:, : CAMERA.width_px // 2] = True  # the left half is "the robot"
    labels = np.full(frame.depth_m.shape, FOLIAGE, dtype=np.uint8)
    m.integrate(frame, labels, ignore=ignore)
    occupied = m.centres_m(np.nonzero(m.occupied()))
    assert len(occupied) > 0
    assert np.all(occupied[:, 1] <= 0.02)  # optical x is world -y: the ignored left half is +y
    assert np.all(m.majority_class()[m.occupied()] == FOLIAGE)
    assert not np.any(m.majority_class()[m.occupied()] == OTHER)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_boxes_cover_the_mask_exactly(seed):
    mask = np.random.default_rng(seed).random((17, 13, 11)) < 0.35
    mask[2:9, 3:12, 1:7] = True  # a block, which should merge into few boxes
    lo, hi = boxes(mask)
    cover = np.zeros(mask.shape, dtype=int)
    for a, b in zip(lo, hi, strict=True):
        cover[a[0]:b[0], a[1]:b[1], a[2]:b[2]] += 1
    assert np.array_equal(cover > 0, mask)
    assert cover.max() == 1  # disjoint: no voxel covered twice
    assert len(lo) < mask.sum() / 2


def test_boxes_of_an_empty_mask():
    lo, hi = boxes(np.zeros((4, 4, 4), dtype=bool))
    assert lo.shape == hi.shape == (0, 3)


def test_a_rendered_box_lands_in_the_map_where_it_stands():
    """Real pybullet rendering: a 0.3 m cube 1.2 m in front of the camera. Its seen face is occupied
    within a voxel of where it is, its inside unknown, the air in front free; nothing else is hit."""
    client = p.connect(p.DIRECT)
    try:
        half = 0.15
        centre = np.array([1.2 + half, 0.05, 1.0])
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=[half] * 3, physicsClientId=client)
        visual = p.createVisualShape(p.GEOM_BOX, halfExtents=[half] * 3, rgbaColor=[0.4, 0.3, 0.2, 1],
                                     physicsClientId=client)
        p.createMultiBody(0, shape, visual, basePosition=centre.tolist(), physicsClientId=client)
        frame = capture(client, CameraModel(320, 240, 60.0, 0.05, 4.0), LOOKING_ALONG_X, tiny_renderer(client))
    finally:
        p.disconnect(client)
    m = _map()
    m.integrate(frame)
    occupied = m.centres_m(np.nonzero(m.occupied()))
    v = m.settings.voxel_m
    assert len(occupied) > 100
    outside = np.max(np.abs(occupied - centre) - half, axis=1)
    assert np.all(outside < v)  # every hit on the cube (its surface, within a voxel)
    assert np.all(occupied[:, 0] < centre[0] - half + 2 * v)  # only its face toward the camera
    assert m.state_at(np.array([centre])).tolist() == [0]
    assert m.state_at(np.array([[0.8, 0.05, 1.0]])).tolist() == [1]


def test_space_the_body_was_in_turns_free_but_seen_evidence_stays():
    occupancy = _map()
    occupancy.integrate(_wall_frame(1.5))
    wall = EYE_M + [1.5, 0.0, 0.0]
    behind = EYE_M + [2.0, 0.0, 0.0]
    assert occupancy.state_at(np.stack([wall, behind])).tolist() == [2, 0]
    version, carves = occupancy.version, occupancy.carves
    assert occupancy.mark_free_unknown(np.stack([wall, behind]))
    assert occupancy.state_at(np.stack([wall, behind])).tolist() == [2, 1]  # the wall's hits keep it
    assert (occupancy.version, occupancy.carves) == (version, carves + 1)  # the evidence is the same
    assert not occupancy.mark_free_unknown(behind[None])  # nothing new: the planner's world is not rebuilt
    assert occupancy.carves == carves + 1


def test_a_felt_contact_marks_its_ball_but_not_inside_the_boxes_left_out():
    occupancy = _map()
    centre = np.array([1.0, 0.0, 1.0])
    keep_lo, keep_hi = np.array([[1.0, -0.1, 0.9]]), np.array([[1.1, 0.1, 1.1]])  # the ball's +x half
    assert occupancy.mark_occupied_ball(centre, 0.03, outside=(keep_lo, keep_hi))
    assert occupancy.state_at(np.stack([centre - [0.02, 0, 0], centre + [0.02, 0, 0]])).tolist() == [2, 0]
    version = occupancy.version
    assert not occupancy.mark_occupied_ball(centre + [0.05, 0, 0], 0.03, outside=(keep_lo, keep_hi))
    assert occupancy.version == version
