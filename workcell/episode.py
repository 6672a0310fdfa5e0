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
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pybullet as p

from perception.camera import CameraModel
from perception.capture import capture, release_renderer, select_renderer
from perception.pipeline import Percept, perceive_frame, sees_past, view_quality
from perception.types import Frame
from planning.goal_set import lift_offsets_m
from planning.pybullet_checker import TargetAllowance
from planning.verify import recheck_path
from strategy.chooser import GraspChooser, ObjectAttributes, Ranking
from workcell.bins import RackBin
from workcell.contact_monitor import ContactMonitor
from workcell.grasp_poses import TcpPose, drop_pose, grasp_pose, quaternion_from_rotation
from workcell.hand import release_configuration
from workcell.metrics import FruitRecord, summarize
from workcell.perception_setup import perception_settings, species_priors, survey, sweep_poses
from workcell.pick import (
    APPROACH_SPEED_SCALE,
    DETACH_SPEED_SCALE,
    TWIST_RAD,
    WEIGH_SETTLE_S,
    Mover,
    StageClock,
    candidate_approaches,
    pull_moves,
)
from workcell.planning_world import PlanningWorld
from workcell.scenario import Scenario, load_scenario
from workcell.scene import Scene, build
from workcell.sim import connect
from workcell.weighing import fused_diameter_m, is_free_load, weighed_kg

log = logging.getLogger(__name__)

PLANNING_CLEARANCE_M = 0.005
"""Obstacles in the planning world are inflated this much: every planned state keeps the robot 5 mm
clear of wood, bins and hanging fruit (1 cm made some pre-grasp poses near spurs unreachable)."""
RELEASE_S = 0.25
"""Time the fingers get to open over a bin."""
RELEASE_WAIT_S = 0.4
"""Then at most this long for the fruit to leave the open hand (it rolls off the thumb)."""
RELEASE_SWING_S = 1.0
"""At most this long for the hand to open wider when a fruit stays in it after a release."""
TOUCH_N = 0.2
"""A tactile reading above this normal force is a touch."""
LANDING_S = 0.3
"""Then the fruit falls about 20 cm and comes to rest; the bin's contents are read after this. The
arm does not wait for it: it starts the next reach, and the landing is checked (the bin's load cell,
scored from the truth) once this much time has passed."""
NEIGHBOUR_RADIUS_M = 0.15
"""Fruit this close to the target may be brushed on the straight approach and pull-back (see
Episode._neighbours_of): the open hand's reach around the fruit."""
GONE_REASON = "the wrist camera sees through where the fruit was seen (moved or fallen since)"
ALTERNATIVE_DIRECTIONS = 6
"""Blocked approach directions (the most open first) searched for another arm posture with an open line."""
ALTERNATIVE_LIFTS_M = lift_offsets_m(span_m=0.3, step_m=0.05)[1:]
"""Lift offsets tried for another posture of a pre-grasp pose whose straight approach is blocked."""
TWIST_CHECK_STEP_M = 0.004
"""The twisting pull is checked at states between which no point of the robot moves further than this
(``planning.recheck_path`` with the checker's lever arms; the wrist camera, 8.2 cm off the axis, is
such a point)."""
PULL_CLEARANCE_M = 0.002
"""Where every detaching pull is blocked at the planning clearance, the pulls are tried keeping only this
much from the real wood and fruit (checked at 12 waypoints, not 6)."""
SWEEP_VISIBLE_MIN = 0.25
"""The sweep's views stand back in the aisle, clear of the fingers' close-up fragments: a fruit a quarter
seen there joins the work list (the wrist camera re-measures it up close before the grasp). Fruit the
platform missed are deep in the canopy: of 4 such fruit the sweep saw on 2 apple seeds, 3 were 17-43 % visible."""
MATCH_RADIUS_M = 0.04
"""A percept is the same fruit as another (or as a true fruit, when scoring) within this distance."""

SWEEP_CONFIGURATION = 2
"""The hand's shape during the sweep: parallel envelop puts fingers 1 and 2 side by side opposite the
thumb, 68 degrees round the palm from the wrist camera, and splays them out to the image's edges (the
travel shape has finger 2 30 degrees from the camera, across a fifth of each view). Fruit the sweep saw
from scratch on apple seeds 7 and 12: 28/30 in the travel shape, 31/30 in parallel pinch, 32/32 in this
one (31/30 in the travel shape before the camera was tilted)."""

DISCOVERY_VISIBLE_MIN = 0.5
"""A fruit first seen by the wrist camera joins the work list when at least this much of it shows."""

TRAVEL_CONFIGURATION = 3
"""The hand moves between picks open in centripetal pinch shape (fingers straight, 120 degrees apart):
the splayed envelop shapes reach past the palm and would hit the arm in the folded poses, and the
learned strategy ranks configuration 3 first for most fruit of the shipped scenarios, so the hand
usually arrives preshaped (no spread motion at the pre-grasp pose)."""

__all__ = ["Episode", "EpisodeResult", "run_episode", "summarize"]


@dataclass
class Target:
    """A fruit the robot has seen and is picking: what perception says, and the pick's bookkeeping."""

    index: int
    percept: Percept
    record: FruitRecord
    fruit: Any = None
    """The true fruit behind the percept: scoring only, never read by the robot's decisions."""
    t0_sim: float = 0.0
    t0_wall: float = 0.0
    monitor: ContactMonitor | None = None
    approach: Any = None
    ranking: Ranking | None = None
    wrist_rgb: np.ndarray | None = None
    attempted: bool = False
    last_mark_s: float | None = None
    earlier_outcome: str | None = None
    """Set when this fruit was handled before (e.g. dropped onto a branch and seen again)."""
    released_at_s: float | None = None
    """Simulated time the hand opened over the bin (its landing is checked LANDING_S later)."""

    @property
    def centre_m(self) -> np.ndarray:
        return np.asarray(self.percept.measurement.centre_world_m, dtype=float)

    @property
    def measurement(self):
        return self.percept.measurement

    @property
    def fruit_id(self) -> str:
        return self.record.id


@dataclass
class AttemptResult:
    """What one grasp attempt came to."""

    configuration: int
    ok: bool
    stage: str
    """Where it ended: "reach", "approach", "grasp", "detach", "place", or "done"."""
    reason: str = ""
    unreachable: bool = False
    gone: bool = False
    """The wrist camera looked through the place the fruit was seen at: it moved or fell meanwhile."""
    outcome: str = ""
    """The fruit's outcome so far (picked, dropped, damaged, missed, unreachable)."""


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
        self.wrist_settings = perception_settings(self.scenario, close_up=True)
        self.wrist_camera = CameraModel.from_config(self.scenario.camera.wrist, "camera.wrist")
        self.planning_world = PlanningWorld.from_scene(self.scene, clearance_m=PLANNING_CLEARANCE_M)
        self.mover = Mover(self.robot, self.sim, self._obstacles, self.scenario.planner, self.rng, self.clock,
                           world=self.planning_world)
        self.records: dict[str, FruitRecord] = {}
        self.handled_centres: list[np.ndarray] = []
        self._survey_cache: list[Percept] | None = None
        self._swept = not self.scenario.episode.wrist_sweep  # the wrist camera's sweep, once an episode
        self.current: Target | None = None
        self._in_flight: list[Target] = []
        self._last_wrist_frame: Frame | None = None
        self.events: list[dict[str, Any]] = []
        self.false_positive_count = 0
        self.wall_t0 = time.perf_counter()
        self.sim_t0 = self.sim.sim_time_s
        from workcell.motion import command

        start = self._clear_start()
        self.robot.set_arm_q(start)  # the episode starts with the arm at its ready pose,
        command(self.robot, start, np.zeros_like(start))  # and the servos hold it there (not the load pose)
        self.hand.preshape(TRAVEL_CONFIGURATION, self.sim)
        self._settle(0.5)
        if self.video_path is not None:
            from workcell.video import VideoRecorder

            eye, target = self._video_view()
            self.video = VideoRecorder(self.sim, self.video_path, eye_m=eye, target_m=target,
                                       renderer=self.renderer.flag,
                                       follow=lambda: self.robot.tcp_pose().position_m)
        self._bin_q: dict[str, np.ndarray] = {}

    def _clear_start(self) -> np.ndarray:
        """The "ready" keyframe, unless this seed's wood reaches into it (a spur in front of the forearm
        made every plan of two apple seeds start in collision): then the same posture at the nearest
        clear lift height, or another keyframe. Checked in the planning world with the travel hand."""
        keyframes = self.robot.spec.keyframes
        postures = [np.asarray(keyframes["ready"], dtype=float)]
        postures += [np.asarray(q, dtype=float) for name, q in keyframes.items() if name != "ready"]
        lo, hi = self.robot.arm_lower[0], self.robot.arm_upper[0]
        checker = self.mover.checker()
        checker.set_hand_q(self.hand.preshape_q(TRAVEL_CONFIGURATION))
        try:
            with checker.session():
                for posture in postures:
                    for dz in (0.0, 0.15, -0.15, 0.3, -0.3, 0.5, 0.7, 1.0):
                        q = posture.copy()
                        q[0] = float(np.clip(q[0] + dz, lo, hi))
                        if checker.is_valid(q):
                            return q
        finally:
            checker.close()
        log.warning("seed %d: no collision-free start posture found; starting at the ready pose", self.seed)
        return postures[0]

    def close(self) -> None:
        if self.video is not None:
            self.video.abort()
            self.video = None
        if getattr(self, "planning_world", None) is not None:
            self.planning_world.close()
            self.planning_world = None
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
        """Fruit seen by the platform camera stack inside the working section (each once, best view)."""
        with self.clock.timed("perception"):
            percepts = survey(self.client, self.scenario, self.renderer, self.priors, self.settings)
        section = self.scenario.episode.working_section
        return [q for q in percepts if section.contains(np.asarray(q.measurement.centre_world_m), -0.05)]

    def sweep(self) -> int:
        """The wrist camera looks into the canopy from each of ``sweep_poses`` (the nearest next), and
        the fruit it sees well that nobody handled join the work list (:meth:`_note_discoveries`); the
        number that joined. Views the arm cannot reach or plan to are skipped."""
        before = len(self._survey_cache or [])
        camera_link = self.robot.spec.wrist_camera_link
        tcp_in_camera = (np.linalg.inv(self.robot.world_from_link(camera_link))
                         @ self.robot.world_from_link(self.robot.spec.tcp_link))  # the camera is fixed on the palm
        views = sweep_poses(self.scenario)
        if self.hand.configuration != SWEEP_CONFIGURATION:
            self.hand.preshape(SWEEP_CONFIGURATION, self.sim)
        while views:
            here = self.robot.world_from_link(camera_link)[:3, 3]
            view = min(views, key=lambda v: float(np.linalg.norm(v[:3, 3] - here)))
            views = [v for v in views if v is not view]
            goal = view @ tcp_in_camera
            pose = TcpPose(goal[:3, 3], quaternion_from_rotation(goal[:3, :3]))
            checker = self.mover.checker(allowed=self._fruit_touching_robot())
            try:
                res = self.mover.ik(checker, pose, [self.mover.current_q(), *self._ik_seeds()])
                move = self.mover.plan_to(checker, res.q) if res.ok else None
            finally:
                checker.close()
            if move is None or not move.ok:
                log.debug("sweep: view at %s skipped (%s)", np.round(view[:3, 3], 2),
                          "no IK" if move is None else move.reason)
                continue
            self._wrist_look(SWEEP_VISIBLE_MIN)
        added = len(self._survey_cache or []) - before
        log.info("sweep: %d fruit the platform cameras missed", added)
        return added

    def look_closer(self, expected_centre_m: np.ndarray) -> Percept | None:
        """The wrist camera's view of the fruit expected at ``expected_centre_m`` (None if not seen)."""
        percepts = self._wrist_look(DISCOVERY_VISIBLE_MIN)
        best, best_d = None, MATCH_RADIUS_M
        for q in percepts:
            d = float(np.linalg.norm(np.asarray(q.measurement.centre_world_m) - expected_centre_m))
            if d < best_d and "cut_by_border" not in q.measurement.flags:
                best, best_d = q, d
        return best

    def _wrist_look(self, visible_min: float) -> list[Percept]:
        """Capture and perceive the wrist camera's view where the arm is now (kept as the last wrist
        frame); fruit it sees at least ``visible_min`` that nobody handled join the work list."""
        with self.clock.timed("perception"):
            world_from_camera = self.robot.world_from_link(self.robot.spec.wrist_camera_link)
            frame = capture(self.client, self.wrist_camera, world_from_camera, self.renderer)
            self._last_wrist_frame = frame
            percepts = perceive_frame(frame, self.priors, self.wrist_settings)
        self._note_discoveries(percepts, visible_min)
        return percepts

    def _note_discoveries(self, percepts: list[Percept], visible_min: float) -> None:
        """Fruit the wrist camera sees that the platform cameras missed (behind leaves or other fruit from
        the platform) join the work list. Only views not cut by the border, at least ``visible_min`` seen
        (up close ``DISCOVERY_VISIBLE_MIN``: the fingers or a leaf edge in the close view must not send the
        arm after a fragment), in the working section."""
        section = self.scenario.episode.working_section
        known = [np.asarray(q.measurement.centre_world_m) for q in self._survey_cache or []] + list(self.handled_centres)
        for q in percepts:
            m = q.measurement
            centre = np.asarray(m.centre_world_m)
            if ("cut_by_border" in m.flags or m.visible_fraction < visible_min
                    or not section.contains(centre, -0.05)):
                continue
            if all(np.linalg.norm(centre - c) > MATCH_RADIUS_M for c in known):
                log.debug("wrist camera: a fruit the survey missed at %s", np.round(centre, 3))
                self._survey_cache = [*(self._survey_cache or []), q]
                known.append(centre)

    def choose(self, percept: Percept) -> Ranking:
        m = percept.measurement
        with self.clock.timed("strategy"):
            return self.chooser.choose(ObjectAttributes(dims_m=m.dims_m, weight_kg=m.weight_kg, volume_m3=m.volume_m3,
                                                        rotative=m.rotative, free_space=m.free_space))

    # --- one fruit ------------------------------------------------------------------------------------

    def next_target(self) -> Target | None:
        """Finish the current fruit, then survey and reach the next one: the hand waits at its pre-grasp
        pose with a fresh wrist-camera look and the chooser's ranking. Fruit that cannot be reached are
        recorded as such on the way. None when nothing is left to pick."""
        self._finish_current()
        while self.sim.sim_time_s - self.sim_t0 < self.scenario.episode.max_duration_s:
            percept = self._nearest_unhandled()
            if percept is None:
                return None
            target = self._begin(percept)
            reached = self._reach(target)
            if reached.ok:
                return target
            target.record.failures.append(f"{reached.stage}: {reached.reason}")
            # a fruit gone from where it was seen is scored where it is (on its stem elsewhere: a later
            # survey may find it there; on the ground: knocked off)
            self._finish_current("unreachable" if reached.unreachable else None if reached.gone else "missed")
        return None

    def attempt(self, configuration: int, await_landing: bool = False) -> AttemptResult:
        """One grasp of the current target with ``configuration``, from its pre-grasp pose.

        After a release over the bin the outcome is "released" (the arm moves on while the fruit falls;
        :meth:`land` scores it), or, with ``await_landing``, the arm holds until it has landed and the
        outcome is final."""
        target = self.current
        if target is None:
            raise RuntimeError("no current target: call next_target() first")
        record = target.record
        record.attempts += 1
        record.configurations_tried.append(configuration)
        record.configuration = configuration
        if target.attempted:  # the paper's loop: back to the pre-grasp pose, look again
            again = self._return_and_look(target)
            if not again.ok:
                result = AttemptResult(configuration, False, again.stage, again.reason, gone=again.gone, outcome="missed")
                record.failures.append(f"{result.stage}: {result.reason}")
                if again.gone:
                    result.outcome = self._score(target, result)
                return result
        target.attempted = True
        result = self._grasp_and_place(target, configuration)
        if not result.ok:
            record.failures.append(f"{result.stage}: {result.reason}")
            result.outcome = self._score(target, result)
        elif await_landing:
            self._settle(max(0.0, target.released_at_s + LANDING_S - self.sim.sim_time_s))
            result.outcome = self._score(target, result)
        else:
            result.outcome = "released"  # in the air: scored once it has landed (see land())
        return result

    def pick(self, target: Target) -> FruitRecord:
        """The paper's loop for one reached fruit: the ranked configurations in turn, up to the limit."""
        for k in range(self.scenario.episode.max_attempts):
            configuration = target.ranking.configurations[k % len(target.ranking.configurations)]
            result = self.attempt(configuration)
            if result.ok or result.gone or result.outcome in ("dropped", "damaged"):
                break
        record = target.record
        self._finish_current()
        return record

    # --- the steps of a pick --------------------------------------------------------------------------

    def _unhandled(self, percepts: list[Percept]) -> list[Percept]:
        done = self.handled_centres
        return [q for q in percepts if all(
            np.linalg.norm(np.asarray(q.measurement.centre_world_m) - c) > MATCH_RADIUS_M for c in done)]

    def _nearest_unhandled(self) -> Percept | None:
        """The nearest fruit the platform cameras saw that was not handled yet (the lift axis counts double).

        The canopy is surveyed once and the list worked through (the wrist camera re-measures each
        fruit up close before the grasp); when it runs out, a fresh survey catches fruit that were hidden
        or have moved, and the episode ends when that finds nothing new."""
        candidates = self._unhandled(self._survey_cache or [])
        if not candidates:
            self._survey_cache = self.survey()
            candidates = self._unhandled(self._survey_cache)
        if not candidates and not self._swept:
            self._swept = True
            self.sweep()
            candidates = self._unhandled(self._survey_cache)
        if not candidates:
            return None
        # from the last fruit (the arm comes back from the bins to the canopy): a short tour along the wall
        here = self.handled_centres[-1] if self.handled_centres else self.robot.tcp_pose().position_m
        weights = np.array([1.0, 1.0, 2.0])
        return min(candidates, key=lambda q: float(np.linalg.norm(
            (np.asarray(q.measurement.centre_world_m) - here) * weights)))

    def _begin(self, percept: Percept) -> Target:
        centre = np.asarray(percept.measurement.centre_world_m, dtype=float)
        fruit = self._truth_of(centre)  # scoring only
        earlier = self.records[fruit.id].outcome if fruit is not None and fruit.id in self.records else None
        record = self._record_for(fruit, percept)
        target = Target(len(self.handled_centres), percept, record=record, fruit=fruit,
                        t0_sim=self.sim.sim_time_s, t0_wall=time.perf_counter(), earlier_outcome=earlier)
        self.handled_centres.append(centre)
        if fruit is not None:
            target.monitor = ContactMonitor(self.client, self.robot.body_id, fruit.body_id, fruit.true_diameter_m / 2,
                                            links=self.hand.contact_link_indices)
            self.sim.add_hook(target.monitor)
        self.current = target
        return target

    def _reach(self, target: Target) -> AttemptResult:
        """IK on every free approach direction, plan and move to the first pre-grasp pose that works,
        then look closer with the wrist camera and rank the configurations."""
        m = target.percept.measurement
        approaches = candidate_approaches(np.asarray(m.centre_world_m), m.diameter_m / 2, m.free_directions)
        if not approaches:
            return AttemptResult(0, False, "reach", "perception found no free approach direction", unreachable=True)
        if self.hand.configuration != TRAVEL_CONFIGURATION:
            self.hand.preshape(TRAVEL_CONFIGURATION, self.sim)
        centre = np.asarray(m.centre_world_m, dtype=float)
        fruit_body = self._body_near(centre)
        ranked = self.choose(target.percept).configurations[:self.scenario.episode.max_attempts]
        likely = ranked[0]  # the wrist look may still change it
        # No contact with the target on the way to the pre-grasp pose: a path that grazes it there pushes
        # it off its stem (the fingers sweep sideways past it). Only the straight approach may touch it.
        checker = self.mover.checker(allowed=self._fruit_touching_robot())
        # The fingers are still swinging to the travel shape when the reach starts (the preshape after a
        # release finishes on the way): checked with the shape they would have arrived at the canopy in,
        # the path from the bins let a finger still in the last grasp's place sweep a neighbour off.
        checker.set_hand_q(self.hand.preshape_q(TRAVEL_CONFIGURATION))
        allowance = self._target_allowance(fruit_body, centre, m.diameter_m / 2)
        try:
            # The most open direction first; the first whose pre-grasp pose has a verified IK solution, a
            # straight line into the canopy and a planned path wins. Directions with IK but a blocked line
            # are kept for a second pass (the wrist look may still move the fruit's estimated centre).
            blocked_lines, move = [], None
            for a in approaches:
                res = self.mover.ik(checker, a.pre_grasp, [self.mover.current_q(), *self._ik_seeds()])
                if not res.ok:
                    continue
                if not self._approach_is_open(checker, res.q, likely, centre, m.diameter_m, a, allowance):
                    blocked_lines.append((a, res.q))
                    continue
                move = self.mover.plan_to(checker, res.q)
                if not move.ok and "timeout" in move.reason:  # other lift heights of the same pose
                    goals = self.mover.goal_set(checker, a.pre_grasp, res.q, accept=lambda q, a=a: self._approach_is_open(
                        checker, q, likely, centre, m.diameter_m, a, allowance))
                    if len(goals) > 1:
                        move = self.mover.plan_to(checker, goals)
                if move.ok:
                    target.approach = a
                    break
            if move is None or not move.ok:
                # Blocked for the likely configuration: directions where another configuration the
                # paper's loop would try has an open line come first (then the attempts that would only
                # meet a blocked line cost no motion), the rest after.
                def open_for(a, q, configurations) -> bool:
                    return any(self._approach_is_open(checker, q, c, centre, m.diameter_m, a, allowance)
                               for c in configurations)

                open_for_others = [open_for(a, q, ranked[1:]) for a, q in blocked_lines]  # each line once
                blocked_lines = [line for _, line in sorted(zip(open_for_others, blocked_lines, strict=True),
                                                            key=lambda pair: not pair[0])]
                if blocked_lines and not any(open_for_others):
                    # Blocked for every configuration at these postures: the arm's posture at another lift
                    # height (or elbow branch) may keep the forearm or the wrist off the wood, a neighbour
                    # or the lift carriage on the line (another posture freed 2 of 10 such fruit traced).
                    blocked_lines = self._other_postures(
                        checker, blocked_lines, lambda a, q: open_for(a, q, ranked)) + blocked_lines
                for a, q in blocked_lines:
                    move = self.mover.plan_to(checker, q)
                    if move.ok:
                        target.approach = a
                        break
        finally:
            checker.close()
        if move is None and not blocked_lines:
            return AttemptResult(0, False, "reach", "no verified IK for any free approach", unreachable=True)
        if move is None or not move.ok:
            return AttemptResult(0, False, "reach", move.reason if move is not None else "no approach line")
        if not self._look(target):
            return AttemptResult(0, False, "reach", GONE_REASON, gone=True)
        target.ranking = self.choose(target.percept)
        target.record.reason = target.ranking.reason
        return AttemptResult(0, True, "reach")

    def _other_postures(self, checker, blocked_lines: list, is_open, limit: int = ALTERNATIVE_DIRECTIONS):
        """For the first ``limit`` blocked (approach, q): the first other solution of its pre-grasp pose
        (lift offsets ``ALTERNATIVE_LIFTS_M``) whose straight line ``is_open``; [(approach, q)]."""
        found = []
        for a, q in blocked_lines[:limit]:
            goals = self.mover.goal_set(checker, a.pre_grasp, q, accept=lambda q2, a=a: is_open(a, q2),
                                        offsets_m=ALTERNATIVE_LIFTS_M, max_goals=2)
            found += [(a, g) for g in goals if not np.array_equal(g, q)]  # the set starts with q itself
        return found

    def _approach_is_open(self, checker, pre_grasp_q: np.ndarray, configuration: int, centre_m: np.ndarray,
                          diameter_m: float, approach, allowance: TargetAllowance | None) -> bool:
        """Whether the hand, preshaped for ``configuration`` at the pre-grasp posture, has a collision-free
        straight line to the grasp pose, touching only the target (``allowance``). Checked with that hand
        shape; the checker's hand (to the travel shape the reach is checked with) and allowance are put
        back after."""
        checker.set_hand_q(self.hand.preshape_q(configuration))
        saved, checker.target = checker.target, allowance
        saved_allowed = checker.allowed_body_ids
        checker.allowed_body_ids = saved_allowed | set(self._neighbours_of(centre_m))
        try:
            with checker.session():
                if not checker.is_valid(pre_grasp_q):
                    return False
            grasp = grasp_pose(configuration, centre_m, diameter_m, approach.grasp.quaternion_xyzw)
            line, _ = self.mover.straight(checker, pre_grasp_q, grasp)
            return line is not None
        finally:
            checker.target = saved
            checker.allowed_body_ids = saved_allowed
            checker.set_hand_q(self.hand.preshape_q(TRAVEL_CONFIGURATION))

    def _look(self, target: Target) -> bool:
        """The wrist camera's close look replaces the fruit's size and centre when it is the better view
        of the same fruit (as between platform cameras: ``view_quality``; up close a neighbour or the
        fingers can hide part of it, and one such look measured a 59 mm orange as 69 mm).

        False when the look sees through the place the fruit was seen at: a neighbour's pick pushed it
        aside or off its stem since the survey (of 8 apple fruit on 20 seeds that the fingers closed on
        nothing, the 4 traced had been pushed 7-11 cm aside (3) or off (1), and the grasp knocked them off)."""
        closer = self.look_closer(target.centre_m)
        if closer is not None and view_quality(closer) >= view_quality(target.percept):
            target.percept = closer
            target.record.estimated_diameter_m = closer.measurement.diameter_m
        target.wrist_rgb = self._last_wrist_frame.rgb
        if closer is not None:
            return True
        return sees_past(self._last_wrist_frame, target.centre_m, target.measurement.diameter_m / 2) is not True

    def _return_and_look(self, target: Target) -> AttemptResult:
        """After a failed grasp: hand open, straight back to the pre-grasp pose, a fresh look."""
        self.hand.preshape(TRAVEL_CONFIGURATION, self.sim)
        m = target.percept.measurement
        fruit_body = self._body_near(target.centre_m)
        allowance = self._target_allowance(fruit_body, target.centre_m, m.diameter_m / 2)
        checker = self.mover.checker(allowed=self._fruit_touching_robot(), target=allowance)
        try:
            path, why = self.mover.straight(checker, self.mover.current_q(), target.approach.pre_grasp)
        finally:
            checker.close()
        if path is None:
            return AttemptResult(0, False, "reach", why)
        self.mover.execute(path, velocity_scale=0.5)
        if not self._look(target):
            return AttemptResult(0, False, "reach", GONE_REASON, gone=True)
        return AttemptResult(0, True, "reach")

    def _grasp_and_place(self, target: Target, configuration: int) -> AttemptResult:
        """Preshape, approach, close, detach, weigh and place, with one configuration."""
        m = target.percept.measurement
        centre = np.asarray(m.centre_world_m, dtype=float)
        radius = m.diameter_m / 2
        chosen = target.approach
        fruit_body = self._body_near(centre)  # the body at the point the hand goes to (what the pads will feel)
        self._mark(target, "reach")
        self.hand.preshape(configuration, self.sim)  # the arm holds still meanwhile: the tare is at rest
        tare = self.hand.external_force_n()  # the hand at rest before it touches the fruit: the sensor's zero
        grasp = grasp_pose(configuration, centre, 2 * radius, chosen.grasp.quaternion_xyzw)
        allowance = self._target_allowance(fruit_body, centre, radius)
        checker = self.mover.checker(allowed=self._neighbours_of(centre), target=allowance)
        try:
            path, why = self.mover.straight(checker, self.mover.current_q(), grasp)
        finally:
            checker.close()
        if path is None:
            return AttemptResult(configuration, False, "approach", why)
        self.mover.execute(path, velocity_scale=APPROACH_SPEED_SCALE)

        state = self.hand.close(self.scenario.episode.grip_force_n, self.sim)
        touching = self._fingers_touching()
        if touching < 2:
            self.hand.open(self.sim)
            return AttemptResult(configuration, False, "grasp", f"only {touching} fingers touch (settled={state.settled})")

        self._mark(target, "grasp")
        # detach: pull back along the approach, twisting (apples) or clipped first (citrus)
        fruit = self.scene.fruit_of_body(fruit_body) if fruit_body is not None else None
        clip = fruit is not None and fruit.detach_method == "clip"
        path, why = self._pull_path(grasp, chosen.approach_world,
                                    ((fruit_body,) if fruit_body is not None else ()) + self._neighbours_of(centre),
                                    twists_rad=() if clip else (TWIST_RAD, -TWIST_RAD, TWIST_RAD / 2, -TWIST_RAD / 2))
        if path is None:  # planned before the stem is cut: a blocked pull-back leaves the fruit on its stem
            self.hand.open(self.sim)
            return AttemptResult(configuration, False, "detach", why)
        if clip and fruit.attached:
            self.scene.clip(fruit.id)  # the clipper on the hand cuts the stem while the fingers hold
        self.mover.execute(path, velocity_scale=DETACH_SPEED_SCALE)
        load_n = self._settle_and_weigh(tare)
        if self._fingers_touching() < 2:
            self.hand.open(self.sim)
            return AttemptResult(configuration, False, "detach", "the fruit slipped out of the hand")
        if not is_free_load(load_n, m.weight_kg):  # a transient (the fruit settling, a brushed neighbour)
            load_n = self._settle_and_weigh(tare)
        mass_kg = weighed_kg(load_n)
        target.record.estimated_mass_kg = mass_kg
        if not is_free_load(load_n, m.weight_kg):
            # Not a free fruit's weight while the fingers hold it (the hand leans on wood or a neighbour):
            # grade from vision alone and carry on (opening the hand here only dropped fruit that were
            # free: 6 of 320 in a 4-seed bench).
            log.info("%s: the wrist reads %s N, not a free fruit of ~%.0f g; grading from vision",
                     target.fruit_id, np.round(load_n, 2).tolist(), m.weight_kg * 1000)
            mass_kg = float("nan")
        prior = next(s for s in self.priors if s.name == m.species)
        diameter, target.record.size_source = fused_diameter_m(m.diameter_m, mass_kg, prior)
        target.record.vision_diameter_m = m.diameter_m
        grade = self.scenario.grade_of(diameter)
        target.record.estimated_diameter_m = diameter
        target.record.grade_assigned = grade
        self._mark(target, "detach")
        fruit_in_tcp = grasp.rotation().T @ (centre - grasp.position_m)  # where the hand holds the fruit
        placed = self._place(grade, fruit_body, fruit_in_tcp, radius)
        self._mark(target, "place")
        if not placed.ok:
            self._let_go(fruit_body)  # it drops here; wedged in the hand, the next grasp closed on it
            return AttemptResult(configuration, False, "place", placed.reason)
        target.released_at_s = self.sim.sim_time_s
        return AttemptResult(configuration, True, "done")

    def _pull_path(self, grasp: TcpPose, approach_world: np.ndarray, allowed: tuple[int, ...],
                   twists_rad: tuple[float, ...] = ()):
        """Joint waypoints of the detaching pull from the grasp (``pull_moves``, the preferred first), the
        wrist turning by the first of ``twists_rad`` whose swept states are clear (else none), or None
        and why. Where every pull is blocked at the planning clearance, the pulls are tried again
        closer to the wood (``PULL_CLEARANCE_M``, finer steps): the closed fingers around a fruit hanging
        beside its spur often cannot keep the full clearance from it on the way out (of 6 apple fruit traced
        whose every pull was blocked so, 3 were then picked).

        The twist is checked too: the wrist camera on the palm rim, 8.2 cm off the axis, sweeps round
        with it (unchecked, on apple seed 1 it struck a neighbour at 124 N and knocked it off its stem)."""
        why = ""
        clearance_m = self.mover.world.clearance_m if self.mover.world is not None else 0.0
        for slack_m, steps in ((0.0, 6), (max(0.0, clearance_m - PULL_CLEARANCE_M), 12)):
            checker = self.mover.checker(allowed=allowed, obstacle_slack_m=slack_m)
            try:
                for pull_world, pull_m in pull_moves(approach_world):
                    back = TcpPose(grasp.position_m + pull_world * pull_m, grasp.quaternion_xyzw)
                    path, reason = self.mover.straight(checker, self.mover.current_q(), back, steps=steps)
                    if path is None:
                        why = why or reason
                        continue
                    arms_m = checker.lever_arms_m() if twists_rad else None
                    for twist_rad in twists_rad:
                        twisted = path.copy()
                        twisted[:, 6] += np.linspace(0.0, twist_rad, len(path))
                        with self.clock.timed("planning"), checker.session():
                            if recheck_path(twisted, checker.is_valid, arms_m, TWIST_CHECK_STEP_M).ok:
                                return twisted, ""
                    return path, ""  # the pull itself is clear: no twist
            finally:
                checker.close()
        return None, why

    def _mark(self, target: Target, stage: str) -> None:
        """Add the simulated time since the last mark to ``stage`` in the fruit's record."""
        now = self.sim.sim_time_s
        last = target.last_mark_s if target.last_mark_s is not None else target.t0_sim
        target.record.stage_sim_time_s[stage] = target.record.stage_sim_time_s.get(stage, 0.0) + now - last
        target.last_mark_s = now

    def _score(self, target: Target, result: AttemptResult) -> str:
        """The fruit's outcome after an attempt, from the truth (scoring only)."""
        fruit = target.fruit
        if fruit is None:
            return "missed"
        landed = [b.grade for b in self.scene.bins if fruit.id in b.contents()]
        target.record.bin_landed = landed[0] if landed else None
        damaged = target.monitor.max_pressure_pa > self.scenario.episode.bruise_pressure_limit_pa
        if landed:
            return "damaged" if damaged else "picked"
        if result.ok:  # released over its bin, yet not in it: say where it went (for the user's diagnosis)
            bin_ = self.scene.bin_for_grade(target.record.grade_assigned)
            miss = fruit.position_m() - bin_.drop_point_m(0.0)
            target.record.failures.append(
                f"place: released over bin {bin_.grade}; came to rest {np.hypot(miss[0], miss[1]) * 100:.0f} cm "
                f"beside its centre, {miss[2] * 100:+.0f} cm from its rim")
        if not fruit.attached:
            return "damaged" if damaged else "dropped"
        return "missed"

    def _finish_current(self, outcome: str | None = None) -> None:
        """Close the books on the current target: its loads and cycle time, and its outcome (or, for a
        fruit still falling into its bin, once it has landed: see :meth:`land`)."""
        self.land()
        target = self.current
        if target is None:
            return
        self.current = None
        if target.monitor is not None:
            self.sim.remove_hook(target.monitor)
        record = target.record
        if target.monitor is not None:
            record.max_contact_force_n = target.monitor.max_force_n
            record.max_contact_pressure_pa = target.monitor.max_pressure_pa
        record.cycle_time_s = self.sim.sim_time_s - target.t0_sim
        record.wall_time_s = time.perf_counter() - target.t0_wall
        self.hand.preshape(TRAVEL_CONFIGURATION, self.sim, timeout_s=0.0)  # finishes during the next reach
        if outcome is None and target.released_at_s is not None and record.bin_landed is None:
            record.outcome = "released"
            self._in_flight.append(target)
            self.land()  # landed already when the attempt waited for it
        else:
            self._close_books(target, outcome)

    def land(self, wait: bool = False) -> None:
        """Score the fruit released over their bins that have had LANDING_S to land (``wait``: all of
        them, holding the arm still for the rest of that time). The rack bins' belts then carry what
        rests in them to the bulk bins."""
        for target in list(self._in_flight):
            due = target.released_at_s + LANDING_S
            if self.sim.sim_time_s < due:
                if not wait:
                    continue
                self._settle(due - self.sim.sim_time_s)
            self._in_flight.remove(target)
            self._close_books(target, self._score(target, AttemptResult(target.record.configuration or 0, True, "done")))
        for bin_ in self.scene.bins:
            if isinstance(bin_, RackBin):
                bin_.convey()

    def _close_books(self, target: Target, outcome: str | None) -> None:
        record = target.record
        if outcome is None:
            outcome = self._score(target, AttemptResult(record.configuration or 0, False, "done"))
        if target.earlier_outcome is not None and outcome != "picked":
            outcome = target.earlier_outcome  # a second look at a fruit already lost changes nothing
        record.outcome = outcome
        self.events.append({"fruit": record.id, "outcome": outcome, "sim_time_s": self.sim.sim_time_s})

    # --- helpers --------------------------------------------------------------------------------------

    def _place(self, grade: str, fruit_body: int | None, fruit_in_tcp: np.ndarray, radius_m: float):
        from workcell.pick import MoveResult

        bin_ = self.scene.bin_for_grade(grade)
        point = bin_.drop_point_m(0.12)
        shoulder = self.robot.link_pose("shoulder_link").position_m
        pose = drop_pose(point, point - shoulder)
        pose = TcpPose(point - pose.rotation() @ fruit_in_tcp, pose.quaternion_xyzw)  # the fruit over the bin
        allowed = ((fruit_body,) if fruit_body is not None else ()) + self._fruit_touching_robot()
        checker = self.mover.checker(allowed=allowed)
        checker.attach_sphere(radius_m, fruit_in_tcp)  # the held fruit must clear the wood as well
        try:
            # The rack rides the carriage, so the arm joints over a bin do not depend on the lift: keep the
            # lift where it is and reuse the bin's arm posture, re-solving only if it collides here.
            lift = float(self.mover.current_q()[0])
            q_goal = None
            cached = self._bin_q.get(grade)
            if cached is not None:
                q_goal = np.concatenate([[lift], cached])
                with checker.session():
                    if not checker.is_valid(q_goal):
                        q_goal = None
            if q_goal is None:
                q_goal = self.mover.ik_at_lift(checker, pose, lift)
                if q_goal is None:
                    return MoveResult(False, f"no collision-free posture over bin {grade} at lift {lift:.2f} m")
                self._bin_q[grade] = q_goal[1:].copy()
            move = self.mover.plan_to(checker, q_goal)
            if not move.ok and "timeout" in move.reason:
                # The posture over the bin does not depend on the lift: the same arm joints at other lift
                # heights are other goals for the way out of the canopy (opening the hand there drops it).
                goals = [q_goal]
                with checker.session():
                    for offset in lift_offsets_m(span_m=0.3, step_m=0.1)[1:]:
                        q = q_goal.copy()
                        q[0] = lift + offset
                        if checker.lower[0] <= q[0] <= checker.upper[0] and checker.is_valid(q):
                            goals.append(q)
                if len(goals) > 1:
                    move = self.mover.plan_to(checker, np.stack(goals))
        finally:
            checker.close()
        if not move.ok:
            return move
        if self._fingers_touching() < 2:
            return MoveResult(False, "the fruit was lost on the way to the bin")
        self._let_go(fruit_body, timeout_s=RELEASE_S)
        return MoveResult(True)

    def _let_go(self, fruit_body: int | None, timeout_s: float = 1.0) -> None:
        """Open the hand and wait (at most ``RELEASE_WAIT_S``) until no phalanx and no palm feels the fruit.

        Over a bin the arm moves on while the fruit falls (see :meth:`land`), but not while it still
        rolls off the thumb: an arm swinging away then flings it past the bin. A fruit still felt after
        the wait is wedged between the open distal phalanges (centripetal pinch, small apples): the hand
        opens wider, its proximal phalanges splayed out (``release_configuration``), which frees it.
        Left there, it went with the arm to the next fruit, where the hand closed on it again."""
        self.hand.open(self.sim, timeout_s=timeout_s)

        def hand_empty() -> bool:  # tactile: no phalanx and no palm contact left
            return self._fingers_touching() == 0 and (
                fruit_body is None or self.hand.palm_contact_n(fruit_body) < TOUCH_N)

        if not self.sim.run_for(RELEASE_WAIT_S, until=hand_empty) and self._fingers_touching() > 0:
            self.hand.preshape(release_configuration(self.hand.configuration), self.sim, timeout_s=RELEASE_SWING_S)
            self.sim.run_for(RELEASE_WAIT_S, until=hand_empty)

    def _settle(self, duration_s: float) -> None:
        from workcell.motion import hold

        with self.clock.timed("execution"):
            hold(self.robot, self.sim, duration_s)

    def _settle_and_weigh(self, tare_n: np.ndarray) -> np.ndarray:
        """Hold still for ``WEIGH_SETTLE_S``; return the load on the wrist's force sensor (N, world frame).

        The load is the median of every step's reading over the hold's second half, after the arm has
        stopped (no extra simulated time; over 4 apple seeds it moved a reading by 0.4 g median). A held
        fruit's weight pulls it straight down.
        """
        readings: list[np.ndarray] = []
        start_s = self.sim.sim_time_s + WEIGH_SETTLE_S / 2

        def sample(sim) -> None:
            if sim.sim_time_s >= start_s:
                readings.append(self.hand.external_force_n() - tare_n)

        self.sim.add_hook(sample)
        try:
            self._settle(WEIGH_SETTLE_S)
        finally:
            self.sim.remove_hook(sample)
        return np.median(np.asarray(readings), axis=0)

    def _fingers_touching(self) -> int:
        """Tactile: how many fingers feel a contact with anything outside the robot."""
        contacts = self.hand.contacts_any()
        return sum(1 for forces in contacts.values() if sum(forces.values()) > TOUCH_N)

    def _body_near(self, centre_m: np.ndarray) -> int | None:
        """The body at the point perception measured (ray picks, :meth:`Scene.fruit_body_at`: the robot
        knows where it reaches). A single ray from the robot's side once met a neighbour hanging in front
        (2 apple seeds, 1 fruit of 80: its pull-back then counted the held fruit as wood)."""
        body = self.scene.fruit_body_at(centre_m)
        if body is not None:
            return body
        fruit = self._truth_of(centre_m)
        return None if fruit is None else fruit.body_id

    def _fruit_touching_robot(self) -> tuple[int, ...]:
        """Fruit pressing on the robot now (a neighbour brushed aside, one resting in the hand): soft
        contacts the next motion may start from; they hang on stems and give way."""
        fruit_ids = set(self.scene.fruit_body_ids())
        touching = {pt[2] for pt in p.getContactPoints(bodyA=self.robot.body_id, physicsClientId=self.client)
                    if pt[8] < 0.0 and pt[2] in fruit_ids}
        return tuple(sorted(touching))

    @staticmethod
    def _target_allowance(fruit_body: int | None, centre_m: np.ndarray, radius_m: float) -> TargetAllowance | None:
        """The target fruit may be touched while the TCP is within 10 cm of its surface (the straight
        approach, the grasp, the way back to the pre-grasp pose), never elsewhere."""
        return None if fruit_body is None else TargetAllowance(fruit_body, centre_m, radius_m + 0.10)

    def _neighbours_of(self, centre_m: np.ndarray, within_m: float = NEIGHBOUR_RADIUS_M) -> tuple[int, ...]:
        """Hanging fruit whose centres lie within ``within_m`` of ``centre_m``: on the straight approach
        and pull-back the fingers may brush them aside (they swing on their stems, as a picker's hand
        pushes neighbours away); wood stays an obstacle. From the planning world's fruit model."""
        centre_m = np.asarray(centre_m, dtype=float)
        return tuple(f.body_id for f in self.scene.fruits if f.attached
                     and 1e-3 < float(np.linalg.norm(f.position_m() - centre_m)) < within_m)

    def _obstacles(self) -> tuple[int, ...]:
        """What the planner avoids: wood, ground, ground bins and the fruit still hanging (fruit already
        in the rack's bins ride with the robot, fruit on the ground are below every motion)."""
        return self.scene.obstacle_body_ids() + tuple(f.body_id for f in self.scene.fruits if f.attached)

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

    def _record_for(self, fruit, percept: Percept) -> FruitRecord:
        m = percept.measurement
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
        """Behind and to the right of the platform, looking at the hand (the recorder then follows it)."""
        target = self.robot.tcp_pose().position_m
        eye = target + np.array([-1.1, -1.2, 0.45])
        return tuple(eye.tolist()), tuple(target.tolist())

    # --- the whole episode ----------------------------------------------------------------------------

    def run(self, progress=None) -> EpisodeResult:
        if self.client is None:
            self.reset()
        while True:
            target = self.next_target()
            if target is None:
                break
            record = self.pick(target)
            if progress is not None:
                progress(record)
        self._finish_current()
        return self.result()  # which waits for the last fruit to land

    def result(self) -> EpisodeResult:
        self.land(wait=True)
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
