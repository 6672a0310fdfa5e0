"""The pybullet side of planning on a small real world: checker, IK, typed failures, execution tracking."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from planning import CollisionChecker, PlanFailure, plan, recheck_path_tcp, time_parameterize
from planning.ik import solve_ik
from planning.pybullet_checker import TargetAllowance
from workcell.robot import Robot, disabled_collision_pairs
from workcell.sim import Simulation, connect


def _box(client: int, centre, half) -> int:
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    return p.createMultiBody(0.0, shape, basePosition=centre, physicsClientId=client)


def _sphere(client: int, centre, radius) -> int:
    shape = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=client)
    return p.createMultiBody(0.0, shape, basePosition=centre, physicsClientId=client)


@pytest.fixture
def world():
    """The robot at the origin, a ground plane, and a 'branch' wall in front of the ready pose."""
    client = connect()
    ground = p.createMultiBody(0.0, p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client),
                               physicsClientId=client)
    robot = Robot(client)
    ready = np.array(robot.spec.keyframes["ready"])
    robot.set_arm_q(ready)
    checker0 = CollisionChecker(client, robot, [ground], disabled_collision_pairs(robot.spec.srdf_path))
    tcp, quat = checker0.tcp_pose(ready)
    checker0.close()
    wall = _box(client, (tcp[0] + 0.25, tcp[1], tcp[2] - 0.35), (0.03, 0.6, 0.3))  # below-ahead of the hand
    yield client, robot, ground, wall, ready, tcp, quat
    p.disconnect(physicsClientId=client)


def _checker(client, robot, obstacles, **kw) -> CollisionChecker:
    return CollisionChecker(client, robot, obstacles, disabled_collision_pairs(robot.spec.srdf_path), **kw)


def _snapshot(client: int, skip: int | None = None):
    """Every body's pose and joint states, except the checker's own twin."""
    out = []
    for i in range(p.getNumBodies(physicsClientId=client)):
        b = p.getBodyUniqueId(i, physicsClientId=client)
        if b == skip:
            continue
        out.append(p.getBasePositionAndOrientation(b, physicsClientId=client))
        n = p.getNumJoints(b, physicsClientId=client)
        out.extend(p.getJointState(b, j, physicsClientId=client)[:2] for j in range(n))
    return out


def test_checking_and_ik_leave_the_world_as_found(world):
    client, robot, ground, wall, ready, tcp, quat = world
    rng = np.random.default_rng(0)
    checker = _checker(client, robot, [ground, wall])
    before = _snapshot(client, checker.twin_id)
    with checker.session():
        for _ in range(50):
            checker.is_valid(rng.uniform(checker.lower, checker.upper))
        solve_ik(checker, tcp + [0.0, 0.1, 0.0], quat, [ready], rng, checker.is_valid, random_seeds=2)
        checker.lever_arms_m()
    checker.is_valid(ready)
    assert _snapshot(client, checker.twin_id) == before
    checker.close()


def test_valid_means_no_penetration_in_the_real_world(world):
    """Random states the checker accepts: the real robot put there touches neither wall nor ground."""
    client, robot, ground, wall, ready, tcp, quat = world
    rng = np.random.default_rng(1)
    checker = _checker(client, robot, [ground, wall])
    accepted = rejected = 0
    for _ in range(150):
        q = np.clip(ready + rng.normal(0.0, 0.6, 7), checker.lower, checker.upper)
        valid = checker.is_valid(q)
        robot.set_arm_q(q)
        deepest = min((c[8] for b in (ground, wall)
                       for c in p.getClosestPoints(robot.body_id, b, 0.0, physicsClientId=client)), default=1.0)
        if valid:
            accepted += 1
            assert deepest > -1e-3, (q, deepest)
        else:
            rejected += 1
    assert accepted > 20 and rejected > 5  # both kinds were exercised
    checker.close()


def test_srdf_pairs_ignored_and_self_collision_seen(world):
    client, robot, ground, wall, ready, *_ = world
    checker = _checker(client, robot, [ground])
    for q in robot.spec.keyframes.values():
        assert checker.is_valid(q), checker.contacts(q)
    # the elbow folded fully back drives the forearm into the upper arm / wrist into the shoulder
    folded = ready.copy()
    folded[3] = 3.1
    assert not checker.is_valid(folded)
    assert any(other not in (ground,) for _, other in checker.contacts(folded))
    names = {frozenset((checker._link_names[a], checker._link_names[b])) for a, b in map(tuple, checker._ignored_self)}
    assert disabled_collision_pairs(robot.spec.srdf_path) <= names | {
        pair for pair in disabled_collision_pairs(robot.spec.srdf_path) if not pair <= set(checker._link_index)}
    checker.close()


def test_target_allowance_and_attached_sphere(world):
    client, robot, ground, wall, ready, tcp, quat = world
    fruit = _sphere(client, tcp.tolist(), 0.07)  # a big fruit at the TCP: touches the open hand
    strict = _checker(client, robot, [ground, fruit])
    assert not strict.is_valid(ready)
    allowed = _checker(client, robot, [ground, fruit], target=TargetAllowance(fruit, tuple(tcp), 0.05))
    assert allowed.is_valid(ready)
    far = _checker(client, robot, [ground, fruit], target=TargetAllowance(fruit, tuple(tcp + [1.0, 0, 0]), 0.05))
    assert not far.is_valid(ready)
    # carrying a 4 cm fruit at the TCP: an obstacle 6 cm ahead of the TCP is hit only when carrying
    p.removeBody(fruit, physicsClientId=client)
    _, quat_tcp = strict.tcp_pose(ready)
    ahead = np.array(p.multiplyTransforms(tcp.tolist(), quat_tcp.tolist(), (0, 0, 0.07), (0, 0, 0, 1))[0])
    post = _sphere(client, ahead.tolist(), 0.01)
    carrier = _checker(client, robot, [ground, post])
    assert carrier.is_valid(ready)
    carrier.attach_sphere(0.04, (0.0, 0.0, 0.03))
    assert not carrier.is_valid(ready)
    carrier.detach()
    assert carrier.is_valid(ready)
    for c in (strict, allowed, far, carrier):
        c.close()


def test_sync_hand_copies_the_hand_shape(world):
    client, robot, ground, *_ = world
    checker = _checker(client, robot, [ground])
    joint = checker._hand_joints[0]
    lo, hi = p.getJointInfo(robot.body_id, joint, physicsClientId=client)[8:10]
    target = 0.5 * (lo + hi) if hi > lo else 0.3
    p.resetJointState(robot.body_id, joint, target, physicsClientId=client)
    assert p.getJointState(checker.twin_id, joint, physicsClientId=client)[0] != pytest.approx(target)
    checker.sync_hand()
    assert p.getJointState(checker.twin_id, joint, physicsClientId=client)[0] == pytest.approx(target)
    checker.close()


def test_ik_is_verified_or_a_typed_no_ik(world):
    client, robot, ground, wall, ready, tcp, quat = world
    rng = np.random.default_rng(2)
    checker = _checker(client, robot, [ground, wall])
    target = tcp + np.array([0.05, 0.15, 0.05])
    res = solve_ik(checker, target, quat, [ready], rng, checker.is_valid, random_seeds=4, stop_after=1)
    assert res.ok, res.reason
    pos, q = checker.tcp_pose(res.q)
    assert np.linalg.norm(pos - target) < 1e-3
    assert checker.is_valid(res.q)
    far = solve_ik(checker, tcp + [5.0, 0, 0], quat, [ready], rng, checker.is_valid, random_seeds=2)
    assert not far.ok and far.failure is PlanFailure.NO_IK and "seeds" in far.reason
    inside = solve_ik(checker, np.array(p.getBasePositionAndOrientation(wall, physicsClientId=client)[0]), quat,
                      [ready], rng, checker.is_valid, random_seeds=2)
    assert not inside.ok and inside.failure is PlanFailure.NO_IK
    checker.close()


def test_pybullet_plans_typed_failures_and_a_known_solution(world):
    client, robot, ground, wall, ready, tcp, quat = world
    rng = np.random.default_rng(3)
    checker = _checker(client, robot, [ground, wall])
    opts = checker.plan_options()
    goal = solve_ik(checker, tcp + [0.0, 0.3, -0.25], quat, [ready], rng, checker.is_valid, random_seeds=6).q
    assert goal.size
    with checker.session():
        ok = plan(ready, goal, checker.is_valid, checker.lower, checker.upper, seed=1, time_limit_s=5.0, **opts)
        assert ok.ok, ok.reason
        assert recheck_path_tcp(ok.path_q, checker.is_valid_exact, checker.tcp_position_m, 0.005).ok
        colliding = ready.copy()
        colliding[3] = 3.1
        bad_start = plan(colliding, goal, checker.is_valid, checker.lower, checker.upper, **opts)
        bad_goal = plan(ready, colliding, checker.is_valid, checker.lower, checker.upper, **opts)
    assert bad_start.failure is PlanFailure.START_IN_COLLISION
    assert bad_goal.failure is PlanFailure.GOAL_IN_COLLISION
    checker.close()


def test_executed_tcp_tracks_the_planned_path_within_1_cm(world):
    from workcell.motion import follow

    client, robot, ground, wall, ready, tcp, quat = world
    sim = Simulation(client, 1.0 / 240.0)
    rng = np.random.default_rng(3)
    checker = _checker(client, robot, [ground, wall])
    goal = solve_ik(checker, tcp + [0.0, 0.3, -0.25], quat, [ready], rng, checker.is_valid, random_seeds=6).q
    with checker.session():
        result = plan(robot.arm_q(), goal, checker.is_valid, checker.lower, checker.upper, seed=5,
                      time_limit_s=5.0, **checker.plan_options())
    checker.close()
    assert result.ok, result.reason
    traj = time_parameterize(result.path_q, robot.arm_velocity_limit * 0.5, np.full(7, 3.0), sim.time_step_s)
    track = follow(robot, sim, traj)
    assert track.completed
    assert track.max_tcp_error_m < 0.01, track
