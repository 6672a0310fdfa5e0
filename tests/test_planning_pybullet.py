"""The pybullet side of planning on a small real world: checker, IK, typed failures, execution tracking."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from planning import CollisionChecker, PlanFailure, plan, recheck_path_tcp, time_parameterize
from planning.checker_model import TargetAllowance
from planning.ik import solve_ik
from workcell.core.sim import Simulation, connect
from workcell.robot.arm import Robot, disabled_collision_pairs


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
    names = {frozenset((checker.link_names[a], checker.link_names[b])) for a, b in map(tuple, checker.ignored_self_pairs)}
    alone = {name for name, carried in checker.merged_links.items() if len(carried) == 1}
    assert {pair for pair in disabled_collision_pairs(robot.spec.srdf_path) if pair <= alone} <= names
    checker.close()


def _never_touch(robot, client, a: str, b: str, joints: list[int], points: int) -> None:
    """URDF links ``a`` and ``b`` of the simulated robot stay apart on a grid over ``joints``' ranges."""
    import itertools

    grids = [np.linspace(robot.joint_infos[j].jointLowerLimit, robot.joint_infos[j].jointUpperLimit, points)
             for j in joints]
    for values in itertools.product(*grids):
        for j, value in zip(joints, values, strict=True):
            p.resetJointState(robot.body_id, j, value, physicsClientId=client)
        close = p.getClosestPoints(robot.body_id, robot.body_id, 0.0, robot.link_index(a), robot.link_index(b),
                                   physicsClientId=client)
        assert not [c for c in close if c[8] < 0.0], (a, b, values)
    for j in joints:
        p.resetJointState(robot.body_id, j, 0.0, physicsClientId=client)


def test_merged_twin_keeps_the_urdf_collision_rules(world):
    """The twin merges fixed links (29 links -> 18). Where a twin pair carries URDF pairs with different
    rules, nothing is lost: a pair it ignores (always a parent and child: pybullet excludes those) never
    lets two URDF links the rules check touch, over the joint between them; a pair it checks carries only
    ignored URDF pairs the SRDF judges 'Never', and they never touch either, over the joints between them.
    (This found the SRDF's 'Never' for wrist 1 / palm false: the palm reaches wrist 1 with wrist 2 folded.)"""
    import xml.etree.ElementTree as ET

    client, robot, ground, *_ = world
    checker = _checker(client, robot, [ground])
    assert len(checker.link_names) == 1 + 18 and sum(map(len, checker.merged_links.values())) == 1 + 29  # base + links
    assert checker.merged_links["lift_carriage"] == ("lift_carriage", "bin_1", "bin_2", "bin_3", "bin_4",
                                                     "arm_base_link")
    srdf = robot.spec.srdf_path
    never = {frozenset((e.attrib["link1"], e.attrib["link2"]))
             for e in ET.parse(srdf).getroot().iter("disable_collisions") if e.attrib["reason"] == "Never"}
    disabled = disabled_collision_pairs(srdf)
    geometry = {name for names in checker.merged_links.values() for name in names
                if p.getCollisionShapeData(robot.body_id, robot.link_index(name), physicsClientId=client)}
    parent = {i.jointIndex: i.parentIndex for i in robot.joint_infos}
    arm = set(robot.arm_joint_indices)

    def up(name: str) -> list[int]:  # the link and its ancestors, by index
        chain = [robot.link_index(name)]
        while chain[-1] != -1:
            chain.append(parent[chain[-1]])
        return chain

    def joints_between(a: str, b: str) -> list[int]:
        ua, ub = up(a), up(b)
        return sorted(j for j in set(ua) ^ set(ub) if j != -1 and robot.joint_infos[j].jointType != p.JOINT_FIXED)

    def ignored_in_urdf(a: str, b: str) -> bool:
        ia, ib = robot.link_index(a), robot.link_index(b)
        rigid = [next(link for link in up(x) if link == -1 or link in arm) for x in (a, b)]
        return frozenset((a, b)) in disabled or rigid[0] == rigid[1] or parent.get(ia) == ib or parent.get(ib) == ia

    lost = kept_never = 0
    links = list(checker.link_names)
    for i, ta in enumerate(links):
        for tb in links[i + 1:]:
            pairs = [(a, b) for a in checker.merged_links[checker.link_names[ta]]
                     for b in checker.merged_links[checker.link_names[tb]] if a in geometry and b in geometry]
            if frozenset((ta, tb)) in checker.ignored_self_pairs:
                checked = [pr for pr in pairs if not ignored_in_urdf(*pr)]
                if checked:
                    assert checker.twin_tree.parents.get(ta) == tb or checker.twin_tree.parents.get(tb) == ta, (ta, tb)
                for a, b in checked:
                    joints = joints_between(a, b)
                    assert len(joints) == 1, (a, b)
                    _never_touch(robot, client, a, b, joints, 401)
                    lost += 1
            else:
                for a, b in (pr for pr in pairs if ignored_in_urdf(*pr)):
                    assert frozenset((a, b)) in never, (a, b)
                    joints = joints_between(a, b)
                    _never_touch(robot, client, a, b, joints, 401 if len(joints) == 1 else 61)
                    kept_never += 1
    # base and mast / bins and arm base over the lift; bins / shoulder over the pan; and checked alongside:
    # mast / shoulder over lift and pan, wrist 1 / wrist 3 over wrists 2 and 3
    assert lost == 13 and kept_never == 2, (lost, kept_never)
    robot.set_arm_q(robot.spec.keyframes["ready"])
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
    joint, twin_joint = checker.hand_joint_pairs[0]
    assert p.getJointInfo(robot.body_id, joint, physicsClientId=client)[1] == \
        p.getJointInfo(checker.twin_id, twin_joint, physicsClientId=client)[1]  # the same joint, by name
    lo, hi = p.getJointInfo(robot.body_id, joint, physicsClientId=client)[8:10]
    target = 0.5 * (lo + hi) if hi > lo else 0.3
    p.resetJointState(robot.body_id, joint, target, physicsClientId=client)
    assert p.getJointState(checker.twin_id, twin_joint, physicsClientId=client)[0] != pytest.approx(target)
    checker.sync_hand()
    assert p.getJointState(checker.twin_id, twin_joint, physicsClientId=client)[0] == pytest.approx(target)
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
    from workcell.skills.motion import follow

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


def test_loading_the_twin_prints_nothing(world, capfd):
    """pybullet reports every fixed-link merge on the C-level standard output, which may carry a JSON
    document (``--json -``): the loader keeps it off."""
    import ctypes

    client, robot, ground, *_ = world
    capfd.readouterr()
    checker = _checker(client, robot, [ground])
    checker.close()
    ctypes.CDLL(None).fflush(None)  # what C's stdio still buffers
    out, _ = capfd.readouterr()
    assert "merge" not in out and "processing" not in out, out[:200]


def test_link_pose_of_every_urdf_link_merged_or_not(world):
    """``link_pose`` gives every URDF link's frame where the simulated robot has it, whether the twin
    carries the link as its own, merged into wrist 3 (palm, TCP, camera) or into the base (the mast)."""
    client, robot, ground, _, ready, *_ = world
    checker = _checker(client, robot, [ground])
    rng = np.random.default_rng(4)
    for q in (ready, np.clip(ready + rng.normal(0.0, 0.5, 7), checker.lower, checker.upper)):
        robot.set_arm_q(q)
        for name in (name for names in checker.merged_links.values() for name in names):
            link = robot.link_index(name)
            if link == -1:
                com_pos, com_orn = p.getBasePositionAndOrientation(robot.body_id, physicsClientId=client)
                local = p.getDynamicsInfo(robot.body_id, -1, physicsClientId=client)[3:5]
                want_pos, want_orn = p.multiplyTransforms(com_pos, com_orn, *p.invertTransform(*local))
            else:
                want_pos, want_orn = p.getLinkState(robot.body_id, link, computeForwardKinematics=True,
                                                    physicsClientId=client)[4:6]
            pos, orn = checker.link_pose(name, q)
            assert np.linalg.norm(pos - np.array(want_pos)) < 1e-6, name
            assert abs(abs(float(orn @ np.array(want_orn))) - 1.0) < 1e-6, name
    robot.set_arm_q(ready)
    checker.close()
