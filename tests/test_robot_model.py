"""The robot description and the Robot wrapper: names, limits, kinematics, collisions at keyframes."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

import urdf
from urdf import generate
from workcell.robot.arm import ARM_JOINT_NAMES, Robot, RobotSpec, disabled_collision_pairs


@pytest.fixture()
def robot():
    client = p.connect(p.DIRECT)
    try:
        yield Robot(client)
    finally:
        p.disconnect(physicsClientId=client)


def test_committed_files_equal_a_rebuild(tmp_path):
    built_urdf, built_srdf = generate.build(tmp_path)
    assert built_urdf.read_text() == urdf.urdf_path().read_text()
    assert built_srdf.read_text() == urdf.srdf_path().read_text()


def test_fixed_names_exist(robot):
    for name in ARM_JOINT_NAMES:
        robot.joint_index(name)
    for name in ("base_link", "flange", "palm", "tcp", "wrist_camera_optical"):
        robot.link_index(name)
    for f in (1, 2, 3):
        for k in (1, 2, 3):
            robot.joint_index(f"finger_{f}_joint_{k}")
            robot.link_index(f"finger_{f}_link_{k}")
    robot.joint_index("finger_1_spread_joint")
    robot.joint_index("finger_2_spread_joint")
    with pytest.raises(KeyError, match="no joint"):
        robot.joint_index("nope")


def test_arm_limits_are_the_published_ones(robot):
    assert robot.arm_velocity_limit[1:] == pytest.approx(np.radians(180.0))
    assert robot.arm_effort_limit[1:].tolist() == [150, 150, 150, 28, 28, 28]
    assert robot.arm_upper[0] - robot.arm_lower[0] >= 2.5  # the lift


def test_urdf_fk_matches_dh_model(robot):
    rng = np.random.default_rng(7)
    for _ in range(100):
        q = rng.uniform(robot.arm_lower, robot.arm_upper)
        robot.set_arm_q(q)
        np.testing.assert_allclose(robot.arm_q(), q, atol=1e-9)
        world = robot.world_from_link("flange")
        np.testing.assert_allclose(world, robot.dh_fk(q), atol=1e-6)


def test_base_pose_is_applied():
    client = p.connect(p.DIRECT)
    try:
        robot = Robot(client, base_position_m=(1.0, 2.0, 0.0), base_yaw_rad=np.pi / 2)
        q = np.array(RobotSpec.default().keyframes["rest"])
        world_from_base = robot.world_from_base()
        np.testing.assert_allclose(world_from_base @ robot.dh_fk(q), robot.world_from_link("flange"), atol=1e-6)
    finally:
        p.disconnect(physicsClientId=client)


def test_keyframes_are_collision_free(robot):
    disabled = disabled_collision_pairs(robot.spec.srdf_path)
    names = {info.jointIndex: info.linkName.decode() for info in robot.joint_infos}
    names[-1] = p.getBodyInfo(robot.body_id, physicsClientId=robot.client)[0].decode()
    for name, q in robot.spec.keyframes.items():
        robot.set_arm_q(q)
        p.performCollisionDetection(physicsClientId=robot.client)
        for point in p.getClosestPoints(robot.body_id, robot.body_id, 0.0, physicsClientId=robot.client):
            a, b = names[point[3]], names[point[4]]
            if a != b and point[8] < 0:
                assert frozenset((a, b)) in disabled, f"keyframe {name}: {a} hits {b}"


def test_bad_arm_q_is_rejected(robot):
    with pytest.raises(ValueError):
        robot.set_arm_q([0.0] * 6)
    with pytest.raises(ValueError):
        robot.command_arm_q([float("nan")] * 7)


def test_arm_holds_rest_pose_under_gravity(robot):
    from workcell.core.sim import Simulation

    sim = Simulation(robot.client)
    rest = np.array(robot.spec.keyframes["rest"])
    sim.run_for(1.0)
    assert np.abs(robot.arm_q() - rest).max() < np.radians(1.0)
