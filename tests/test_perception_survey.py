"""The platform survey on the real shipped scenes: every camera, merged views, and the perceive command.

TinyRenderer is used because it draws every fruit at its own size (see docs/perception.md on the EGL
plugin's mesh cache); one seed per scenario keeps this under a minute.
"""

from __future__ import annotations

import json

import numpy as np
import pybullet as p
import pytest

from perception.capture import capture_with_truth, tiny_renderer
from perception.pipeline import join_detections, same_fruit
from workcell.bench.perception import truth_views
from workcell.core.scenario import load_scenario
from workcell.skills.sensing import (
    merge_views,
    perception_settings,
    platform_camera,
    platform_poses,
    species_priors,
    survey,
    survey_views,
    sweep_poses,
)
from workcell.world.scene import build


@pytest.fixture(params=["apple", "citrus"])
def built(request):
    scenario = load_scenario(request.param)
    client = p.connect(p.DIRECT)
    try:
        renderer = tiny_renderer(client)
        scene = build(client, scenario, np.random.default_rng(5), seed=5, with_robot=False)
        yield client, scenario, scene, renderer
    finally:
        p.disconnect(physicsClientId=client)


@pytest.mark.slow
def test_survey_sees_every_fruit_once_and_sizes_it(built):
    client, scenario, scene, renderer = built
    priors, settings = species_priors(scenario), perception_settings(scenario)
    views = survey_views(client, scenario, renderer, priors, settings)
    assert len(views.frames) == len(platform_poses(scenario)) == len(scenario.camera.platform.stack_heights_m)
    percepts = views.percepts
    # Scoring only: the nearest true fruit of every merged percept.
    truth = {f.id: f for f in scene.fruits}
    nearest = []
    for q in percepts:
        c = np.asarray(q.measurement.centre_world_m)
        f = min(scene.fruits, key=lambda f: float(np.linalg.norm(f.position_m() - c)))
        if np.linalg.norm(f.position_m() - c) < 0.01:
            nearest.append(f.id)
    assert len(nearest) == len(set(nearest)), "a fruit was reported twice after merging"
    # Recall as the issue defines it: of the fruit more than half visible to at least one camera (scoring
    # only: pybullet's mask), at least 95 % are found. Fruit hidden behind branches and leaves from every
    # camera cannot be asked of any camera (citrus seed 5: about a sixth of the fruit).
    best_view: dict[str, float] = {}
    for frame in views.frames:
        _, seg = capture_with_truth(client, platform_camera(scenario), frame.world_from_camera, renderer)
        for view in truth_views(frame, seg, scene.fruits).values():
            best_view[view.fruit_id] = max(best_view.get(view.fruit_id, 0.0), view.visible_fraction)
    seen = {fid for fid, v in best_view.items() if v > 0.5}
    assert len(seen) >= 0.5 * len(truth)  # the cameras do see the canopy
    assert len(seen & set(nearest)) >= 0.95 * len(seen)
    assert len(nearest) >= len(percepts) - 1  # at most one percept that is no fruit
    errors = [abs(q.measurement.diameter_m - truth[fid].true_diameter_m)
              for q, fid in zip(percepts, nearest, strict=False) if q.measurement.visible_fraction > 0.5]
    assert np.median(errors) < 1.5e-3
    # survey() is the same list without the per-camera detail.
    assert len(survey(client, scenario, renderer, priors, settings)) == len(percepts)


def test_sweep_views_stand_in_the_aisle_and_look_into_the_working_section(built):
    """Two columns of views in front of the section, rows covering its height, each looking into the
    canopy and across it (its optical axis meets the section's face within the section, on the far side)."""
    _, scenario, _, _ = built
    section = scenario.episode.working_section
    lo, hi = np.asarray(section.min_m), np.asarray(section.max_m)
    views = sweep_poses(scenario)
    rows = sorted({round(float(v[2, 3]), 6) for v in views})
    assert len(views) == 2 * len(rows) >= 4
    assert rows[0] > lo[2] and rows[-1] < hi[2] and rows[1] - rows[0] <= 0.8 + 1e-9
    for view in views:
        eye, axis = view[:3, 3], view[:3, 2]
        assert eye[0] < lo[0] and lo[1] < eye[1] < hi[1]  # in the aisle, in front of the section
        assert axis[0] > 0.7 and abs(axis[2]) < 1e-9  # into the canopy, level
        hit = eye + axis * (lo[0] - eye[0]) / axis[0]
        assert lo[1] < hit[1] < hi[1]
        assert np.sign(axis[1]) == -np.sign(eye[1] - 0.5 * (lo[1] + hi[1]))  # across, to the other side
        np.testing.assert_allclose(view[:3, :3].T @ view[:3, :3], np.eye(3), atol=1e-9)


def test_merge_keeps_the_better_view_and_distinct_fruit(built):
    client, scenario, scene, renderer = built
    priors, settings = species_priors(scenario), perception_settings(scenario)
    views = survey_views(client, scenario, renderer, priors, settings)
    per_camera = views.per_camera
    both = [(i, q) for i, qs in enumerate(per_camera) for q in qs]
    merged = merge_views(per_camera)
    assert len(merged) <= len(both)
    for a in range(len(merged)):
        for b in range(a + 1, len(merged)):
            assert not same_fruit(merged[a][1].measurement, merged[b][1].measurement)
    # The same camera list given twice merges to the same fruit.
    assert len(merge_views(list(per_camera) + list(per_camera))) == len(merged)


def test_joined_detection_covers_its_parts(built):
    client, scenario, scene, renderer = built
    views = survey_views(client, scenario, renderer, species_priors(scenario), perception_settings(scenario))
    a, b = views.per_camera[0][0].detection, views.per_camera[0][1].detection
    joined = join_detections([a, b])
    assert joined.area_px == a.area_px + b.area_px  # blobs of one frame never share a pixel
    for det in (a, b):
        rows, cols = det.pixels()
        full = joined.full_mask(480, 640)
        assert full[rows, cols].all()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["apple", "citrus"])
def test_perceive_command_writes_estimates_beside_truth(tmp_path, name):
    from workcell.cli import main

    out, image = tmp_path / "p.json", tmp_path / "p.png"
    assert main(["perceive", name, "--seed", "2", "--json", str(out), "--image", str(image)]) == 0
    doc = json.loads(out.read_text())
    assert len(doc["cameras"]) == len(load_scenario(name).camera.platform.stack_heights_m)
    assert doc["detections"] and image.stat().st_size > 10_000
    for d in doc["detections"]:
        assert {"fruit_id", "estimated_diameter_m", "true_diameter_m", "estimated_position_m", "attributes",
                "visible_fraction", "camera"} <= set(d)
        assert set(d["attributes"]) == {"a1", "a2", "a3", "a4", "a5"}
    assert sum(d["fruit_id"] is not None for d in doc["detections"]) >= 0.9 * doc["summary"]["fruits"]
    assert "missed" in doc and "false_positives" in doc
