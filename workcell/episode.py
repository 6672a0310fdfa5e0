"""A harvesting episode: survey the canopy, then pick fruit by fruit with the paper's retry loop.

Lifecycle (after ManiSkill's task layout): :meth:`Episode.reset` builds the scene on a fresh pybullet
client from the episode's seed; :meth:`Episode.next_target` surveys with the platform camera and
returns the next fruit to pick (in an order that shortens travel); :meth:`Episode.attempt` tries one
grasp configuration on it; :meth:`Episode.pick` runs the whole loop for one fruit (fresh perception
and the next-ranked configuration after a failure); :meth:`Episode.run` does every fruit and returns
an :class:`EpisodeResult`. The robot acts only on what its sensors give it; the scene's truth is read
only to score each fruit's outcome.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pybullet as p

from perception.camera import CameraModel, look_at
from perception.capture import capture, release_renderer, select_renderer
from perception.pipeline import Percept, perceive_frame
from planning.pybullet_checker import TargetAllowance
from strategy.chooser import GraspChooser, ObjectAttributes, Ranking
from workcell.commands.perceive import perception_settings, species_priors
from workcell.contact_monitor import ContactMonitor
from workcell.grasp_poses import TcpPose, drop_pose, grasp_pose
from workcell.metrics import FruitRecord, summarize
from workcell.pick import PULL_BACK_M, TWIST_RAD, Mover, StageClock, candidate_approaches, wrist_reading_n
from workcell.scenario import Scenario, load_scenario
from workcell.scene import Scene, build
from workcell.sim import connect

log = logging.getLogger(__name__)

GRAVITY_M_S2 = 9.81
MATCH_RADIUS_M = 0.04
"""A percept is the same fruit as another (or as a true fruit, when scoring) within this distance."""

TRAVEL_CONFIGURATION = 1
"""The hand moves between picks open in pinch shape (fingers straight): the splayed envelop shape
reaches past the palm and would hit the arm in the folded poses."""

__all__ = ["Episode", "EpisodeResult", "run_episode", "summarize"]


@dataclass
class Target:
    """A fruit the robot has seen and means to pick (perception only)."""

    index: int
    percept: Percept

    @property
    def centre_m(self) -> np.ndarray:
        return np.asarray(self.percept.measurement.centre_world_m, dtype=float)


@dataclass
class AttemptResult:
    """What one grasp attempt came to."""

    configuration: int
    ok: bool
    stage: str
    """Where it ended: "reach", "approach", "grasp", "detach", "place", or "done"."""
    reason: str = ""
    unreachable: bool = False


@dataclass
class EpisodeResult:
    scenario: str
    seed: int
    sim_time_s: float
    wall_time_s: float
    fruits: list[FruitRecord]
    stage_time_s: dict[str, float]
    renderer: str
    false_positives: int = 0
    tcp_tracking_error_m_max: float | None = None
    events: list[dict[str, Any]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {
            "scenario": self.scenario,
            "seed": self.seed,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "renderer": self.renderer,
            "stage_time_s": dict(self.stage_time_s),
            "false_positives": self.false_positives,
            "tcp_tracking_error_m_max": self.tcp_tracking_error_m_max,
            "fruits": [f.to_json() for f in self.fruits],
            "events": self.events,
        }


class Episode:
    """One seeded episode on its own pybullet client."""

    def __init__(self, scenario: Scenario | str, seed: int, *, gui: bool = False, video_path=None,
                 chooser: GraspChooser | None = None) -> None:
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.seed = int(seed)
        self.gui = gui
        self.video_path = video_path
        self.chooser = chooser if chooser is not None else GraspChooser.load(self.scenario.strategy.model)
        self.client: int | None = None
        self.scene: Scene | None = None
        self.video = None

    # --- lifecycle ------------------------------------------------------------------------------------

    def reset(self) -> None:
        self.close()
        self.rng = np.random.default_rng(self.seed)
        self.client = connect(self.gui)
        self.renderer = select_renderer(self.client)  # before any body: the EGL plugin needs that
        self.scene = build(self.client, self.scenario, self.rng, seed=self.seed)
        self.sim = self.scene.sim
        self.robot = self.scene.robot
        self.hand = self.robot.hand
        self.hand.max_grip_force_n = max(self.hand.max_grip_force_n, self.scenario.episode.grip_force_n)
        self.clock = StageClock()
        self.priors = species_priors(self.scenario)
        self.settings = perception_settings(self.scenario)
        self.platform_camera = CameraModel.from_config(self.scenario.camera.platform, "camera.platform")
        self.wrist_camera = CameraModel.from_config(self.scenario.camera.wrist, "camera.wrist")
        self.mover = Mover(self.robot, self.sim, self._obstacles, self.scenario.planner, self.rng, self.clock)
        self.ft_joint = self.robot.joint_index("palm_joint")
        p.enableJointForceTorqueSensor(self.robot.body_id, self.ft_joint, True, physicsClientId=self.client)
        self.records: dict[str, FruitRecord] = {}
        self.picked_percepts: list[np.ndarray] = []
        self.failed_percepts: list[np.ndarray] = []
        self.events: list[dict[str, Any]] = []
        self.false_positive_count = 0
        self.wall_t0 = time.perf_counter()
        self.sim_t0 = self.sim.sim_time_s
        self.hand.preshape(TRAVEL_CONFIGURATION, self.sim)
        self._settle(0.5)
        if self.video_path is not None:
            from workcell.video import VideoRecorder

            eye, target = self._video_view()
            self.video = VideoRecorder(self.sim, self.video_path, eye_m=eye, target_m=target,
                                       renderer=self.renderer.flag)
        self._bin_q: dict[str, np.ndarray] = {}

    def close(self) -> None:
        if self.video is not None:
            self.video.abort()
            self.video = None
        if self.client is not None and p.isConnected(physicsClientId=self.client):
            release_renderer(self.renderer)
            p.disconnect(physicsClientId=self.client)
        self.client = None

    def __enter__(self) -> Episode:
        self.reset()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- perception -----------------------------------------------------------------------------------

    def survey(self) -> list[Percept]:
        """Fruit seen by the platform camera inside the working section."""
        percepts: list[Percept] = []
        cam = self.scenario.camera.platform
        with self.clock.timed("perception"):
            for position, look_at_m in cam.poses():
                pose = look_at(np.asarray(position), np.asarray(look_at_m), np.asarray(cam.up_m, dtype=float))
                frame = capture(self.client, self.platform_camera, pose, self.renderer)
                for q in perceive_frame(frame, self.priors, self.settings):
                    c = np.asarray(q.measurement.centre_world_m)
                    twin = next((k for k, o in enumerate(percepts) if np.linalg.norm(
                        np.asarray(o.measurement.centre_world_m) - c) < MATCH_RADIUS_M), None)
                    if twin is None:
                        percepts.append(q)
                    elif q.measurement.visible_fraction > percepts[twin].measurement.visible_fraction:
                        percepts[twin] = q
        section = self.scenario.episode.working_section
        return [q for q in percepts if section.contains(np.asarray(q.measurement.centre_world_m), -0.05)]

    def look_closer(self, expected_centre_m: np.ndarray) -> Percept | None:
        """The wrist camera's view of the fruit expected at ``expected_centre_m`` (None if not seen)."""
        with self.clock.timed("perception"):
            world_from_camera = self.robot.world_from_link(self.robot.spec.wrist_camera_link)
            frame = capture(self.client, self.wrist_camera, world_from_camera, self.renderer)
            percepts = perceive_frame(frame, self.priors, self.settings)
        best, best_d = None, MATCH_RADIUS_M
        for q in percepts:
            d = float(np.linalg.norm(np.asarray(q.measurement.centre_world_m) - expected_centre_m))
            if d < best_d and "cut_by_border" not in q.measurement.flags:
                best, best_d = q, d
        return best

    def next_target(self) -> Target | None:
        """The nearest not-yet-handled fruit the platform camera sees (the lift axis counts double)."""
        done = self.picked_percepts + self.failed_percepts
        candidates = [q for q in self.survey() if all(
            np.linalg.norm(np.asarray(q.measurement.centre_world_m) - c) > MATCH_RADIUS_M for c in done)]
        if not candidates:
            return None
        here = self.robot.tcp_pose().position_m
        weights = np.array([1.0, 1.0, 2.0])
        best = min(candidates, key=lambda q: float(np.linalg.norm(
            (np.asarray(q.measurement.centre_world_m) - here) * weights)))
        return Target(len(done), best)

    def choose(self, percept: Percept) -> Ranking:
        m = percept.measurement
        with self.clock.timed("strategy"):
            return self.chooser.choose(ObjectAttributes(dims_m=m.dims_m, weight_kg=m.weight_kg, volume_m3=m.volume_m3,
                                                        rotative=m.rotative, free_space=m.free_space))

    # --- one fruit ------------------------------------------------------------------------------------

    def pick(self, target: Target) -> FruitRecord:
        """The paper's loop for one fruit: choose, try, and on failure look again and take the next-ranked."""
        t0_sim, t0_wall = self.sim.sim_time_s, time.perf_counter()
        fruit = self._truth_of(target.centre_m)
        record = self._record_for(fruit, target)
        percept = target.percept
        ranking = self.choose(percept)
        record.reason = ranking.reason
        monitor = None
        if fruit is not None:
            monitor = ContactMonitor(self.client, self.robot.body_id, fruit.body_id, fruit.true_diameter_m / 2)
            self.sim.add_hook(monitor)
        outcome = "missed"
        try:
            for attempt in range(self.scenario.episode.max_attempts):
                configuration = ranking.configurations[attempt % len(ranking.configurations)]
                record.attempts = attempt + 1
                record.configurations_tried.append(configuration)
                record.configuration = configuration
                result = self.attempt(percept, configuration, record)
                if result.ok:
                    outcome = "picked"
                    break
                record.failures.append(f"{result.stage}: {result.reason}")
                if result.unreachable:
                    outcome = "unreachable"
                    break
                if fruit is not None and not fruit.attached:
                    outcome = "dropped"  # detached but lost: it is on the ground now
                    break
                # the paper's loop: extract the attributes again and take the next-ranked configuration
                again = self.look_closer(target.centre_m)
                if again is not None:
                    percept = again
        finally:
            if monitor is not None:
                self.sim.remove_hook(monitor)
        self._retreat_to_safe()
        if fruit is not None:
            record.max_contact_force_n = monitor.max_force_n
            record.max_contact_pressure_pa = monitor.max_pressure_pa
            landed = [b.grade for b in self.scene.bins if fruit.id in b.contents()]
            record.bin_landed = landed[0] if landed else None
            if outcome == "picked" and record.bin_landed is None:
                outcome = "dropped"
            if outcome in ("picked", "dropped") and (
                    monitor.max_pressure_pa > self.scenario.episode.bruise_pressure_limit_pa):
                outcome = "damaged"
        elif outcome == "picked":
            outcome = "dropped"
        record.outcome = outcome
        record.cycle_time_s = self.sim.sim_time_s - t0_sim
        record.wall_time_s = time.perf_counter() - t0_wall
        (self.picked_percepts if outcome == "picked" else self.failed_percepts).append(target.centre_m)
        return record

    def attempt(self, percept: Percept, configuration: int, record: FruitRecord | None = None) -> AttemptResult:
        """Reach, look closer, preshape, approach, close, detach, weigh and place, with one configuration."""
        m = percept.measurement
        centre = np.asarray(m.centre_world_m, dtype=float)
        radius = m.diameter_m / 2
        fruit_body = self._body_near(centre)  # which body the fingers touch (tactile), for the allowance
        approaches = candidate_approaches(centre, radius, m.free_directions)
        if not approaches:
            return AttemptResult(configuration, False, "reach", "perception found no free approach direction",
                                 unreachable=True)
        if self.hand.configuration != TRAVEL_CONFIGURATION:
            self.hand.preshape(TRAVEL_CONFIGURATION, self.sim)
        checker = self.mover.checker()
        try:
            chosen, q_pre = None, None
            for a in approaches:
                res = self.mover.ik(checker, a.pre_grasp, [self.robot.arm_q(), *self._ik_seeds()])
                if not res.ok:
                    continue
                chosen, q_pre = a, res.q
                break
            if chosen is None:
                return AttemptResult(configuration, False, "reach", "no verified IK for any free approach",
                                     unreachable=True)
            move = self.mover.plan_to(checker, q_pre)
        finally:
            checker.close()
        if not move.ok:
            return AttemptResult(configuration, False, "reach", move.reason)

        # a closer look with the wrist camera refines size and centre before the approach
        closer = self.look_closer(centre)
        if closer is not None:
            m = closer.measurement
            centre = np.asarray(m.centre_world_m, dtype=float)
            radius = m.diameter_m / 2
            if record is not None:
                record.estimated_diameter_m = m.diameter_m
        self.hand.preshape(configuration, self.sim)
        grasp = grasp_pose(configuration, centre, 2 * radius, chosen.grasp.quaternion_xyzw)
        target = TargetAllowance(fruit_body, centre, radius + 0.10) if fruit_body is not None else None
        checker = self.mover.checker(target=target, margin_m=0.0)
        try:
            path, why = self.mover.straight(checker, self.robot.arm_q(), grasp, check=False)
        finally:
            checker.close()
        if path is None:
            return AttemptResult(configuration, False, "approach", why)
        self.mover.execute(path, velocity_scale=0.35)

        state = self.hand.close(self.scenario.episode.grip_force_n, self.sim)
        touching = self._fingers_touching()
        if touching < 2:
            self.hand.open(self.sim)
            return AttemptResult(configuration, False, "grasp", f"only {touching} fingers touch (settled={state.settled})")

        # detach: pull back along the approach, twisting (apples) or clipped first (citrus)
        fruit = self.scene.fruit_of_body(fruit_body) if fruit_body is not None else None
        tare = self._tare_n
        if fruit is not None and fruit.detach_method == "clip" and fruit.attached:
            self.scene.clip(fruit.id)  # the clipper on the hand cuts the stem while the fingers hold
        back = TcpPose(grasp.position_m - chosen.approach_world * PULL_BACK_M, grasp.quaternion_xyzw)
        checker = self.mover.checker(allowed=(fruit_body,) if fruit_body is not None else (), margin_m=0.0)
        try:
            path, why = self.mover.straight(checker, self.robot.arm_q(), back, check=False)
        finally:
            checker.close()
        if path is None:
            self.hand.open(self.sim)
            return AttemptResult(configuration, False, "detach", why)
        if fruit is None or fruit.detach_method != "clip":
            path = path.copy()
            path[:, 6] += np.linspace(0.0, TWIST_RAD, len(path))
        self.mover.execute(path, velocity_scale=0.25)
        self._settle(0.25)
        if self._fingers_touching() < 2:
            self.hand.open(self.sim)
            return AttemptResult(configuration, False, "detach", "the fruit slipped out of the hand")
        # the palm joint's reaction grows by the fruit's weight (pybullet reports the child's pull on the joint)
        weight_n = float(wrist_reading_n(self.robot, self.ft_joint)[2] - tare[2]) if tare is not None else float("nan")
        mass_kg = weight_n / GRAVITY_M_S2
        if record is not None:
            record.estimated_mass_kg = mass_kg
        if not (0.3 * m.weight_kg < mass_kg < 3.0 * m.weight_kg):
            self.hand.open(self.sim)
            return AttemptResult(configuration, False, "detach",
                                 f"the wrist reads {mass_kg * 1000:.0f} g, not a free fruit of ~{m.weight_kg * 1000:.0f} g")

        diameter = self._fused_diameter(m, mass_kg)
        grade = self.scenario.grade_of(diameter)
        if record is not None:
            record.estimated_diameter_m = diameter
            record.grade_assigned = grade
        placed = self._place(grade, fruit_body)
        if not placed.ok:
            return AttemptResult(configuration, False, "place", placed.reason)
        return AttemptResult(configuration, True, "done")

    # --- helpers --------------------------------------------------------------------------------------

    @property
    def _tare_n(self) -> np.ndarray | None:
        return getattr(self, "_tare", None)

    def _fused_diameter(self, m, mass_kg: float) -> float:
        """Vision diameter and the diameter the weighed mass implies, weighted by their uncertainties."""
        prior = next(s for s in self.priors if s.name == m.species)
        if not (math.isfinite(mass_kg) and mass_kg > 0):
            return m.diameter_m
        shape = m.dims_m[0] * m.dims_m[1] * m.dims_m[2] / max(m.diameter_m, 1e-6) ** 3
        d_mass = (6.0 * mass_kg / (math.pi * prior.density_kg_m3 * max(shape, 0.5))) ** (1.0 / 3.0)
        var_vision = (0.0015) ** 2
        var_mass = (d_mass * 0.04 / 3.0) ** 2 + (d_mass * 0.02) ** 2  # density spread, sensor noise
        w = var_mass / (var_mass + var_vision)
        return float(w * m.diameter_m + (1 - w) * d_mass)

    def _place(self, grade: str, fruit_body: int | None):
        from workcell.pick import MoveResult

        bin_ = self.scene.bin_for_grade(grade)
        pose = drop_pose(bin_.drop_point_m(0.12))
        allowed = (fruit_body,) if fruit_body is not None else ()
        checker = self.mover.checker(allowed=allowed)
        try:
            q_goal = self._bin_q.get(grade)
            if q_goal is None:
                res = self.mover.ik(checker, pose, [self.robot.arm_q(), *self._ik_seeds()])
                if not res.ok:
                    return MoveResult(False, f"no IK over bin {grade}: {res.reason}")
                q_goal = res.q
                self._bin_q[grade] = q_goal
            move = self.mover.plan_to(checker, q_goal)
        finally:
            checker.close()
        if not move.ok:
            return move
        self.hand.open(self.sim)
        self._settle(0.4)
        return MoveResult(True)

    def _retreat_to_safe(self) -> None:
        """After a pick: hand open and tared for the next reach (tare: the sensor with an empty hand)."""
        self.hand.preshape(TRAVEL_CONFIGURATION, self.sim)
        self._settle(0.1)
        self._tare = wrist_reading_n(self.robot, self.ft_joint)

    def _settle(self, duration_s: float) -> None:
        from workcell.motion import hold

        with self.clock.timed("execution"):
            hold(self.robot, self.sim, duration_s)

    def _fingers_touching(self) -> int:
        """Tactile: how many fingers feel a contact with anything outside the robot."""
        contacts = self.hand.contacts_any()
        return sum(1 for forces in contacts.values() if sum(forces.values()) > 0.2)

    def _body_near(self, centre_m: np.ndarray) -> int | None:
        """The body at the point perception measured (a ray pick: the robot knows where it reaches)."""
        hits = p.rayTest(centre_m + np.array([-0.2, 0.0, 0.0]), centre_m, physicsClientId=self.client)
        for hit in hits:
            if hit[0] >= 0 and hit[0] in self.scene.fruit_body_ids():
                return hit[0]
        fruit = self._truth_of(centre_m)
        return None if fruit is None else fruit.body_id

    def _obstacles(self) -> tuple[int, ...]:
        return self.scene.obstacle_body_ids() + self.scene.fruit_body_ids()

    def _ik_seeds(self) -> list[np.ndarray]:
        return [np.asarray(q, dtype=float) for q in self.robot.spec.keyframes.values()]

    def _truth_of(self, centre_m: np.ndarray):
        """Scoring only: the true fruit nearest a perceived centre."""
        best, best_d = None, MATCH_RADIUS_M
        for f in self.scene.fruits:
            d = float(np.linalg.norm(f.position_m() - centre_m))
            if d < best_d:
                best, best_d = f, d
        return best

    def _record_for(self, fruit, target: Target) -> FruitRecord:
        m = target.percept.measurement
        if fruit is None:
            self.false_positive_count += 1
            return FruitRecord(id=f"fp{self.false_positive_count:02d}", species=m.species, true_diameter_m=float("nan"),
                               estimated_diameter_m=m.diameter_m)
        record = self.records.get(fruit.id)
        if record is None:
            record = FruitRecord(id=fruit.id, species=fruit.species, true_diameter_m=fruit.true_diameter_m,
                                 true_mass_kg=fruit.mass_kg, grade_true=self.scenario.grade_of(fruit.true_diameter_m))
            self.records[fruit.id] = record
        record.estimated_diameter_m = m.diameter_m
        record.grade_assigned = self.scenario.grade_of(m.diameter_m)
        return record

    def _video_view(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        section = self.scenario.episode.working_section
        centre = (np.asarray(section.min_m) + np.asarray(section.max_m)) / 2
        eye = (float(centre[0]) - 2.6, float(centre[1]) - 2.2, float(centre[2]) + 0.6)
        return eye, (float(centre[0]) - 0.3, float(centre[1]), float(centre[2]) - 0.3)

    # --- the whole episode ----------------------------------------------------------------------------

    def run(self, progress=None) -> EpisodeResult:
        if self.client is None:
            self.reset()
        self._retreat_to_safe()
        limit = self.scenario.episode.max_duration_s
        while self.sim.sim_time_s - self.sim_t0 < limit:
            target = self.next_target()
            if target is None:
                break
            record = self.pick(target)
            self.events.append({"fruit": record.id, "outcome": record.outcome, "sim_time_s": self.sim.sim_time_s})
            if progress is not None:
                progress(record)
        return self.result()

    def result(self) -> EpisodeResult:
        section = self.scenario.episode.working_section
        fruits = []
        for f in self.scene.fruits:
            rec = self.records.get(f.id)
            if rec is None:
                rec = FruitRecord(id=f.id, species=f.species, true_diameter_m=f.true_diameter_m, true_mass_kg=f.mass_kg,
                                  grade_true=self.scenario.grade_of(f.true_diameter_m))
                if not f.attached:
                    rec.outcome = "dropped"
                    rec.reason = "knocked off its stem during another fruit's pick"
                elif not section.contains(f.position_m()):
                    continue
            fruits.append(rec)
        if self.video is not None:
            self.video.close()
            self.video = None
        errors = self.mover.tracking_errors_m
        return EpisodeResult(
            scenario=self.scenario.name, seed=self.seed, sim_time_s=self.sim.sim_time_s - self.sim_t0,
            wall_time_s=time.perf_counter() - self.wall_t0, fruits=fruits, stage_time_s=dict(self.clock.seconds),
            renderer=self.renderer.name, false_positives=self.false_positive_count,
            tcp_tracking_error_m_max=max(errors) if errors else None, events=self.events,
        )


def run_episode(scenario: Scenario | str, seed: int, *, video_path=None, gui: bool = False,
                chooser: GraspChooser | None = None, progress=None) -> EpisodeResult:
    """Build, run and close one episode."""
    episode = Episode(scenario, seed, gui=gui, video_path=video_path, chooser=chooser)
    try:
        episode.reset()
        return episode.run(progress=progress)
    finally:
        episode.close()
