"""Per-fruit contact loads during a pick, measured every few physics steps, for the damage verdict.

For every phalanx and the palm touching the fruit, the summed normal force is taken as one contact
patch; its mean pressure comes from the Hertz model in :mod:`workcell.referee.metrics` with the fruit's radius
(the physics truth of the contact: this is scoring, not control). Only the hand's links count: the
robot also carries the grading rack, and a fruit landing in a bin is an impact, not the grip's
compression (Bullet's rigid-contact impulses there read 15-120 N for the same 20 cm drop).
"""

from __future__ import annotations

import pybullet as p

from workcell.core.sim import Simulation
from workcell.referee.metrics import hertz_mean_pressure_pa


class ContactMonitor:
    """A simulation hook recording the largest contact force and pressure between the robot and a body."""

    def __init__(self, client: int, robot_body_id: int, fruit_body_id: int, fruit_radius_m: float,
                 every_steps: int = 2, links: frozenset[int] | None = None) -> None:
        """``links``: the robot links whose contacts count (None: all of them)."""
        self.client = client
        self.robot_body_id = robot_body_id
        self.fruit_body_id = fruit_body_id
        self.fruit_radius_m = fruit_radius_m
        self.every_steps = every_steps
        self.links = links
        self.max_force_n = 0.0
        self.max_pressure_pa = 0.0

    def __call__(self, sim: Simulation) -> None:
        if sim.steps % self.every_steps:
            return
        per_link: dict[int, float] = {}
        for pt in p.getContactPoints(bodyA=self.robot_body_id, bodyB=self.fruit_body_id, physicsClientId=self.client):
            if pt[8] < 0.0 and (self.links is None or pt[3] in self.links):
                per_link[pt[3]] = per_link.get(pt[3], 0.0) + pt[9]
        if not per_link:
            return
        force = max(per_link.values())
        if force > self.max_force_n:
            self.max_force_n = force
            self.max_pressure_pa = max(self.max_pressure_pa, hertz_mean_pressure_pa(force, self.fruit_radius_m))
