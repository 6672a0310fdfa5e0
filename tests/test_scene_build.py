"""Scenes: seeded and reproducible, fruit placed clear of wood and of each other, hanging still,
bins that report their contents, leaves that occlude some fruit partly."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from scenarios import shipped_names
from workcell.core.output import dumps
from workcell.core.scenario import load_scenario
from workcell.core.sim import connect
from workcell.world.scene import build

SEEDS = range(50)


@pytest.fixture(scope="module", params=shipped_names())
def scenario(request):
    return load_scenario(request.param)


def _build(client, scenario, seed, **kw):
    kw.setdefault("with_robot", False)
    return build(client, scenario, np.random.default_rng(seed), seed=seed, **kw)


def _scene_json(scenario, seed):
    client = connect()
    try:
        return dumps(_build(client, scenario, seed, with_robot=True).to_json())
    finally:
        p.disconnect(physicsClientId=client)


def test_same_seed_same_scene_other_seed_other_scene(scenario):
    a, b, c = _scene_json(scenario, 7), _scene_json(scenario, 7), _scene_json(scenario, 8)
    assert a == b
    assert a != c


def test_scene_json_contract(client, scenario):
    scene = _build(client, scenario, 1, with_robot=True)
    doc = scene.to_json()
    assert doc["seed"] == 1 and doc["scenario"] == scenario.name
    assert len(doc["fruits"]) == scenario.orchard.fruit_count
    for f in doc["fruits"]:
        for key in ("id", "species", "position_m", "true_diameter_m", "mass_kg", "detach_force_n"):
            assert key in f
        assert f["grade"] == scenario.grade_of(f["true_diameter_m"])
    assert doc["trees"] and len(doc["bins"]) == len(scenario.grading.grades)
    assert doc["robot_body_id"] == scene.robot.body_id
    assert len({f["id"] for f in doc["fruits"]}) == len(doc["fruits"])


def _penetrations(client, body, others):
    """Contacts with negative distance (pybullet also reports near points)."""
    hits = []
    for other in others:
        for cp in p.getContactPoints(bodyA=body, bodyB=other, physicsClientId=client):
            if cp[8] < 0.0:
                hits.append((other, cp[8]))
    return hits


@pytest.mark.slow
def test_fifty_seeds_build_clear_and_hang_still(scenario):
    """No fruit touches wood, a leaf that collides, a bin or another fruit; after 2 s every fruit hangs
    within 2 mm of where it was built and none fell."""
    ws = scenario.episode.working_section
    for seed in SEEDS:
        client = connect()
        try:
            scene = _build(client, scenario, seed)
            p.performCollisionDetection(physicsClientId=client)
            solid = scene.obstacle_body_ids()
            fruit_ids = scene.fruit_body_ids()
            start = np.array([f.position_m() for f in scene.fruits])
            for fruit in scene.fruits:
                others = [b for b in fruit_ids if b != fruit.body_id]
                hits = _penetrations(client, fruit.body_id, [*solid, *others])
                assert not hits, f"seed {seed}: {fruit} intersects {hits}"
                assert ws.contains(fruit.position_m()), f"seed {seed}: {fruit} outside the working section"
                assert 0.6 <= fruit.position_m()[2] <= 3.5
            scene.sim.run_for(2.0)
            end = np.array([f.position_m() for f in scene.fruits])
            drift = np.linalg.norm(end - start, axis=1)
            assert drift.max() < 0.002, f"seed {seed}: {scene.fruits[int(drift.argmax())]} drifted {drift.max():.4f} m"
            assert all(f.attached for f in scene.fruits), f"seed {seed}: {scene.detach_events}"
        finally:
            p.disconnect(physicsClientId=client)


def test_robot_at_rest_touches_nothing(client, scenario):
    scene = _build(client, scenario, 3, with_robot=True)
    p.performCollisionDetection(physicsClientId=client)
    others = [b for b in (*scene.obstacle_body_ids(), *scene.fruit_body_ids()) if b != scene.ground_id]
    assert not _penetrations(client, scene.robot.body_id, others)


def test_obstacles_exclude_fruit_and_robot_and_follow_the_leaf_setting(client, scenario):
    scene = _build(client, scenario, 2, with_robot=True)
    obstacles = set(scene.obstacle_body_ids())
    assert scene.ground_id in obstacles
    assert {t.wood_body_id for t in scene.trees} <= obstacles
    # Ground bins are obstacles; bins of a rack on the robot are robot links (the planner's self-collision).
    assert {b.body_id for b in scene.bins if b.body_id != scene.robot.body_id} <= obstacles
    assert not obstacles & set(scene.fruit_body_ids())
    assert scene.robot.body_id not in obstacles
    leaves = {b for t in scene.trees for b in t.leaf_body_ids}
    assert leaves and (leaves <= obstacles) == scenario.orchard.leaves.collide


def test_a_dropped_fruit_lands_in_the_bin_it_is_dropped_over(client, scenario):
    scene = _build(client, scenario, 4, with_robot=True)  # bins may ride the robot's lift
    target = scene.bins[-1]
    fruit = scene.fruits[0]
    scene.clip(fruit.id)
    p.resetBasePositionAndOrientation(fruit.body_id, tuple(target.drop_point_m(0.1)), (0, 0, 0, 1),
                                      physicsClientId=client)
    p.resetBaseVelocity(fruit.body_id, (0, 0, 0), (0, 0, 0), physicsClientId=client)
    assert fruit.id not in target.contents()
    scene.sim.run_for(1.5)
    assert target.contents() == [fruit.id]
    assert all(not b.contents() for b in scene.bins if b is not target)
    assert fruit.position_m()[2] < target.rim_height_m  # inside, not balanced on a wall


def test_bins_one_per_grade_beside_the_platform(client, scenario):
    scene = _build(client, scenario, 0, with_robot=True)
    assert [b.grade for b in scene.bins] == [g.label for g in scenario.grading.grades]
    base = np.array(scenario.platform.position_m)
    for b in scene.bins:
        assert 0.15 < np.linalg.norm((np.asarray(b.position_m) - base)[:2]) < 0.9  # beside, within reach
    for f in scene.fruits:
        assert scene.grade_of(f.true_diameter_m) in {b.grade for b in scene.bins}


def test_leaves_occlude_some_fruit_partly_and_never_hide_a_fruit_centre(client, scenario):
    """Render the platform camera with and without the leaves (TinyRenderer, segmentation for truth)."""
    from perception.camera import CameraModel, look_at

    scene = _build(client, scenario, 6)
    cam = scenario.camera.platform
    model = CameraModel.from_config(cam)
    fractions = {}
    for position, target in cam.poses():
        view = model.view_gl(look_at(position, target, np.asarray(cam.up_m)))

        def counts(view=view):
            seg = np.asarray(p.getCameraImage(model.width_px, model.height_px, viewMatrix=view,
                                              projectionMatrix=model.projection_gl, renderer=p.ER_TINY_RENDERER,
                                              physicsClientId=client)[4]).reshape(-1)
            ids, n = np.unique(seg & ((1 << 24) - 1), return_counts=True)
            return dict(zip(ids.tolist(), n.tolist(), strict=True))

        with_leaves = counts()
        leaves = [(b, p.getBasePositionAndOrientation(b, physicsClientId=client))
                  for t in scene.trees for b in t.leaf_body_ids]
        for body, _ in leaves:  # out of the way (the mask ignores transparency)
            p.resetBasePositionAndOrientation(body, (0, 0, -50), (0, 0, 0, 1), physicsClientId=client)
        bare = counts()
        for body, (pos, orn) in leaves:
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=client)
        for f in scene.fruits:
            if bare.get(f.body_id, 0) > 50:
                fractions[(position, f.id)] = with_leaves.get(f.body_id, 0) / bare[f.body_id]
    values = np.array(list(fractions.values()))
    assert len(values) >= 10
    assert np.sum((values > 0.05) & (values < 0.9)) >= 2, sorted(values)  # some fruit partly behind leaves
    best = {}
    for (_, fruit_id), v in fractions.items():
        best[fruit_id] = max(best.get(fruit_id, 0.0), v)
    assert min(best.values()) > 0.0  # but no fruit in view is hidden from every camera


def test_egl_and_tiny_renderers_draw_every_fruit_at_its_own_size(scenario, tmp_path, monkeypatch):
    """The EGL plugin caches meshes by file name and applies meshScale once per name: each fruit and
    leaf must get its own name, or every fruit would be drawn at the first one's size. Same seed on
    two clients, one per renderer: each fruit's pixel count must agree. No mesh files are left behind
    (in a temporary folder of this test's own: other processes building scenes meanwhile, a bench run
    say, have theirs in the system's)."""
    import tempfile
    from pathlib import Path

    from perception.camera import CameraModel, look_at
    from perception.capture import capture_with_truth, select_renderer, tiny_renderer

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    leftovers = set(Path(tempfile.gettempdir()).glob("fruit_workcell_build_*"))
    counts = {}
    for prefer in ("egl", "tiny"):
        client = connect()
        try:
            renderer = select_renderer(client, "auto") if prefer == "egl" else tiny_renderer(client)
            if prefer == "egl" and renderer.name != "egl":
                pytest.skip("the EGL plugin does not load here")
            scene = _build(client, scenario, 11)
            cam = scenario.camera.platform
            position, target = cam.poses()[len(cam.poses()) // 2]
            _, seg = capture_with_truth(client, CameraModel.from_config(cam), look_at(position, target), renderer)
            ids, n = np.unique(seg[seg >= 0] & ((1 << 24) - 1), return_counts=True)
            pixels = dict(zip(ids.tolist(), n.tolist(), strict=True))
            counts[prefer] = {f.id: pixels.get(f.body_id, 0) for f in scene.fruits}
        finally:
            p.disconnect(physicsClientId=client)
    both = [k for k in counts["egl"] if counts["egl"][k] > 200 and counts["tiny"][k] > 200]
    assert len(both) >= 5
    ratio = np.array([counts["egl"][k] / counts["tiny"][k] for k in both])
    assert np.all(np.abs(ratio - 1.0) < 0.12), dict(zip(both, ratio.round(3), strict=True))
    assert set(Path(tempfile.gettempdir()).glob("fruit_workcell_build_*")) <= leftovers


def test_the_fruit_at_a_measured_centre_is_the_one_around_it_not_one_in_front(client):
    """Every fruit's centre picks its own body, also where a single ray from the robot's side first meets
    a neighbour hanging in front (apple seed 15 has one: a pull-back once counted the held fruit as wood)."""
    scene = _build(client, load_scenario("apple"), 15)
    in_front = 0
    for f in scene.fruits:
        centre = f.position_m()
        assert scene.fruit_body_at(centre) == f.body_id, f.id
        first = p.rayTest((centre - [0.2, 0.0, 0.0]).tolist(), centre.tolist(), physicsClientId=client)[0][0]
        in_front += first != f.body_id and first in scene.fruit_body_ids()
    assert in_front >= 1
    assert scene.fruit_body_at(np.array([0.0, 0.0, 5.0])) is None
