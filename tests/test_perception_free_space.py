"""Free space (a5) against known geometry: the fruit's own stem, its spur branch seen and hidden behind a
leaf, hidden neighbours, the exact geometric truth used for scoring; and flat fruit-coloured things that
are not fruit."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pybullet as p

from perception.camera import CameraModel, look_at
from perception.capture import capture, tiny_renderer
from perception.free_space import FreeSpaceSettings, approach_directions, block_by_neighbours
from perception.measure import MeasureSettings
from perception.pipeline import PerceptionSettings, perceive_frame
from perception.types import ApproachClearance, SpeciesPrior
from workcell.bench.perception import true_free_space
from workcell.bench.synthetic_scenes import add_branch, add_fruit, add_leaf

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
    from workcell.core.scenario import load_scenario
    from workcell.robot.arm import Robot
    from workcell.skills.sensing import perception_settings, platform_camera, platform_poses, species_priors

    scenario = load_scenario("citrus")
    Robot(client, scenario.platform.position_m, scenario.platform.yaw_rad)
    frame = capture(client, platform_camera(scenario), platform_poses(scenario)[0], tiny_renderer(client))
    priors, settings = species_priors(scenario), perception_settings(scenario)
    assert perceive_frame(frame, priors, settings) == []
    lenient = replace(settings, measure=replace(settings.measure, min_curvature_evidence=0.0))
    assert len(perceive_frame(frame, priors, lenient)) >= 1  # what the flatness test removes


def _capsule(client, start_m, end_m, radius_m):
    """A branch from ``start_m`` to ``end_m`` as a body and as the numbers the analytic truth reads."""
    from workcell.bench.perception import WoodCapsules

    start, end = np.asarray(start_m, dtype=float), np.asarray(end_m, dtype=float)
    d = (end - start) / np.linalg.norm(end - start)
    axis = np.cross([0.0, 0.0, 1.0], d)
    quat = p.getQuaternionFromAxisAngle((axis / np.linalg.norm(axis)).tolist(), float(np.arccos(d[2])))
    body = add_branch(client, 0.5 * (start + end), float(np.linalg.norm(end - start)), radius_m=radius_m,
                      rgba=WOOD, orientation_xyzw=quat)
    return WoodCapsules(body, start[None], end[None], np.array([radius_m]))


def test_the_truth_exempts_the_stems_join_to_its_spur_but_not_the_spur_beyond(client):
    """The spur's end at the stem's top lies inside every level cylinder; the hand closes below it, so
    only the spur beyond the stem's column may block (as in the estimate)."""
    settings = FreeSpaceSettings()
    centre = np.array([0.8, 0.0, 0.0])
    own = add_fruit(client, centre, 0.07, RED).body_id
    top = centre + [0.0, 0.0, 0.045]
    back = (_capsule(client, top, top + [0.25, 0.0, 0.05], 0.006),)  # into the tree, away from the camera
    exempt = true_free_space(client, centre, CAMERA_AT, own, settings, half_height_m=0.035, wood=back)
    assert exempt["front"] and exempt["t25_left"] and exempt["t45_down"], exempt
    assert not true_free_space(client, centre, CAMERA_AT, own, settings)["front"]  # Bullet, nothing exempt
    p.removeBody(back[0].body_id, physicsClientId=client)
    toward = (_capsule(client, top, top + [-0.25, 0.0, 0.05], 0.006),)  # out toward the camera, over the fruit
    truth = true_free_space(client, centre, CAMERA_AT, own, settings, half_height_m=0.035, wood=toward)
    assert not truth["front"] and not truth["t25_up"] and truth["t65_down"], truth


def test_a_spur_hidden_by_a_leaf_blocks_the_directions_it_may_run_through(client):
    """A spur leaves the stem's top to the left behind a leaf: the depth image shows no obstacle there.
    Every straight path from the stem's top that the camera cannot rule out may hold it, so the left and
    rising directions are blocked, and the falling ones, on the side the camera sees through, stay free."""
    leaf_rgb = (0.16, 0.42, 0.12)
    settings = FreeSpaceSettings(ignore_leaves=True, leaf_colour_rgb=leaf_rgb)
    centre = np.array([0.8, 0.0, 0.0])
    own = add_fruit(client, centre, 0.07, RED).body_id
    top = centre + [0.0, 0.0, 0.045]
    spur = _capsule(client, top, top + 0.25 * np.array([0.3, -1.0, 0.2]) / np.linalg.norm([0.3, -1.0, 0.2]), 0.006)
    add_leaf(client, [0.72, -0.14, 0.09], size_m=(0.002, 0.32, 0.12), rgba=(*leaf_rgb, 1.0))  # hides it
    frame = capture(client, CAMERA, LOOK_X, tiny_renderer(client))
    truth = true_free_space(client, centre, CAMERA_AT, own, settings, half_height_m=0.035, wood=(spur,))
    assert not truth["t45_left"] and truth["t45_down_right"], truth

    def verdicts(hidden_spur):
        measure = MeasureSettings(free_space=replace(settings, hidden_spur=hidden_spur))
        (q,) = perceive_frame(frame, (APPLE,), PerceptionSettings(measure=measure))
        return {c.name: c.free for c in q.measurement.free_directions}

    trusting, wary = verdicts(False), verdicts(True)
    false_free = [k for k in truth if trusting[k] and not truth[k]]
    assert "t45_left" in false_free  # unseen space trusted as free: the hidden spur is missed
    assert not any(wary[k] and not truth[k] for k in truth), wary
    assert wary["t45_down_right"] and wary["t25_down"]
