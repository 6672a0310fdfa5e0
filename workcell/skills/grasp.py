"""Grasp, detach and place, from the pre-grasp pose: preshape, the straight approach, close, the detaching
pull (twisting, checked, or after the clipper), weigh, carry over the bin, let go.

Each step decides on what the robot senses: the fingers' tactile readings, the wrist force sensor, the
joint encoders. The fruit the checks may allow and the clipper come through the world model
(:class:`workcell.skills.context.WorldModel`); the outcome is the referee's.
"""

from __future__ import annotations

import logging

import numpy as np

from planning.goal_set import lift_offsets_m
from planning.verify import recheck_path
from workcell.core.outcomes import Stage
from workcell.core.records import AttemptResult, Target
from workcell.robot.configurations import release_configuration
from workcell.robot.grasp_poses import TcpPose, drop_pose, grasp_pose
from workcell.skills.context import TOUCH_N, SkillContext
from workcell.skills.mover import (
    APPROACH_SPEED_SCALE,
    DETACH_SPEED_SCALE,
    TWIST_RAD,
    WEIGH_SETTLE_S,
    MoveResult,
    pull_moves,
)
from workcell.skills.reach import NEIGHBOUR_RADIUS_M, target_allowance
from workcell.skills.weighing import fused_diameter_m, is_free_load, weighed_kg

log = logging.getLogger(__name__)

RELEASE_S = 0.25
"""Time the fingers get to open over a bin."""
RELEASE_WAIT_S = 0.4
"""Then at most this long for the fruit to leave the open hand (it rolls off the thumb)."""
RELEASE_SWING_S = 1.0
"""At most this long for the hand to open wider when a fruit stays in it after a release."""
TWIST_CHECK_STEP_M = 0.004
"""The twisting pull is checked at states between which no point of the robot moves further than this
(``planning.recheck_path`` with the checker's lever arms; the wrist camera, 8.2 cm off the axis, is
such a point)."""
PLACE_RETREAT_M = 0.12
"""Where no plan to the bin starts from the end of the pull, the hand first goes this much farther out
along its approach (the way it came in is the way it knows)."""
PULL_CLEARANCE_M = 0.002
"""Where every detaching pull is blocked at the planning clearance, the pulls are tried keeping only this
much from the real wood and fruit (checked at 12 waypoints, not 6)."""


def grasp_and_place(ctx: SkillContext, target: Target, configuration: int) -> AttemptResult:
    """Preshape, approach, close, detach, weigh and place, with one configuration. The fruit's estimated
    mass, size and grade go into its record; ``target.released_at_s`` is set when the hand opened over
    the bin (``Stage.DONE``)."""
    m = target.percept.measurement
    centre = np.asarray(m.centre_world_m, dtype=float)
    radius = m.diameter_m / 2
    chosen = target.approach
    hand, sim, mover, world_model = ctx.hand, ctx.sim, ctx.mover, ctx.world_model
    fruit_body = world_model.target_body_at(centre)  # the body at the point the hand goes to (what the pads will feel)
    target.mark(Stage.REACH, sim.sim_time_s)
    hand.preshape(configuration, sim)  # the arm holds still meanwhile: the tare is at rest
    tare = hand.external_force_n()  # the hand at rest before it touches the fruit: the sensor's zero
    grasp = grasp_pose(configuration, centre, 2 * radius, chosen.grasp.quaternion_xyzw)
    allowance = target_allowance(fruit_body, centre, radius)
    checker = mover.checker(allowed=world_model.neighbours_of(centre, NEIGHBOUR_RADIUS_M), target=allowance)
    try:
        path, why = mover.straight(checker, mover.current_q(), grasp)
    finally:
        checker.close()
    if path is None:
        return AttemptResult(configuration, False, Stage.APPROACH, why)
    mover.execute(path, velocity_scale=APPROACH_SPEED_SCALE)

    state = hand.close(ctx.scenario.episode.grip_force_n, sim)
    touching = ctx.fingers_touching()
    if touching < 2:
        hand.open(sim)
        return AttemptResult(configuration, False, Stage.GRASP, f"only {touching} fingers touch (settled={state.settled})")

    target.mark(Stage.GRASP, sim.sim_time_s)
    # detach: pull back along the approach, twisting (apples) or clipped first (citrus)
    clip = world_model.needs_clip(fruit_body)
    path, why = pull_path(ctx, grasp, chosen.approach_world,
                          ((fruit_body,) if fruit_body is not None else ()) + world_model.neighbours_of(
                              centre, NEIGHBOUR_RADIUS_M),
                          twists_rad=() if clip else (TWIST_RAD, -TWIST_RAD, TWIST_RAD / 2, -TWIST_RAD / 2))
    if path is None:  # planned before the stem is cut: a blocked pull-back leaves the fruit on its stem
        hand.open(sim)
        return AttemptResult(configuration, False, Stage.DETACH, why)
    if clip:
        world_model.clip_stem(fruit_body)  # the clipper on the hand cuts the stem while the fingers hold
    mover.execute(path, velocity_scale=DETACH_SPEED_SCALE)
    load_n = settle_and_weigh(ctx, tare)
    if ctx.fingers_touching() < 2:
        hand.open(sim)
        return AttemptResult(configuration, False, Stage.DETACH, "the fruit slipped out of the hand")
    world_model.picked(fruit_body)  # in the hand: its place on the tree is free now
    if not is_free_load(load_n, m.weight_kg):  # a transient (the fruit settling, a brushed neighbour)
        load_n = settle_and_weigh(ctx, tare)
    mass_kg = weighed_kg(load_n)
    record = target.record
    record.estimated_mass_kg = mass_kg
    if not is_free_load(load_n, m.weight_kg):
        # Not a free fruit's weight while the fingers hold it (the hand leans on wood or a neighbour):
        # grade from vision alone and carry on (opening the hand here drops fruit that were free).
        log.info("%s: the wrist reads %s N, not a free fruit of ~%.0f g; grading from vision",
                 target.fruit_id, np.round(load_n, 2).tolist(), m.weight_kg * 1000)
        mass_kg = float("nan")
    prior = next(s for s in ctx.priors if s.name == m.species)
    diameter, record.size_source = fused_diameter_m(m.diameter_m, mass_kg, prior)
    record.vision_diameter_m = m.diameter_m
    grade = ctx.scenario.grade_of(diameter)
    record.estimated_diameter_m = diameter
    record.grade_assigned = grade
    target.mark(Stage.DETACH, sim.sim_time_s)
    fruit_in_tcp = grasp.rotation().T @ (centre - grasp.position_m)  # where the hand holds the fruit
    placed = place(ctx, grade, fruit_body, fruit_in_tcp, radius, out_world=-np.asarray(chosen.approach_world))
    target.mark(Stage.PLACE, sim.sim_time_s)
    if not placed.ok:
        let_go(ctx, fruit_body)  # it drops here; wedged in the hand, the next grasp closed on it
        return AttemptResult(configuration, False, Stage.PLACE, placed.reason)
    target.released_at_s = sim.sim_time_s
    return AttemptResult(configuration, True, Stage.DONE)


def pull_path(ctx: SkillContext, grasp: TcpPose, approach_world: np.ndarray, allowed: tuple[int, ...],
              twists_rad: tuple[float, ...] = ()):
    """Joint waypoints of the detaching pull from the grasp (``pull_moves``, the preferred first), the
    wrist turning by the first of ``twists_rad`` whose swept states are clear (else none), or None
    and why. Where every pull is blocked at the planning clearance, the pulls are tried again
    closer to the wood (``PULL_CLEARANCE_M``, finer steps): the closed fingers around a fruit hanging
    beside its spur often cannot keep the full clearance from it on the way out.

    The twist is checked too: the wrist camera on the palm rim, 8.2 cm off the axis, sweeps round
    with it and can knock a neighbour off its stem."""
    mover = ctx.mover
    why = ""
    clearance_m = mover.world.clearance_m if mover.world is not None else 0.0
    for slack_m, steps in ((0.0, 6), (max(0.0, clearance_m - PULL_CLEARANCE_M), 12)):
        checker = mover.checker(allowed=allowed, obstacle_slack_m=slack_m)
        try:
            for pull_world, pull_m in pull_moves(approach_world):
                back = TcpPose(grasp.position_m + pull_world * pull_m, grasp.quaternion_xyzw)
                path, reason = mover.straight(checker, mover.current_q(), back, steps=steps)
                if path is None:
                    why = why or reason
                    continue
                arms_m = checker.lever_arms_m() if twists_rad else None
                for twist_rad in twists_rad:
                    twisted = path.copy()
                    twisted[:, 6] += np.linspace(0.0, twist_rad, len(path))
                    with ctx.clock.timed("planning"), checker.session():
                        if recheck_path(twisted, checker.is_valid, arms_m, TWIST_CHECK_STEP_M).ok:
                            return twisted, ""
                return path, ""  # the pull itself is clear: no twist
        finally:
            checker.close()
    return None, why


def place(ctx: SkillContext, grade: str, fruit_body: int | None, fruit_in_tcp: np.ndarray,
          radius_m: float, out_world: np.ndarray | None = None) -> MoveResult:
    """Carry the held fruit over the bin of ``grade`` and let go (``RELEASE_S`` for the fingers to open).
    ``out_world``: the way out of the canopy (back along the approach), taken ``PLACE_RETREAT_M`` when no
    plan to the bin was found from where the pull ended."""
    mover = ctx.mover
    bin_ = ctx.bin_for_grade(grade)
    point = bin_.drop_point_m(0.12)
    shoulder = ctx.robot.link_pose("shoulder_link").position_m
    pose = drop_pose(point, point - shoulder)
    pose = TcpPose(point - pose.rotation() @ fruit_in_tcp, pose.quaternion_xyzw)  # the fruit over the bin
    allowed = ((fruit_body,) if fruit_body is not None else ()) + ctx.world_model.fruit_touching_robot()
    checker = mover.checker(allowed=allowed)
    checker.attach_sphere(radius_m, fruit_in_tcp)  # the held fruit must clear the wood as well
    try:
        # The rack rides the carriage, so the arm joints over a bin do not depend on the lift: keep the
        # lift where it is and reuse the bin's arm posture, re-solving only if it collides here.
        lift = float(mover.current_q()[0])
        q_goal = None
        cached = ctx.bin_q.get(grade)
        if cached is not None:
            q_goal = np.concatenate([[lift], cached])
            with checker.session():
                if not checker.is_valid(q_goal):
                    q_goal = None
        if q_goal is None:
            q_goal = mover.ik_at_lift(checker, pose, lift)
            if q_goal is None:
                return MoveResult(False, f"no collision-free posture over bin {grade} at lift {lift:.2f} m")
            ctx.bin_q[grade] = q_goal[1:].copy()
        move = mover.plan_to(checker, q_goal, guard=False)  # the held fruit loads the wrist
        goals = [q_goal]
        if not move.ok:
            # The posture over the bin does not depend on the lift: the same arm joints at other lift
            # heights are other goals for the way out of the canopy (opening the hand there drops it).
            with checker.session():
                for offset in lift_offsets_m(span_m=0.3, step_m=0.1)[1:]:
                    q = q_goal.copy()
                    q[0] = lift + offset
                    if checker.lower[0] <= q[0] <= checker.upper[0] and checker.is_valid(q):
                        goals.append(q)
        if move.timed_out and len(goals) > 1:
            move = mover.plan_to(checker, np.stack(goals), guard=False)
        if not move.ok and out_world is not None:
            # Still among the branches: straight on out the way the hand came in, then plan from there.
            pose_now = ctx.robot.tcp_pose()
            out = TcpPose(pose_now.position_m + PLACE_RETREAT_M * np.asarray(out_world) / np.linalg.norm(out_world),
                          pose_now.quaternion_xyzw)
            path, _ = mover.straight(checker, mover.current_q(), out)
            if path is not None:
                log.info("place: %s; out %.0f cm along the approach and planning again", move.reason,
                         100 * PLACE_RETREAT_M)
                mover.execute(path, velocity_scale=0.5)
                move = mover.plan_to(checker, np.stack(goals), guard=False)
    finally:
        checker.close()
    if not move.ok:
        return move
    if ctx.fingers_touching() < 2:
        return MoveResult(False, "the fruit was lost on the way to the bin")
    let_go(ctx, fruit_body, timeout_s=RELEASE_S)
    return MoveResult(True)


def let_go(ctx: SkillContext, fruit_body: int | None, timeout_s: float = 1.0) -> None:
    """Open the hand and wait (at most ``RELEASE_WAIT_S``) until no phalanx and no palm feels the fruit.

    Over a bin the arm moves on while the fruit falls (the episode's ``land``), but not while it still
    rolls off the thumb: an arm swinging away then flings it past the bin. A fruit still felt after
    the wait is wedged between the open distal phalanges (centripetal pinch, small apples): the hand
    opens wider, its proximal phalanges splayed out (``release_configuration``), which frees it.
    Left there, it went with the arm to the next fruit, where the hand closed on it again."""
    hand, sim = ctx.hand, ctx.sim
    hand.open(sim, timeout_s=timeout_s)

    def hand_empty() -> bool:  # tactile: no phalanx and no palm contact left
        return ctx.fingers_touching() == 0 and hand.palm_contact_n() < TOUCH_N

    if not sim.run_for(RELEASE_WAIT_S, until=hand_empty) and ctx.fingers_touching() > 0:
        hand.preshape(release_configuration(hand.configuration), sim, timeout_s=RELEASE_SWING_S)
        sim.run_for(RELEASE_WAIT_S, until=hand_empty)


def settle_and_weigh(ctx: SkillContext, tare_n: np.ndarray) -> np.ndarray:
    """Hold still for ``WEIGH_SETTLE_S``; return the load on the wrist's force sensor (N, world frame).

    The load is the median of every step's reading over the hold's second half, after the arm has
    stopped (no extra simulated time). A held fruit's weight pulls it straight down.
    """
    readings: list[np.ndarray] = []
    start_s = ctx.sim.sim_time_s + WEIGH_SETTLE_S / 2

    def sample(sim) -> None:
        if sim.sim_time_s >= start_s:
            readings.append(ctx.hand.external_force_n() - tare_n)

    ctx.sim.add_hook(sample)
    try:
        ctx.settle(WEIGH_SETTLE_S)
    finally:
        ctx.sim.remove_hook(sample)
    return np.median(np.asarray(readings), axis=0)
