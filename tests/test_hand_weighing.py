"""The wrist's force reading (what the episodes weigh a picked fruit with), through real pybullet contacts."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from workcell.core.sim import Simulation
from workcell.lab.grasp_lab import GraspRequest, run_grasp
from workcell.robot.arm import Robot

G_M_S2 = 9.81


@pytest.mark.parametrize("request_", [
    GraspRequest(4, "sphere", (0.075,), mass_kg=0.20),   # an envelop, an apple's size
    GraspRequest(3, "sphere", (0.060,), mass_kg=0.12),   # a pinch, a mandarin's
    GraspRequest(2, "cylinder", (0.070, 0.150), mass_kg=0.35),
], ids=lambda r: f"c{r.configuration}-{r.shape}-{1000 * r.mass_kg:.0f}g")
def test_a_held_object_weighs_what_it_is(request_):
    client = p.connect(p.DIRECT)
    try:
        sim = Simulation(client)
        robot = Robot(client)
        assert np.allclose(robot.hand.external_force_n(), 0.0)  # nothing touches the open hand
        result = run_grasp(client, request_, robot=robot, sim=sim)
        assert result.held, result.to_json()
        readings = []
        sim.add_hook(lambda _: readings.append(robot.hand.external_force_n()))
        sim.run_for(0.1)
        force = np.median(readings, axis=0)
        assert -force[2] / G_M_S2 == pytest.approx(request_.mass_kg, rel=0.03)
        assert np.hypot(force[0], force[1]) < 0.05 * request_.mass_kg * G_M_S2  # at rest: no net side force
    finally:
        p.disconnect(physicsClientId=client)
