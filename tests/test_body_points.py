"""Points inside the robot's collision geometry (workcell/robot/body_points.py), read from its URDF."""

from __future__ import annotations

import numpy as np
import pybullet as p

from urdf import urdf_path
from workcell.robot.body_points import link_interior_points


def test_the_points_lie_inside_each_link_by_the_inset():
    links = ["forearm_link", "wrist_2_link", "palm"]
    points = link_interior_points(urdf_path(), links, inset_m=0.01, pitch_m=0.01)
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(urdf_path()), useFixedBase=True, physicsClientId=client)
        index = {p.getJointInfo(body, j, physicsClientId=client)[12].decode(): j
                 for j in range(p.getNumJoints(body, physicsClientId=client))}
        probe = p.createCollisionShape(p.GEOM_SPHERE, radius=0.001, physicsClientId=client)
        for name in links:
            local = points[name]
            assert len(local) > 50, name
            state = p.getLinkState(body, index[name], computeForwardKinematics=True, physicsClientId=client)
            rotation = np.asarray(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            world = local @ rotation.T + np.asarray(state[4])
            for point in world[:: max(1, len(world) // 40)]:
                closest = p.getClosestPoints(body, -1, 0.05, linkIndexA=index[name], collisionShapeB=probe,
                                             collisionShapePositionB=point.tolist(), physicsClientId=client)
                # inside the link (negative distance), by the inset less the probe's radius
                assert closest and min(c[8] for c in closest) < -0.008, (name, point)
    finally:
        p.disconnect(client)


def test_a_primitive_thinner_than_the_inset_gives_no_points():
    points = link_interior_points(urdf_path(), ["finger_1_link_3"], inset_m=0.01, pitch_m=0.01)
    assert len(points["finger_1_link_3"]) == 0
