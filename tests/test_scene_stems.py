"""Stems: a fruit detaches only when the load measured at its attachment exceeds its drawn threshold.

The load is applied to the fruit body (an external force along the stem, or a torque about it) and
the stem monitor reads the reaction of the attachment constraint; nothing is scripted. A pull (or
twist) 10 % below the threshold, held for 2 s, must not detach; 10 % above must within 0.5 s.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from workcell.core.scenario import load_scenario
from workcell.world.fruit import KNUCKLE_MASS_KG
from workcell.world.scene import build

G = 9.81


@pytest.fixture(scope="module", params=["apple", "citrus"])
def scenario(request):
    return load_scenario(request.param)


def _scene(client, scenario, seed=5):
    return build(client, scenario, np.random.default_rng(seed), seed=seed, with_robot=False)


def _pick(scene, k=3):
    """A few fruit spread over the thresholds: weakest, strongest and a middle one."""
    by_force = sorted(scene.fruits, key=lambda f: f.detach_force_n)
    return [by_force[0], by_force[len(by_force) // 2], by_force[-1]][:k]


def _hold_pull(scene, fruit, tension_n, duration_s):
    """Pull straight down so that the stem's tension is ``tension_n`` (weight included)."""
    weight = (fruit.mass_kg + 2 * KNUCKLE_MASS_KG) * G
    pull = tension_n - weight
    assert pull > 0

    def detached():
        return not fruit.attached

    start = scene.sim.sim_time_s

    def apply(sim):
        if fruit.attached:
            p.applyExternalForce(fruit.body_id, -1, (0.0, 0.0, -pull), tuple(fruit.position_m()), p.WORLD_FRAME,
                                 physicsClientId=scene.client)

    fruit.wake()
    scene.sim.hooks.insert(0, apply)  # before the monitor: applied forces act in the next step
    apply(scene.sim)
    try:
        broke = scene.sim.run_for(duration_s, until=detached)
    finally:
        scene.sim.remove_hook(apply)
    return broke, scene.sim.sim_time_s - start


def _hold_twist(scene, fruit, torque_nm, duration_s):
    start = scene.sim.sim_time_s

    def apply(sim):
        if fruit.attached:
            p.applyExternalTorque(fruit.body_id, -1, (0.0, 0.0, torque_nm), p.WORLD_FRAME,
                                  physicsClientId=scene.client)

    fruit.wake()
    scene.sim.hooks.insert(0, apply)
    apply(scene.sim)
    try:
        broke = scene.sim.run_for(duration_s, until=lambda: not fruit.attached)
    finally:
        scene.sim.remove_hook(apply)
    return broke, scene.sim.sim_time_s - start


def test_pull_below_threshold_holds_and_above_detaches(client, scenario):
    scene = _scene(client, scenario)
    for fruit in _pick(scene):
        broke, _ = _hold_pull(scene, fruit, 0.9 * fruit.detach_force_n, 2.0)
        assert not broke and fruit.attached, f"{fruit} detached at 90 % of {fruit.detach_force_n:.1f} N"
        broke, elapsed = _hold_pull(scene, fruit, 1.1 * fruit.detach_force_n, 0.5)
        assert broke and not fruit.attached, f"{fruit} held at 110 % of {fruit.detach_force_n:.1f} N"
        assert elapsed <= 0.5
        event = scene.detach_events[-1]
        assert event.fruit_id == fruit.id and event.cause == "pull"
        assert fruit.detach_force_n < event.force_n < 1.1 * fruit.detach_force_n + 0.5


def test_twist_below_threshold_holds_and_above_detaches(client, scenario):
    scene = _scene(client, scenario)
    for fruit, sign in zip(_pick(scene), (1.0, -1.0, 1.0), strict=True):
        broke, _ = _hold_twist(scene, fruit, sign * 0.9 * fruit.detach_torque_nm, 2.0)
        assert not broke and fruit.attached, f"{fruit} detached at 90 % of {fruit.detach_torque_nm:.3f} N m"
        broke, elapsed = _hold_twist(scene, fruit, sign * 1.1 * fruit.detach_torque_nm, 0.5)
        assert broke and not fruit.attached, f"{fruit} held at 110 % of {fruit.detach_torque_nm:.3f} N m"
        assert elapsed <= 0.5
        event = scene.detach_events[-1]
        assert event.cause == "twist" and event.torque_nm > fruit.detach_torque_nm


def test_detached_fruit_falls_and_the_rest_stay(client, scenario):
    scene = _scene(client, scenario)
    fruit = _pick(scene, 1)[0]
    z0 = fruit.position_m()[2]
    _hold_pull(scene, fruit, 1.2 * fruit.detach_force_n, 0.5)
    assert not fruit.attached
    scene.sim.run_for(0.3)
    assert fruit.position_m()[2] < z0 - 0.1  # it fell
    assert all(f.attached for f in scene.fruits if f is not fruit)


def test_fruit_sways_on_its_stem_and_comes_back(client, scenario):
    """A sideways push swings the fruit about its attachment (it is not welded) without breaking it."""
    scene = _scene(client, scenario)
    fruit = _pick(scene, 1)[0]
    rest = fruit.position_m()
    fruit.wake()
    for _ in range(24):  # 0.1 s sideways push of 1 N
        p.applyExternalForce(fruit.body_id, -1, (0.0, 1.0, 0.0), tuple(fruit.position_m()), p.WORLD_FRAME,
                             physicsClientId=scene.client)
        scene.sim.step()
    moved = np.linalg.norm(fruit.position_m() - rest)
    assert moved > 0.005, f"fruit moved only {1000 * moved:.2f} mm"
    assert np.linalg.norm(fruit.position_m() - fruit.anchor_m) == pytest.approx(
        np.linalg.norm(rest - fruit.anchor_m), abs=1e-3)  # a pendulum about the attachment
    scene.sim.run_for(4.0)
    assert fruit.attached
    assert np.linalg.norm(fruit.position_m() - rest) < 0.003


def test_clip_detaches_without_load(client, scenario):
    scene = _scene(client, scenario)
    fruit = scene.fruits[0]
    event = scene.clip(fruit.id)
    assert event.cause == "clip" and not fruit.attached and fruit.detach_cause == "clip"
    assert event.force_n == pytest.approx(fruit.mass_kg * G, rel=0.05)
    with pytest.raises(ValueError):
        scene.clip(fruit.id)
    methods = {f.detach_method for f in scene.fruits}
    assert methods == ({"pull"} if scenario.name == "apple" else {"clip"})
