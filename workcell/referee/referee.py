"""The referee: the only reader of the simulator's truth for scoring.

For each target the robot picks it finds the true fruit behind the percept (or counts a false positive),
opens the fruit's record with its true diameter, mass and grade, watches the contact loads between the
hand and that fruit's body (:class:`~workcell.referee.contact_monitor.ContactMonitor`, for the damage
verdict), reads the bins' contents for the landing, and scores each outcome. At the end it adds the fruit
nobody handled: knocked off during another fruit's pick, or never detected.

It observes; nothing it knows flows back into the robot's decisions. The episode passes it targets and
takes only the records, whose verdict fields (outcome, bin landed, loads) the referee alone writes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from perception.pipeline import Percept
from workcell.core.outcomes import Outcome
from workcell.core.records import MATCH_RADIUS_M, FruitRecord, Target
from workcell.core.scenario import Scenario
from workcell.referee.collisions import CollisionLog
from workcell.referee.contact_monitor import ContactMonitor
from workcell.world.fruit import Fruit
from workcell.world.scene import Scene


@dataclass
class _Case:
    """What the referee keeps of one target: the truth behind it and how it was scored before."""

    fruit: Fruit | None
    monitor: ContactMonitor | None
    earlier_outcome: Outcome | None
    """Set when this fruit was handled before (e.g. dropped onto a branch and seen again)."""


REACHABILITY_CLEARANCE_M = 0.005
"""The referee's verdict keeps the robot this far from wood, fruit, ground and bins (the robot's planning
clearance: a path closer than that is not one a careful robot would take)."""


class Referee:
    """Scores one episode from the scene's truth (see the module docstring)."""

    def __init__(self, scene: Scene, scenario: Scenario, hand_links: frozenset[int],
                 stage_now: Callable[[], str] = lambda: "travel", rng: np.random.Generator | None = None) -> None:
        """``hand_links``: the robot links whose contacts with the fruit count for damage (the hand's).
        ``stage_now``: the pick's current stage, to label collisions with. ``rng``: the referee's own
        generator (IK restarts of the reachability verdict), spawned from the episode's."""
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.scene = scene
        self.scenario = scenario
        self.hand_links = hand_links
        self.records: dict[str, FruitRecord] = {}
        self.false_positives = 0
        self.events: list[dict[str, Any]] = []
        self._cases: dict[int, _Case] = {}
        self.collisions = CollisionLog(scene, stage_now)
        scene.sim.add_hook(self.collisions)

    # --- a target's books -----------------------------------------------------------------------

    def open(self, index: int, percept: Percept) -> FruitRecord:
        """The record of the fruit behind target ``index``'s percept (a new false-positive record when no
        fruit is there), its contact loads watched from now on."""
        centre = np.asarray(percept.measurement.centre_world_m, dtype=float)
        fruit = self.truth_of(centre)
        earlier = self.records[fruit.id].outcome if fruit is not None and fruit.id in self.records else None
        record = self._record_for(fruit, percept)
        monitor = None
        if fruit is not None:
            monitor = ContactMonitor(self.scene.client, self.scene.robot.body_id, fruit.body_id,
                                     fruit.true_diameter_m / 2, links=self.hand_links)
            self.scene.sim.add_hook(monitor)
        self._cases[index] = _Case(fruit, monitor, earlier)
        self.collisions.ignored_body = None if fruit is None else fruit.body_id
        return record

    def fruit_of(self, target: Target) -> Fruit | None:
        """The true fruit behind ``target`` (None for a false positive): for scoring and tests only."""
        return self._cases[target.index].fruit

    def stop_watching(self, target: Target) -> None:
        """The pick is over: the contact monitor stops, its peak load goes into the record."""
        monitor = self._cases[target.index].monitor
        self.collisions.ignored_body = None
        if monitor is not None:
            self.scene.sim.remove_hook(monitor)
            target.record.max_contact_force_n = monitor.max_force_n
            target.record.max_contact_pressure_pa = monitor.max_pressure_pa

    def score(self, target: Target, released: bool) -> Outcome:
        """The fruit's outcome after an attempt (``released``: the hand opened over its bin), from the
        bins' contents, the stem and the contact pressure; sets the record's ``bin_landed``."""
        case = self._cases[target.index]
        fruit = case.fruit
        if fruit is None:
            return Outcome.MISSED
        landed = [b.grade for b in self.scene.bins if fruit.id in b.contents()]
        target.record.bin_landed = landed[0] if landed else None
        damaged = case.monitor.max_pressure_pa > self.scenario.episode.bruise_pressure_limit_pa
        if landed:
            return Outcome.DAMAGED if damaged else Outcome.PICKED
        if released:  # released over its bin, yet not in it: say where it went (for the user's diagnosis)
            bin_ = self.scene.bin_for_grade(target.record.grade_assigned)
            miss = fruit.position_m() - bin_.drop_point_m(0.0)
            target.record.failures.append(
                f"place: released over bin {bin_.grade}; came to rest {np.hypot(miss[0], miss[1]) * 100:.0f} cm "
                f"beside its centre, {miss[2] * 100:+.0f} cm from its rim")
        if not fruit.attached:
            return Outcome.DAMAGED if damaged else Outcome.DROPPED
        return Outcome.MISSED

    def close_books(self, target: Target, outcome: Outcome | None, now_s: float) -> None:
        """The fruit's final outcome: ``outcome``, or scored now when None; a fruit already lost before
        keeps that outcome unless it is picked this time."""
        record = target.record
        if outcome is None:
            outcome = self.score(target, released=False)
        earlier = self._cases[target.index].earlier_outcome
        if earlier is not None and outcome != Outcome.PICKED:
            outcome = earlier  # a second look at a fruit already lost changes nothing
        record.outcome = outcome
        self.events.append({"fruit": record.id, "outcome": outcome, "sim_time_s": now_s})

    # --- the episode's end ----------------------------------------------------------------------

    def fruits(self) -> list[FruitRecord]:
        """Every fruit's record in the scene's order: those handled, those knocked off their stems during
        another fruit's pick, and those in the working section never detected."""
        section = self.scenario.episode.working_section
        fruits = []
        for f in self.scene.fruits:
            rec = self.records.get(f.id)
            if rec is None:
                rec = self._new_record(f)
                if not f.attached:
                    rec.outcome = Outcome.DROPPED
                    rec.reason = "knocked off its stem during another fruit's pick"
                elif not section.contains(f.position_m()):
                    continue
            fruits.append(rec)
        self._judge_reachability(fruits)
        return fruits

    def _judge_reachability(self, records: list[FruitRecord]) -> None:
        """Each record's ``referee_reachable``; a fruit the robot called unreachable that the referee can
        reach is missed (the robot's reason stays in its failures)."""
        from workcell.referee.reachability import reachable
        from workcell.world.planning_world import PlanningWorld

        by_id = {f.id: f for f in self.scene.fruits}
        todo = [r for r in records if r.referee_reachable is None]
        touched = (Outcome.PICKED, Outcome.DAMAGED, Outcome.DROPPED)
        world = None
        try:
            for rec in todo:
                fruit = by_id.get(rec.id)
                if rec.outcome in touched or fruit is None or not fruit.attached:
                    rec.referee_reachable = True  # the hand got to it (or knocked it off on the way to another)
                    continue
                if world is None:
                    world = PlanningWorld.from_scene(self.scene, clearance_m=REACHABILITY_CLEARANCE_M)
                with world.active():
                    rec.referee_reachable = reachable(world, self.scene.robot, fruit, self.scene.fruits, self.rng)
                if rec.outcome == Outcome.UNREACHABLE and rec.referee_reachable:
                    rec.outcome = Outcome.MISSED
                    rec.failures.append("referee: reachable with the exact geometry")
        finally:
            if world is not None:
                world.close()

    # --- truth ----------------------------------------------------------------------------------

    def truth_of(self, centre_m: np.ndarray) -> Fruit | None:
        """The true fruit nearest a perceived centre (within ``MATCH_RADIUS_M``)."""
        return self.scene.fruit_near(centre_m, MATCH_RADIUS_M)

    def _new_record(self, fruit: Fruit) -> FruitRecord:
        return FruitRecord(id=fruit.id, species=fruit.species, true_diameter_m=fruit.true_diameter_m,
                           true_mass_kg=fruit.mass_kg, grade_true=self.scenario.grade_of(fruit.true_diameter_m))

    def _record_for(self, fruit: Fruit | None, percept: Percept) -> FruitRecord:
        m = percept.measurement
        if fruit is None:
            self.false_positives += 1
            return FruitRecord(id=f"fp{self.false_positives:02d}", species=m.species, true_diameter_m=float("nan"),
                               estimated_diameter_m=m.diameter_m)
        record = self.records.get(fruit.id)
        if record is None:
            record = self._new_record(fruit)
            self.records[fruit.id] = record
        record.estimated_diameter_m = m.diameter_m
        record.grade_assigned = self.scenario.grade_of(m.diameter_m)
        return record
