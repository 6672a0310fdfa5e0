"""Detection and measurement on synthetic scenes of known geometry, and on degenerate frames."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from perception.camera import CameraModel, look_at
from perception.capture import capture, tiny_renderer
from perception.free_space import FreeSpaceSettings
from perception.measure import MeasureSettings
from perception.pipeline import PerceptionSettings, perceive_frame
from perception.types import SpeciesPrior
from workcell.bench.synthetic_scenes import add_branch, add_fruit, add_leaf

CAMERA = CameraModel(640, 480, 60.0, 0.05, 4.0)
APPLE = SpeciesPrior("apple", (0.72, 0.11, 0.10), 840.0, 0.0587, 0.0925, aspect_ratio=0.94)
LEMON = SpeciesPrior("lemon", (0.93, 0.84, 0.15), 950.0, 0.051, 0.061, aspect_ratio=1.3)
PRIORS = (APPLE, LEMON)
RED = (0.72, 0.11, 0.10, 1.0)
LOOK_X = look_at([0.0, 0.0, 0.0], [1.0, 0.0, 0.0])


def _frame(client, pose=LOOK_X):
    return capture(client, CAMERA, pose, tiny_renderer(client))


def _nearest(percepts, centre):
    return min(percepts, key=lambda q: np.linalg.norm(np.asarray(q.measurement.centre_world_m) - centre))


def test_isolated_fruit_are_measured_to_sub_millimetre(client):
    truth = [add_fruit(client, c, d, RED) for c, d in (
        ([0.6, 0.15, 0.05], 0.062), ([0.9, -0.2, -0.1], 0.081), ([1.15, 0.05, 0.2], 0.072))]
    lemon = add_fruit(client, [0.75, -0.05, -0.15], 0.056, (0.93, 0.84, 0.15, 1.0), "lemon", aspect=1.3)
    percepts = perceive_frame(_frame(client), PRIORS)
    assert len(percepts) == 4
    for fruit in [*truth, lemon]:
        m = _nearest(percepts, fruit.centre_m).measurement
        assert m.species == fruit.species
        assert abs(m.diameter_m - 2 * fruit.semi_axes_m[0]) < 1e-3, m
        assert np.linalg.norm(np.asarray(m.centre_world_m) - fruit.centre_m) < 1e-3
        assert m.visible_fraction > 0.9 and m.rotative and not m.flags
        expected_volume = 4 / 3 * np.pi * np.prod(fruit.semi_axes_m)
        assert m.volume_m3 == pytest.approx(expected_volume, rel=0.05)
    m = _nearest(percepts, lemon.centre_m).measurement
    assert m.dims_m[0] == pytest.approx(2 * lemon.semi_axes_m[2], abs=2e-3)  # the long axis
    assert m.weight_kg == pytest.approx(m.volume_m3 * LEMON.density_kg_m3)


def test_touching_fruit_at_one_depth_are_split(client):
    a = add_fruit(client, [0.8, -0.036, 0.0], 0.07, RED)
    b = add_fruit(client, [0.8, 0.036, 0.0], 0.07, RED)
    percepts = perceive_frame(_frame(client), PRIORS)
    assert len(percepts) == 2
    for fruit in (a, b):
        assert abs(_nearest(percepts, fruit.centre_m).measurement.diameter_m - 0.07) < 2e-3


def test_leaf_occluded_fruit_keeps_its_size_and_reports_less_visibility(client):
    add_fruit(client, [0.9, 0.0, 0.0], 0.075, RED)
    add_leaf(client, [0.85, 0.03, 0.0], size_m=(0.002, 0.05, 0.12))
    percepts = perceive_frame(_frame(client), PRIORS)
    assert len(percepts) == 1
    m = percepts[0].measurement
    assert abs(m.diameter_m - 0.075) < 1.5e-3
    assert 0.3 < m.visible_fraction < 0.85
    front = next(c for c in m.free_directions if c.name == "front")
    assert not front.free and front.clearance_m < 0.05  # the leaf sits in front of the fruit


def test_free_space_sees_a_clear_and_a_crowded_fruit(client):
    clear = add_fruit(client, [0.9, -0.25, 0.0], 0.07, RED)
    crowded = add_fruit(client, [0.9, 0.25, 0.0], 0.07, RED)
    add_branch(client, [0.82, 0.25, 0.06], 0.4, orientation_xyzw=p.getQuaternionFromEuler([np.pi / 2, 0, 0]))
    add_leaf(client, [0.83, 0.25, -0.07], size_m=(0.002, 0.12, 0.03))
    add_leaf(client, [0.83, 0.20, 0.0], size_m=(0.12, 0.002, 0.2))
    add_leaf(client, [0.83, 0.31, 0.0], size_m=(0.12, 0.002, 0.2))
    frame = _frame(client)
    percepts = perceive_frame(frame, PRIORS)
    m_clear = _nearest(percepts, clear.centre_m).measurement
    m_crowded = _nearest(percepts, crowded.centre_m).measurement
    # The fruit itself hides the space just behind its top, where a spur running back into the tree
    # would cross the steeply rising cylinders: those stay blocked; every other direction is free.
    behind_top = {"t45_up", "t45_up_left", "t45_up_right", "t65_up", "t65_up_left", "t65_up_right"}
    assert m_clear.free_space
    assert {c.name for c in m_clear.free_directions if not c.free} <= behind_top, m_clear.free_directions
    assert not m_crowded.free_space
    assert all(c.clearance_m < 0.1 for c in m_crowded.free_directions)
    trusting = PerceptionSettings(measure=MeasureSettings(free_space=FreeSpaceSettings(hidden_spur=False)))
    m_clear = _nearest(perceive_frame(frame, PRIORS, trusting), clear.centre_m).measurement
    assert all(c.free for c in m_clear.free_directions)  # with unseen space trusted, all of them


def test_a_brown_branch_and_green_leaves_are_not_fruit(client):
    add_branch(client, [0.8, 0.0, 0.0], 0.6, orientation_xyzw=p.getQuaternionFromEuler([0.4, 0, 0]))
    add_branch(client, [0.9, 0.2, 0.1], 0.3, radius_m=0.035)
    for i in range(20):
        add_leaf(client, [0.7 + 0.02 * i, -0.3 + 0.03 * i, 0.1 - 0.01 * i],
                 orientation_xyzw=p.getQuaternionFromEuler([0.3 * i, 0.2, 0.1 * i]))
    assert perceive_frame(_frame(client), PRIORS) == []


# --- degenerate frames: no or flagged detections, never a crash -------------------------------------


def test_empty_view_gives_nothing(client):
    assert perceive_frame(_frame(client), PRIORS) == []


def test_a_wall_of_leaves_gives_nothing(client):
    add_leaf(client, [0.5, 0.0, 0.0], size_m=(0.01, 2.0, 2.0))
    frame = _frame(client)
    assert np.isfinite(frame.depth_m).all()
    assert perceive_frame(frame, PRIORS) == []


def test_fruit_cut_by_the_border_is_flagged(client):
    # Half of the fruit lies left of the picture (the image's left edge at this depth is y = 0.46 m).
    add_fruit(client, [0.6, 0.46, 0.0], 0.08, RED)
    percepts = perceive_frame(_frame(client), PRIORS)
    assert len(percepts) <= 1
    for q in percepts:
        assert q.detection.cut_by_border and "cut_by_border" in q.measurement.flags
        assert q.measurement.visible_fraction < 0.8


@pytest.mark.parametrize("inside", ["fruit", "leaf"])
def test_camera_inside_an_object_does_not_crash(client, inside):
    if inside == "fruit":
        add_fruit(client, [0.0, 0.0, 0.0], 0.3, RED)
    else:
        add_leaf(client, [0.0, 0.0, 0.0], size_m=(0.3, 0.3, 0.3))
    add_fruit(client, [0.8, 0.0, 0.0], 0.07, RED)
    percepts = perceive_frame(_frame(client), PRIORS)
    # Seen from inside, a closed mesh shows its far wall (or nothing, with back-face culling).
    for q in percepts:
        assert np.isfinite(q.measurement.diameter_m)


def test_no_priors_and_nan_depth_give_nothing(client):
    add_fruit(client, [0.8, 0.0, 0.0], 0.07, RED)
    frame = _frame(client)
    assert perceive_frame(frame, ()) == []
    broken = type(frame)(frame.rgb, np.full_like(frame.depth_m, np.nan), frame.intrinsic_cv,
                         frame.world_from_camera, frame.renderer)
    assert perceive_frame(broken, PRIORS) == []
