"""Every collision of the robot with the world, as the referee sees it: wood, a fruit other than the one
being picked, the ground, a ground bin (and rigid leaves, where a scenario makes them collide).

A collision is one run of contact between the robot and one body: it starts at the first penetrating
contact and ends when the two have been apart for ``GAP_S``. Its record gives the kind of body, the
peak normal force (summed over the contact points of one step), the stage of the pick it happened in
and when. Checked every ``every_steps`` physics steps (every step by default: the wrist guard stops a
move within one step, and a log read every other step missed such peaks), from the simulator's contact
list (truth: this is scoring, not sensing; the robot feels its own contacts through the wrist sensor and
the pads).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import pybullet as p

from workcell.core.sim import Simulation
from workcell.world.bins import Bin
from workcell.world.scene import Scene

GAP_S = 0.1
"""Contact lost for this long ends a collision; touching again later is another one."""


@dataclass
class Collision:
    kind: str
    """"wood", "fruit", "ground", "bin" or "leaves"."""
    body: str
    """Which one: the tree's name, the fruit's id, "ground", the bin's grade."""
    stage: str
    """The pick's stage when it began (``reach`` ... ``place``; ``travel`` between fruit)."""
    start_s: float
    end_s: float
    peak_force_n: float
    robot_link: str = ""
    """The robot's link that carried the largest force of the peak step (the hand's, or the arm's)."""


class CollisionLog:
    """A simulation hook collecting :class:`Collision` records (see the module docstring)."""

    def __init__(self, scene: Scene, stage_now: Callable[[], str], every_steps: int = 1) -> None:
        self.scene = scene
        self.stage_now = stage_now
        self.every_steps = every_steps
        self.ignored_body: int | None = None
        """The fruit being picked: the hand is meant to touch it."""
        self.collisions: list[Collision] = []
        self._open: dict[int, Collision] = {}
        self._kind: dict[int, tuple[str, str]] = {scene.ground_id: ("ground", "ground")}
        for tree in scene.trees:
            self._kind[tree.wood_body_id] = ("wood", tree.name)
            for leaf in tree.leaf_body_ids:
                self._kind[leaf] = ("leaves", tree.name)
        for b in scene.bins:
            if isinstance(b, Bin):
                self._kind[b.body_id] = ("bin", b.grade)
        self._fruit = {f.body_id: f for f in scene.fruits}
        for f in scene.fruits:
            self._kind[f.body_id] = ("fruit", f.id)

    def __call__(self, sim: Simulation) -> None:
        if sim.steps % self.every_steps:
            return
        robot = self.scene.robot.body_id
        force: dict[int, float] = {}
        link_force: dict[int, dict[int, float]] = {}
        for pt in p.getContactPoints(bodyA=robot, physicsClientId=self.scene.client):
            other = pt[2]
            if other in self.scene.hidden_wood_ids and other not in self._kind:
                self._kind[other] = ("wood", "hidden branch")
            if pt[8] < 0.0 and other != robot and other != self.ignored_body and other in self._kind:
                if other in self._fruit and not self._fruit[other].attached:
                    continue  # a fruit in the rack's bins or on the ground is no neighbour on its stem
                force[other] = force.get(other, 0.0) + pt[9]
                per_link = link_force.setdefault(other, {})
                per_link[pt[3]] = per_link.get(pt[3], 0.0) + pt[9]
        now = sim.sim_time_s
        for body, f in force.items():
            c = self._open.get(body)
            if c is None:
                kind, name = self._kind[body]
                c = Collision(kind, name, self.stage_now(), now, now, 0.0)
                self._open[body] = c
                self.collisions.append(c)
            c.end_s = now
            if f > c.peak_force_n or not c.robot_link:
                c.peak_force_n = f
                per_link = link_force[body]
                c.robot_link = self.scene.robot.tree.link_names[max(per_link, key=per_link.get)]
        for body in [b for b, c in self._open.items() if b not in force and now - c.end_s > GAP_S]:
            del self._open[body]

    def to_json(self) -> list[dict]:
        return [asdict(c) for c in self.collisions]
