"""Executing joint trajectories on the simulated arm: the arm's joint servos track ``q(t)``, ``qd(t)``.

The trajectory comes from :func:`planning.timing.time_parameterize`, sampled at the physics time step.
Every step sets the seven arm servos (position + velocity feed-forward, the published torque limits)
and steps the simulation, so the hand, the stems and the video all see the motion. The TCP error
against the kinematic TCP of the commanded ``q`` is measured along the way.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pybullet as p

from planning.results import Trajectory
from workcell.core.sim import Simulation
from workcell.robot.arm import Robot

log = logging.getLogger(__name__)

POSITION_GAIN = 0.4
VELOCITY_GAIN = 1.0
SETTLE_TOLERANCE_RAD = 0.005
LAG_WINDOW_STEPS = 12
"""The path error is measured against the commanded TCP path within this many steps (50 ms) of the
current command: a servo lags (or, with velocity feed-forward, leads) its command by a few steps, and
that is along the path, not off it."""


@dataclass(frozen=True)
class TrackResult:
    """How an executed trajectory went."""

    completed: bool
    """False when ``abort_if`` stopped it early."""
    duration_s: float
    """Simulated time spent, settling included."""
    max_tcp_error_m: float
    """Largest distance between the TCP and the commanded TCP path (sampled every 10 steps): how far the
    hand leaves the path that was checked, across it. Lagging along the path does not count here."""
    final_joint_error_rad: float
    max_tcp_lag_m: float = 0.0
    """Largest distance between the TCP and where the commanded q of the same instant puts it (the
    along-path lag included: about one physics step of travel at full speed)."""


def command(robot: Robot, q: np.ndarray, qd: np.ndarray) -> None:
    p.setJointMotorControlArray(
        robot.body_id, robot.arm_joint_indices, p.POSITION_CONTROL,
        targetPositions=q.tolist(), targetVelocities=qd.tolist(), forces=robot.arm_effort_limit.tolist(),
        positionGains=[POSITION_GAIN] * len(q), velocityGains=[VELOCITY_GAIN] * len(q),
        physicsClientId=robot.client,
    )


def flange_from_tcp(robot: Robot) -> np.ndarray:
    """The fixed transform from the flange to the TCP, read off the loaded body."""
    return np.linalg.inv(robot.world_from_link(robot.spec.flange_link)) @ robot.world_from_link(robot.spec.tcp_link)


def _tcp_of(robot: Robot, q: np.ndarray, tcp_in_flange: np.ndarray) -> np.ndarray:
    """Where the commanded ``q`` puts the TCP, from the published DH model (no teleport)."""
    return (robot.world_from_base() @ robot.dh_fk(q) @ tcp_in_flange)[:3, 3]


def follow(robot: Robot, sim: Simulation, trajectory: Trajectory, *, settle_s: float = 0.3,
           abort_if: Callable[[], bool] | None = None, measure_every: int = 10) -> TrackResult:
    """Drive the arm along ``trajectory`` (sampled at ``sim.time_step_s``) and let it settle at the end."""
    t0 = sim.sim_time_s
    times, qs, qds = trajectory.times_s, trajectory.q, trajectory.qd
    dt = sim.time_step_s
    n = max(1, int(np.ceil(trajectory.duration_s / dt)))
    max_err = max_lag = 0.0
    tcp_in_flange = flange_from_tcp(robot)
    tcp_at: dict[int, np.ndarray] = {}  # commanded TCP per sample: consecutive windows overlap

    def commanded_tcp(j: int) -> np.ndarray:
        if j not in tcp_at:
            tcp_at[j] = _tcp_of(robot, qs[j], tcp_in_flange)
        return tcp_at[j]

    for k in range(1, n + 1):
        t = min(k * dt, trajectory.duration_s)
        i = int(np.searchsorted(times, t, side="left"))
        i = min(i, len(times) - 1)
        command(robot, qs[i], qds[i])
        sim.step()
        if k % measure_every == 0:
            tcp = robot.tcp_pose().position_m
            lo, hi = max(0, i - LAG_WINDOW_STEPS), min(len(qs), i + LAG_WINDOW_STEPS + 1)
            window = [commanded_tcp(j) for j in range(lo, hi)]
            max_lag = max(max_lag, float(np.linalg.norm(tcp - window[i - lo])))
            max_err = max(max_err, _distance_to_polyline(tcp, window))
        if abort_if is not None and abort_if():
            return TrackResult(False, sim.sim_time_s - t0, max_err, _joint_error(robot, qs[i]), max_lag)
    goal = qs[-1]
    zero = np.zeros_like(goal)
    for _ in range(max(1, int(settle_s / dt))):
        command(robot, goal, zero)
        sim.step()
        if _joint_error(robot, goal) < SETTLE_TOLERANCE_RAD and np.max(np.abs(robot.arm_qd())) < 0.02:
            break
    final = float(np.linalg.norm(robot.tcp_pose().position_m - _tcp_of(robot, goal, tcp_in_flange)))
    return TrackResult(True, sim.sim_time_s - t0, max(max_err, final), _joint_error(robot, goal), max(max_lag, final))


def _distance_to_polyline(point: np.ndarray, vertices: list[np.ndarray]) -> float:
    """Distance from ``point`` to the polyline through ``vertices`` (one vertex: to that point)."""
    best = float(np.linalg.norm(point - vertices[-1]))
    for a, b in zip(vertices[:-1], vertices[1:], strict=True):
        ab = b - a
        denom = float(ab @ ab)
        t = 0.0 if denom < 1e-18 else min(1.0, max(0.0, float((point - a) @ ab) / denom))
        best = min(best, float(np.linalg.norm(point - (a + t * ab))))
    return best


def hold(robot: Robot, sim: Simulation, duration_s: float) -> None:
    """Keep the arm where it is commanded to be for ``duration_s``."""
    q = robot.arm_q()
    command(robot, q, np.zeros_like(q))
    sim.run_for(duration_s)


def _joint_error(robot: Robot, q: np.ndarray) -> float:
    return float(np.max(np.abs(robot.arm_q() - q)))
