"""Sleeping bodies: the scene's static bodies sleep and ignore each other, yet everything that moves
still meets them, and a sleeping fruit still wakes when struck (by a ball here; a swinging neighbour or a
finger wakes it the same way: any awake body's contact) and breaks when pulled.

Each test lets the scene settle first (Bullet puts a body to sleep after 2 s still), so the hanging
fruit are asleep when the action starts: the state an episode is in while the arm works on one fruit.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from workcell.core.scenario import load_scenario
from workcell.world.fruit import KNUCKLE_MASS_KG
from workcell.world.scene import build

SETTLE_S = 3.0


@pytest.fixture(scope="module", params=["apple", "citrus"])
def scenario(request):
    return load_scenario(request.param)


def _settled_scene(client, scenario, seed=2):
    scene = build(client, scenario, np.random.default_rng(seed), seed=seed, with_robot=False)
    scene.sim.run_for(SETTLE_S)
    return scene


def _nearest_fruit(scene, point_m):
    return min(scene.fruits, key=lambda f: float(np.linalg.norm(f.position_m() - point_m)))


def _throw_ball(client, from_m, to_m, speed_m_s=3.0, radius_m=0.03, mass_kg=0.3):
    shape = p.createCollisionShape(p.GEOM_SPHERE, radius=radius_m, physicsClientId=client)
    ball = p.createMultiBody(mass_kg, shape, basePosition=tuple(from_m), physicsClientId=client)
    direction = (np.asarray(to_m) - from_m) / np.linalg.norm(np.asarray(to_m) - from_m)
    p.resetBaseVelocity(ball, tuple(speed_m_s * direction), physicsClientId=client)
    return ball


def test_a_sleeping_fruit_struck_by_a_ball_wakes_and_swings(client, scenario):
    scene = _settled_scene(client, scenario)
    fruit = min(scene.fruits, key=lambda f: f.position_m()[0])  # the one nearest the alley
    rest = fruit.position_m()
    assert np.linalg.norm(fruit.velocity_m_s()) == 0.0  # asleep (Bullet zeroes a sleeping body's velocity)
    _throw_ball(client, rest - (0.25, 0.0, 0.0), rest)
    scene.sim.run_for(0.3)
    moved = np.linalg.norm(fruit.position_m() - rest)
    assert moved > 0.005, f"the struck fruit moved only {1000 * moved:.2f} mm"
    assert fruit.attached
    scene.sim.run_for(3.0)  # it sways back
    assert np.linalg.norm(fruit.position_m() - rest) < 0.005


def test_a_sleeping_fruit_pulled_past_its_threshold_breaks(client, scenario):
    scene = _settled_scene(client, scenario)
    fruit = min(scene.fruits, key=lambda f: f.detach_force_n)
    pull = 1.2 * fruit.detach_force_n - (fruit.mass_kg + 2 * KNUCKLE_MASS_KG) * 9.81

    def apply(sim):
        if fruit.attached:
            p.applyExternalForce(fruit.body_id, -1, (0.0, 0.0, -pull), tuple(fruit.position_m()), p.WORLD_FRAME,
                                 physicsClientId=client)

    fruit.wake()
    scene.sim.hooks.insert(0, apply)
    apply(scene.sim)
    assert scene.sim.run_for(0.5, until=lambda: not fruit.attached)
    scene.sim.remove_hook(apply)
    scene.sim.run_for(2.0)  # it falls onto the sleeping ground and rests there, not through it
    z = fruit.position_m()[2]
    assert 0.0 < z < max(fruit.true_dims_m), f"fruit centre at z = {z:.3f} m"


def test_static_bodies_still_meet_rays_and_query_shapes(client, scenario):
    """Filtering the static bodies against each other must not hide them from rays (cameras, perception
    checks) or from closest-point queries with a free shape (the free-space test)."""
    scene = _settled_scene(client, scenario)
    tree = scene.trees[0]
    base = np.asarray(tree.position_m)
    hit = p.rayTest((base[0] - 2.0, base[1], 0.3), (base[0] + 2.0, base[1], 0.3), physicsClientId=client)[0]
    assert hit[0] == tree.wood_body_id
    ground = p.rayTest((base[0] - 1.0, base[1] + 0.3, 1.0), (base[0] - 1.0, base[1] + 0.3, -1.0),
                       physicsClientId=client)[0]
    assert ground[0] == scene.ground_id
    probe = p.createCollisionShape(p.GEOM_SPHERE, radius=0.05, physicsClientId=client)
    points = p.getClosestPoints(bodyA=-1, bodyB=tree.wood_body_id, distance=0.0, collisionShapeA=probe,
                                collisionShapePositionA=(base[0], base[1], 0.3), physicsClientId=client)
    assert points and min(pt[8] for pt in points) < 0.0
