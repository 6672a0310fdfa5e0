"""Free space (a5) against known geometry: the fruit's own stem, its spur branch, hidden neighbours,
the exact geometric truth used for scoring; and flat fruit-coloured things that are not fruit."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pybullet as p
from perception_scenes import add_branch, add_fruit

from perception.camera import CameraModel, look_at
from perception.capture import capture, tiny_renderer
from perception.free_space import FreeSpaceSettings, approach_directions, block_by_neighbours
from perception.pipeline import perceive_frame
from perception.types import ApproachClearance, SpeciesPrior
from workcell.commands.perceive import true_free_space

CAMERA = CameraModel(640, 480, 60.0, 0.05, 4.0)
APPLE = SpeciesPrior("apple", (0.72, 0.11, 0.10), 840.0, 0.0587, 0.0925, aspect_ratio=0.94)
RED = (0.72, 0.11, 0.10, 1.0)
WOOD = (0.42, 0.27, 0.14, 1.0)
CAMERA_AT = np.zeros(3)
LOOK_X = look_at(CAMERA_AT, [1.0, 0.0, 0.0])
ALONG_Y = p.getQuaternionFromEuler([np.pi / 2, 0, 0])  # a cylinder's axis turned from z onto y


def _perceive(client, priors=(APPLE,)):
    return perceive_frame(capture(client, CAMERA, LOOK_X, tiny_renderer(client)), priors)


def _front(measurement):
    return next(c for c in measurement.free_directions if c.name == "front")


def test_the_fruits_own_stem_does_not_block_but_its_spur_branch_does(client):
    """A stem straight up from the fruit is what the hand detaches; the wood it hangs from is an obstacle."""
    centre = np.array([0.8, 0.0, 0.0])
    stem_top_m = 0.035 + 0.025
    add_fruit(client, centre, 0.07, RED)
    add_branch(client, centre + [0, 0, 0.035 + 0.0125], 0.025, radius_m=0.0015, rgba=WOOD)  # its stem
    (q,) = _perceive(client)
    assert _front(q.measurement).free, q.measurement.free_directions

    add_branch(client, centre + [0.0, 0.0, stem_top_m + 0.008], 0.5, radius_m=0.008, rgba=WOOD,
               orientation_xyzw=ALONG_Y)  # the spur, across, 68 mm above the centre: inside the 75 mm hand
    (q,) = _perceive(client)
    assert not _front(q.measurement).free and _front(q.measurement).clearance_m < 0.01


def test_true_free_space_is_exact_where_sample_rays_would_miss(client):
    """A thin branch between where rays would run still blocks the hand's solid cylinder."""
    settings = FreeSpaceSettings()
    centre = np.array([0.8, 0.0, 0.0])
    own = add_fruit(client, centre, 0.07, RED).body_id
    assert all(true_free_space(client, centre, CAMERA_AT, own, settings).values())
    # 4 mm across, 62 mm above the axis, 60 mm toward the camera: inside the front cylinder only.
    add_branch(client, centre + [-0.06, 0.0, 0.062], 0.04, radius_m=0.002, orientation_xyzw=ALONG_Y)
    truth = true_free_space(client, centre, CAMERA_AT, own, settings)
    assert truth["front"] is False
    assert truth["t45_down"] is True


def test_a_neighbour_counts_as_a_solid_ball():
    settings = FreeSpaceSettings()
    centre = np.zeros(3)
    named = approach_directions(centre, np.array([-1.0, 0.0, 0.0]), settings.tilts_deg, settings.azimuth_count)
    clear = tuple(ApproachClearance(n, tuple(d), settings.approach_length_m - 0.035, True) for n, d in named)
    # A fruit of 35 mm radius beside ours (y = 0.09 m), 20 mm toward the camera: its ball enters the
    # front cylinder's side (0.09 - 0.035 < 0.075) whatever the camera saw of it.
    neighbour = [(np.array([-0.02, 0.09, 0.0]), 0.035)]
    out = {c.name: c for c in block_by_neighbours(clear, centre, 0.035, neighbour, settings)}
    assert not out["front"].free and out["front"].clearance_m == 0.0
    far = [(np.array([-0.02, 0.25, 0.0]), 0.035)]
    assert block_by_neighbours(clear, centre, 0.035, far, settings) == clear


def test_the_robots_orange_fingers_are_not_citrus(client):
    """The hand's finger links are orange boxes; camera 0 of the citrus platform sees them. Their blobs fit
    an ellipsoid only 2-4x better than a plane (a fruit cap: 9x and more), so they are dropped as flat."""
    from workcell.perception_setup import perception_settings, platform_camera, platform_poses, species_priors
    from workcell.robot import Robot
    from workcell.scenario import load_scenario

    scenario = load_scenario("citrus")
    Robot(client, scenario.platform.position_m, scenario.platform.yaw_rad)
    frame = capture(client, platform_camera(scenario), platform_poses(scenario)[0], tiny_renderer(client))
    priors, settings = species_priors(scenario), perception_settings(scenario)
    assert perceive_frame(frame, priors, settings) == []
    lenient = replace(settings, measure=replace(settings.measure, min_curvature_evidence=0.0))
    assert len(perceive_frame(frame, priors, lenient)) >= 1  # what the flatness test removes
