"""The planning world (a second DIRECT client with static, inflated copies) on the shipped apple scene.

What it must do: leave the simulated world untouched; copy *all* the wood (and so must the simulated
trees: a single compound once kept only its first 16 capsules, tested here); be at
least as strict as the simulated world; keep valid states ``clearance_m`` from the obstacles; follow
fruit that sway or are picked; and let the checker keep speaking in simulated body ids.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from planning import CollisionChecker, plan
from planning.checker_model import MAX_MOTION_STEP_M, TargetAllowance
from workcell.core.scenario import load_scenario
from workcell.core.sim import connect
from workcell.robot.arm import disabled_collision_pairs
from workcell.world.planning_world import PARKED_FRUIT_M, PlanningWorld
from workcell.world.scene import build


@pytest.fixture(scope="module")
def apple():
    client = connect()
    scene = build(client, load_scenario("apple"), np.random.default_rng(0), seed=0)
    pairs = disabled_collision_pairs(scene.robot.spec.srdf_path)
    obstacles = tuple(scene.obstacle_body_ids()) + tuple(scene.fruit_body_ids())
    yield client, scene, pairs, obstacles
    p.disconnect(physicsClientId=client)


def _near_ready(scene, checker: CollisionChecker, rng: np.random.Generator, n: int) -> np.ndarray:
    ready = np.asarray(scene.robot.spec.keyframes["ready"], dtype=float)
    return np.clip(ready + rng.normal(0.0, 0.4, size=(n, len(ready))), checker.lower, checker.upper)


def _snapshot(client: int):
    out = []
    for i in range(p.getNumBodies(physicsClientId=client)):
        b = p.getBodyUniqueId(i, physicsClientId=client)
        out.append(p.getBasePositionAndOrientation(b, physicsClientId=client))
        out.extend(p.getJointState(b, j, physicsClientId=client)[:2]
                   for j in range(p.getNumJoints(b, physicsClientId=client)))
    return out


def test_the_simulated_world_is_left_untouched(apple):
    client, scene, pairs, obstacles = apple
    before = _snapshot(client), p.getNumBodies(physicsClientId=client)
    with PlanningWorld.from_scene(scene, 0.01) as world:
        checker = CollisionChecker(client, scene.robot, obstacles, pairs, world=world)
        rng = np.random.default_rng(3)
        for q in _near_ready(scene, checker, rng, 100):
            checker.is_valid(q)
        checker.attach_sphere(0.04, (0.0, 0.0, 0.05))
        checker.is_valid(scene.robot.spec.keyframes["ready"])
        checker.close()
    assert (_snapshot(client), p.getNumBodies(physicsClientId=client)) == before


def test_every_wood_segment_is_copied(apple):
    """A ray across the middle of every wood capsule hits the copy, and the simulated tree."""
    client, scene, _, _ = apple
    with PlanningWorld.from_scene(scene, 0.0) as world:
        for tree in scene.trees:
            a, b, r = tree.geometry.arrays()
            hits_world = hits_sim = 0
            for aa, bb in zip(a, b, strict=True):
                mid, axis = 0.5 * (aa + bb), (bb - aa) / np.linalg.norm(bb - aa)
                across = np.cross(axis, [0.0, 0.0, 1.0])
                across = across / np.linalg.norm(across) if np.linalg.norm(across) > 1e-6 else np.array([1.0, 0, 0])
                ray = ((mid + 0.3 * across).tolist(), (mid - 0.3 * across).tolist())
                hit = p.rayTest(*ray, physicsClientId=world.client)[0][0]
                hits_world += world.sim_body_of.get(hit) == tree.wood_body_id
                hits_sim += p.rayTest(*ray, physicsClientId=client)[0][0] == tree.wood_body_id
            assert hits_world == len(r), tree.name
            assert hits_sim == len(r), tree.name  # the simulated tree too (it once kept only 16 capsules)


def test_at_least_as_strict_as_the_simulated_world(apple):
    """Every state in collision in the simulated world is in collision in the planning world."""
    client, scene, pairs, obstacles = apple
    rng = np.random.default_rng(7)
    with PlanningWorld.from_scene(scene, 0.0) as world:
        in_world = CollisionChecker(client, scene.robot, obstacles, pairs, world=world)
        in_sim = CollisionChecker(client, scene.robot, obstacles, pairs)
        states = _near_ready(scene, in_sim, rng, 300)
        with in_sim.session():
            sim_valid = np.array([in_sim.is_valid(q) for q in states])
        world_valid = np.array([in_world.is_valid(q) for q in states])
        in_sim.close()
        in_world.close()
    assert 0 < sim_valid.sum() < len(states)  # the sample has both kinds
    assert not np.any(world_valid & ~sim_valid)


def test_the_cheap_contact_range_gives_the_same_verdicts(apple):
    """Checks run at Bullet's own contact range (cheap); a wide range (0.1 m, twice the cost) judges the
    same states the same way, since only penetrations count."""
    from workcell.world.planning_world import BULLET_CONTACT_BREAKING_THRESHOLD_M, DEFAULT_DISTANCE_RANGE_M

    assert DEFAULT_DISTANCE_RANGE_M == BULLET_CONTACT_BREAKING_THRESHOLD_M
    client, scene, pairs, obstacles = apple
    verdicts = []
    for distance_range_m in (DEFAULT_DISTANCE_RANGE_M, 0.1):
        with PlanningWorld.from_scene(scene, 0.01, distance_range_m=distance_range_m) as world:
            checker = CollisionChecker(client, scene.robot, obstacles, pairs, world=world)
            with checker.session():
                states = _near_ready(scene, checker, np.random.default_rng(5), 300)
                verdicts.append(np.array([checker.is_valid(q) for q in states]))
            checker.close()
    assert 0 < verdicts[0].sum() < len(verdicts[0])  # the sample has both kinds
    assert np.array_equal(verdicts[0], verdicts[1])


def test_the_merged_twin_judges_like_the_urdfs_links(apple):
    """The twin with its fixed links merged (the default) and the URDF's 29 links as they are give the
    same verdict on every state, near "ready" and far from it (self-collision and obstacles), the same
    TCP and the same lever arms."""
    client, scene, pairs, obstacles = apple
    rng = np.random.default_rng(17)
    with PlanningWorld.from_scene(scene) as merged, PlanningWorld.from_scene(scene, merge_fixed_links=False) as plain:
        fast = CollisionChecker(client, scene.robot, obstacles, pairs, world=merged)
        slow = CollisionChecker(client, scene.robot, obstacles, pairs, world=plain)
        assert len(fast.link_names) < len(slow.link_names)
        ready = np.asarray(scene.robot.spec.keyframes["ready"], dtype=float)
        states = np.vstack([np.clip(ready + rng.normal(0.0, spread, size=(1000, 7)), fast.lower, fast.upper)
                            for spread in (0.3, 0.8, 2.0)])
        verdicts = np.array([[fast.is_valid(q), slow.is_valid(q)] for q in states])
        assert 0.1 < verdicts[:, 1].mean() < 0.9  # both kinds
        assert np.array_equal(verdicts[:, 0], verdicts[:, 1]), np.flatnonzero(verdicts[:, 0] != verdicts[:, 1])
        for q in states[:50]:
            (pa, qa), (pb, qb) = fast.tcp_pose(q), slow.tcp_pose(q)
            assert np.linalg.norm(pa - pb) < 1e-6 and abs(abs(float(qa @ qb)) - 1.0) < 1e-6  # pybullet: float32 poses
        assert np.allclose(fast.lever_arms_m(), slow.lever_arms_m(), atol=1e-9)
        fast.close()
        slow.close()


def test_valid_states_keep_the_clearance(apple):
    """With obstacles inflated by 2 cm, a valid state's moving links are >= 2 cm from the exact copies."""
    client, scene, pairs, obstacles = apple
    clearance = 0.02
    rng = np.random.default_rng(11)
    with PlanningWorld.from_scene(scene, clearance) as inflated, PlanningWorld.from_scene(scene, 0.0) as exact:
        checker = CollisionChecker(client, scene.robot, obstacles, pairs, world=inflated)
        probe = CollisionChecker(client, scene.robot, obstacles, pairs, world=exact)
        fixed = {link for link in probe.link_names if probe.rigid_root(link) == -1}
        tested = 0
        for q in _near_ready(scene, checker, rng, 200):
            if not checker.is_valid(q):
                continue
            probe.set_twin_q(q)
            nearest = min((c[8] for body in exact.sim_body_of
                           for c in p.getClosestPoints(exact.twin_id, body, 0.05, physicsClientId=exact.client)
                           if c[3] not in fixed), default=0.05)
            assert nearest >= clearance - 2e-3, (q, nearest)
            tested += 1
            if tested == 25:
                break
        assert tested >= 10
        assert checker.default_motion_step_m() == pytest.approx(min(MAX_MOTION_STEP_M, 2 * clearance))


def test_obstacle_slack_keeps_the_rest_of_the_clearance(apple):
    """With 2 cm of inflation and 1.5 cm of slack, valid states keep >= 0.5 cm from the exact copies; the
    slack admits every state the strict checker does and more; slack beyond the inflation is refused."""
    client, scene, pairs, obstacles = apple
    rng = np.random.default_rng(12)
    with PlanningWorld.from_scene(scene, 0.02) as inflated, PlanningWorld.from_scene(scene, 0.0) as exact:
        strict = CollisionChecker(client, scene.robot, obstacles, pairs, world=inflated)
        slack = CollisionChecker(client, scene.robot, obstacles, pairs, world=inflated, obstacle_slack_m=0.015)
        probe = CollisionChecker(client, scene.robot, obstacles, pairs, world=exact)
        fixed = {link for link in probe.link_names if probe.rigid_root(link) == -1}
        only_slack = 0
        for q in _near_ready(scene, strict, rng, 300):
            ok_strict, ok_slack = strict.is_valid(q), slack.is_valid(q)
            assert ok_slack or not ok_strict, q
            if not ok_slack or ok_strict:
                continue
            only_slack += 1
            probe.set_twin_q(q)
            nearest = min((c[8] for body in exact.sim_body_of
                           for c in p.getClosestPoints(exact.twin_id, body, 0.05, physicsClientId=exact.client)
                           if c[3] not in fixed), default=0.05)
            assert nearest >= 0.005 - 2e-3, (q, nearest)
        assert only_slack >= 3
        with pytest.raises(ValueError, match="obstacle_slack_m"):
            CollisionChecker(client, scene.robot, obstacles, pairs, world=inflated, obstacle_slack_m=0.03)
        with pytest.raises(ValueError, match="obstacle_slack_m"):
            CollisionChecker(client, scene.robot, obstacles, pairs, obstacle_slack_m=0.001)  # no inflation to use


def test_fruit_follow_the_simulation_and_keep_their_ids(apple):
    """A fruit that moved is where the sim has it; the checker speaks simulated ids (allowed, target)."""
    client, scene, pairs, obstacles = apple
    fruit = scene.fruits[0]
    home, orn = p.getBasePositionAndOrientation(fruit.body_id, physicsClientId=client)
    with PlanningWorld.from_scene(scene, 0.0) as world:
        probe = CollisionChecker(client, scene.robot, obstacles, pairs, world=world)
        ready = np.asarray(scene.robot.spec.keyframes["ready"], dtype=float)
        assert probe.is_valid(ready)
        palm, _ = probe.link_pose("palm", ready)
        tcp, _ = probe.tcp_pose(ready)
        try:
            # the fruit swings onto the palm: a fresh checker sees it there
            p.resetBasePositionAndOrientation(fruit.body_id, palm.tolist(), orn, physicsClientId=client)
            checker = CollisionChecker(client, scene.robot, obstacles, pairs, world=world)
            assert not checker.is_valid(ready)
            assert any(other == fruit.body_id for _, other in checker.contacts(ready))
            allowed = CollisionChecker(client, scene.robot, obstacles, pairs, (fruit.body_id,), world=world)
            assert allowed.is_valid(ready)
            near = CollisionChecker(client, scene.robot, obstacles, pairs, world=world,
                                    target=TargetAllowance(fruit.body_id, tuple(tcp), 0.05))
            assert near.is_valid(ready)
            far = CollisionChecker(client, scene.robot, obstacles, pairs, world=world,
                                   target=TargetAllowance(fruit.body_id, tuple(tcp + [0.0, 0.0, 0.5]), 0.05))
            assert not far.is_valid(ready)
        finally:
            p.resetBasePositionAndOrientation(fruit.body_id, home, orn, physicsClientId=client)
        world.refresh()
        sphere = next(b for b, s in world.sim_body_of.items() if s == fruit.body_id)
        np.testing.assert_allclose(p.getBasePositionAndOrientation(sphere, physicsClientId=world.client)[0], home)


def test_a_held_sphere_collides_with_obstacles_in_the_planning_world(apple):
    client, scene, pairs, obstacles = apple
    with PlanningWorld.from_scene(scene, 0.0) as world:
        checker = CollisionChecker(client, scene.robot, obstacles, pairs, world=world)
        ready = np.asarray(scene.robot.spec.keyframes["ready"], dtype=float)
        tcp, _ = checker.tcp_pose(ready)
        assert checker.is_valid(ready)
        drop = tcp[2] - 0.0  # a sphere reaching from the TCP down to the (raised) ground plane
        checker.attach_sphere(float(drop) + 0.05, (0.0, 0.0, 0.0))
        assert not checker.is_valid(ready)
        checker.detach()
        assert checker.is_valid(ready)


def test_a_picked_fruit_leaves_the_planning_world(apple):
    client, scene, pairs, obstacles = apple
    fruit = scene.fruits[-1]
    with PlanningWorld.from_scene(scene, 0.0) as world:
        sphere = next(b for b, s in world.sim_body_of.items() if s == fruit.body_id)
        assert p.getBasePositionAndOrientation(sphere, physicsClientId=world.client)[0][2] > 0
        scene.clip(fruit.id)  # off its stem (held, or in a bin)
        world.refresh()
        np.testing.assert_allclose(p.getBasePositionAndOrientation(sphere, physicsClientId=world.client)[0],
                                   PARKED_FRUIT_M)


def test_reach_plan_in_the_planning_world_is_valid_and_repeats(apple):
    """A real reach query: solved, every 5 mm TCP step valid, the same path bit for bit when asked again."""
    from workcell.bench.reach import generate_queries

    client, scene, pairs, obstacles = apple
    with PlanningWorld.from_scene(scene, 0.01) as world:
        checker = CollisionChecker(client, scene.robot, obstacles, pairs, world=world)
        queries, _ = generate_queries(scene, checker, 2, np.random.default_rng(5))
        assert queries
        for q in queries:
            first = plan(q.start_q, q.goal_q, checker.is_valid, checker.lower, checker.upper, seed=q.index,
                         **checker.plan_options())
            again = plan(q.start_q, q.goal_q, checker.is_valid, checker.lower, checker.upper, seed=q.index,
                         **checker.plan_options())
            assert first.ok, first.reason
            assert first.recheck_checks > 0
            assert np.array_equal(first.path_q, again.path_q)
            assert first.validity_checks == again.validity_checks


def test_goal_set_of_a_reach_pose_plans_and_repeats(apple):
    """A real reach pose's goal set: every goal on the pose (FK), valid, at its own lift; the plan ends
    bit-exact on one of them, passes the 5 mm re-check and repeats bit for bit."""
    from planning import recheck_path_tcp
    from workcell.bench.reach import ClosedFormIK, generate_queries, query_goal_set

    client, scene, pairs, obstacles = apple
    ready = np.asarray(scene.robot.spec.keyframes["ready"], dtype=float)
    with PlanningWorld.from_scene(scene, 0.01) as world:
        checker = CollisionChecker(client, scene.robot, obstacles, pairs, world=world)
        queries, _ = generate_queries(scene, checker, 2, np.random.default_rng(5))
        closed_form = ClosedFormIK(scene.robot, checker, ready)
        for q in queries:
            goals = query_goal_set(q, checker, closed_form, ready, 4)
            assert len(goals.goals_q) >= 2
            np.testing.assert_array_equal(goals.goals_q[0], q.goal_q)
            assert len(set(goals.lifts_m)) == len(goals.lifts_m)
            for g in goals.goals_q:
                position, _ = checker.tcp_pose(g)
                assert np.linalg.norm(position - q.pregrasp_position_m) < 1e-3
                assert checker.is_valid(g)
            runs = [plan(q.start_q, goals.goals_q, checker.is_valid, checker.lower, checker.upper, seed=q.index,
                         **checker.plan_options()) for _ in range(2)]
            assert runs[0].ok, runs[0].reason
            np.testing.assert_array_equal(runs[0].path_q[-1], goals.goals_q[runs[0].goal_index])
            assert recheck_path_tcp(runs[0].path_q, checker.is_valid_exact, checker.tcp_position_m, 0.005).ok
            assert np.array_equal(runs[0].path_q, runs[1].path_q)
            assert runs[0].validity_checks == runs[1].validity_checks


def _reach_digest() -> str:
    """Build the apple scene and its planning world afresh, plan one reach query: the path's digest."""
    import hashlib

    from workcell.bench.reach import generate_queries

    client = connect()
    try:
        scene = build(client, load_scenario("apple"), np.random.default_rng(0), seed=0)
        obstacles = tuple(scene.obstacle_body_ids()) + tuple(scene.fruit_body_ids())
        with PlanningWorld.from_scene(scene) as world:
            checker = CollisionChecker(client, scene.robot, obstacles,
                                       disabled_collision_pairs(scene.robot.spec.srdf_path), world=world)
            queries, _ = generate_queries(scene, checker, 2, np.random.default_rng(9))
            q = queries[-1]
            result = plan(q.start_q, q.goal_q, checker.is_valid, checker.lower, checker.upper, seed=21,
                          **checker.plan_options())
            assert result.ok, result.reason
            return f"{hashlib.sha256(result.path_q.tobytes()).hexdigest()}:{result.validity_checks}"
    finally:
        p.disconnect(physicsClientId=client)


def test_reach_plan_repeats_in_another_process():
    import subprocess
    import sys

    script = ("import sys; sys.path.insert(0, 'tests'); from test_planning_world import _reach_digest; "
              "print(_reach_digest())")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split()[-1] == _reach_digest()


def test_state_lever_arms_bound_the_real_travel(apple):
    """The state-dependent travel bound of a motion is never less than how far a robot point really moves."""
    from planning.ompl_problem import TravelBound

    client, scene, pairs, obstacles = apple
    rng = np.random.default_rng(13)
    with PlanningWorld.from_scene(scene, 0.0) as world:
        checker = CollisionChecker(client, scene.robot, obstacles, pairs, world=world)
        arms_max = checker.lever_arms_m()
        bound = TravelBound(arms_max, checker.lever_arms_at, step=1e-9)
        links = list(checker.link_spheres()[0])
        tight = 0
        for a in _near_ready(scene, checker, rng, 20):
            b = np.clip(a + rng.normal(0.0, 0.15, size=a.shape), checker.lower, checker.upper)
            travel = np.zeros(len(links) + 1)
            previous = None
            for t in np.linspace(0.0, 1.0, 60):
                checker.set_twin_q(a + t * (b - a))
                states = p.getLinkStates(checker.twin_id, links, computeForwardKinematics=True,
                                         physicsClientId=world.client)
                points = np.array([s[4] for s in states] + [checker.tcp_position_m(a + t * (b - a))])
                if previous is not None:
                    travel += np.linalg.norm(points - previous, axis=1)
                previous = points
            limit = bound(arms_max * a, arms_max * (b - a))
            assert travel.max() <= limit + 1e-9
            tight += limit < float(np.sum(arms_max * np.abs(b - a))) - 1e-12
        assert tight > 0  # the state-dependent bound was the smaller one at least once


def test_colliding_leaves_are_copied_as_boxes():
    """With ``leaves.collide`` the leaf clusters are obstacles in the planning world too, mapped to their bodies."""
    import dataclasses

    scenario = load_scenario("apple")
    leaves = dataclasses.replace(scenario.orchard.leaves, collide=True, clusters=60)
    scenario = dataclasses.replace(scenario, orchard=dataclasses.replace(scenario.orchard, leaves=leaves))
    client = connect()
    try:
        scene = build(client, scenario, np.random.default_rng(1), seed=1)
        with PlanningWorld.from_scene(scene, 0.0) as world:
            leaf_bodies = {b for tree in scene.trees for b in tree.leaf_body_ids}
            copies = [b for b, s in world.sim_body_of.items() if s in leaf_bodies]
            clusters = sum(len(tree.geometry.leaf_centres) for tree in scene.trees)
            assert clusters > 0 and len(copies) == clusters
            tree = next(t for t in scene.trees if t.geometry.leaf_centres)
            centre = tree.geometry.leaf_centres[0]
            hit = p.rayTest((centre + [0.0, 0.0, 0.5]).tolist(), centre.tolist(), physicsClientId=world.client)[0][0]
            assert world.sim_body_of.get(hit) in leaf_bodies | {t.wood_body_id for t in scene.trees} | set(
                scene.fruit_body_ids())
    finally:
        p.disconnect(physicsClientId=client)


def test_a_planning_world_leaves_the_simulations_contacts_alone():
    """Bullet's contact breaking threshold is a process global: building (and using) a planning world
    must not change how the simulation computes contacts afterwards (the hand's grasp, for one)."""
    import numpy as np
    import pybullet as p

    from workcell.core.scenario import load_scenario
    from workcell.core.sim import connect
    from workcell.lab.grasp_lab import GraspRequest, grasp_trial
    from workcell.world.planning_world import PlanningWorld
    from workcell.world.scene import build

    request = GraspRequest(4, "sphere", (0.075,), mass_kg=0.2, pull_n=0.0)
    before = grasp_trial(request)
    client = connect()
    try:
        scene = build(client, load_scenario("apple"), np.random.default_rng(0))
        world = PlanningWorld.from_scene(scene)
        with world.active():
            pass
        world.close()
    finally:
        p.disconnect(physicsClientId=client)
    after = grasp_trial(request)
    assert after.closed_settled == before.closed_settled
    assert after.slip_m == before.slip_m
    assert after.max_contact_force_n == before.max_contact_force_n
