"""IK goal sampling: several seeds, every answer verified by forward kinematics, limits and collisions.

A local IK solver (pybullet's damped least squares on the planning twin, or any other) converges from
one seed to one nearby solution, or fails, or lands in collision. :func:`solve_ik` runs it from the
caller's seeds (e.g. the current arm q) and from random seeds drawn from the caller's generator,
keeps only candidates whose FK pose matches the target within tolerance, which lie within the joint
limits and which the validity function accepts, and returns the one nearest the first seed (short,
predictable motions). No candidate: ``IKResult(ok=False, failure=PlanFailure.NO_IK)``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np

from planning.results import IKResult, PlanFailure

log = logging.getLogger(__name__)


class Kinematics(Protocol):
    """What IK needs from a robot: limits, FK of the TCP, and a local solver from a seed."""

    lower: np.ndarray
    upper: np.ndarray

    def tcp_pose(self, q: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """World TCP position (m) and quaternion (x, y, z, w)."""
        ...

    def local_ik(self, target_position_m: np.ndarray, target_quat_xyzw: np.ndarray,
                 seed_q: np.ndarray) -> np.ndarray:
        """A joint configuration near ``seed_q`` that (tries to) reach the target."""
        ...


def quaternion_angle_rad(a_xyzw: np.ndarray, b_xyzw: np.ndarray) -> float:
    """The rotation angle between two orientations (0..pi)."""
    a = np.asarray(a_xyzw, dtype=float)
    b = np.asarray(b_xyzw, dtype=float)
    dot = abs(float(np.dot(a / np.linalg.norm(a), b / np.linalg.norm(b))))
    return float(2.0 * np.arccos(min(1.0, dot)))


def solve_ik(
    kinematics: Kinematics,
    target_position_m: Sequence[float],
    target_quat_xyzw: Sequence[float],
    seeds: Sequence[Sequence[float]],
    rng: np.random.Generator,
    is_valid: Callable[[np.ndarray], bool],
    *,
    random_seeds: int = 12,
    position_tolerance_m: float = 1e-3,
    orientation_tolerance_rad: float = 1e-2,
    refinements: int = 3,
    stop_after: int = 3,
) -> IKResult:
    """A verified, collision-free q that puts the TCP at the target pose, or a typed ``NO_IK`` failure.

    Seeds are tried in order: the caller's, then ``random_seeds`` uniform draws within the limits.
    Each local solution is re-fed as a seed ``refinements`` times (pybullet's solver stops early).
    Stops once ``stop_after`` verified candidates exist (0: try every seed).
    """
    target_p = np.asarray(target_position_m, dtype=float)
    target_q = np.asarray(target_quat_xyzw, dtype=float)
    lower, upper = np.asarray(kinematics.lower, float), np.asarray(kinematics.upper, float)
    dof = lower.shape[0]
    if target_p.shape != (3,) or target_q.shape != (4,) or not (np.all(np.isfinite(target_p))
                                                                 and np.all(np.isfinite(target_q))):
        return IKResult(False, np.empty(0), PlanFailure.INVALID_INPUT, "target pose must be 3 + 4 finite values",
                        float("nan"), float("nan"), 0)
    if np.linalg.norm(target_q) < 1e-9:
        return IKResult(False, np.empty(0), PlanFailure.INVALID_INPUT, "target quaternion has zero norm",
                        float("nan"), float("nan"), 0)
    target_q = target_q / np.linalg.norm(target_q)

    all_seeds = [np.asarray(s, dtype=float) for s in seeds]
    all_seeds += [rng.uniform(lower, upper) for _ in range(random_seeds)]
    reference = all_seeds[0] if all_seeds else (lower + upper) / 2
    candidates: list[np.ndarray] = []
    best_err = (float("inf"), float("inf"))
    rejected = {"pose": 0, "limits": 0, "collision": 0}
    tried = 0
    for seed in all_seeds:
        if seed.shape != (dof,) or not np.all(np.isfinite(seed)):
            continue
        tried += 1
        q = np.clip(seed, lower, upper)
        for _ in range(1 + refinements):
            q = np.asarray(kinematics.local_ik(target_p, target_q, q), dtype=float)
            pos, quat = kinematics.tcp_pose(q)
            pos_err = float(np.linalg.norm(pos - target_p))
            ang_err = quaternion_angle_rad(quat, target_q)
            if pos_err <= position_tolerance_m and ang_err <= orientation_tolerance_rad:
                break
        if (pos_err, ang_err) < best_err:
            best_err = (pos_err, ang_err)
        if pos_err > position_tolerance_m or ang_err > orientation_tolerance_rad:
            rejected["pose"] += 1
            continue
        if np.any(q < lower - 1e-9) or np.any(q > upper + 1e-9):
            rejected["limits"] += 1
            continue
        if not is_valid(q):
            rejected["collision"] += 1
            continue
        candidates.append(q)
        if stop_after and len(candidates) >= stop_after:
            break
    if not candidates:
        reason = (f"no verified IK solution from {tried} seeds (rejected: {rejected['pose']} off-pose, "
                  f"{rejected['limits']} outside limits, {rejected['collision']} in collision; best error "
                  f"{best_err[0] * 1000:.1f} mm / {np.degrees(best_err[1]):.1f} deg)")
        log.debug(reason)
        return IKResult(False, np.empty(0), PlanFailure.NO_IK, reason, best_err[0], best_err[1], tried)
    best = min(candidates, key=lambda c: float(np.linalg.norm(c - reference)))
    pos, quat = kinematics.tcp_pose(best)
    return IKResult(True, best, None, "", float(np.linalg.norm(pos - target_p)),
                    quaternion_angle_rad(quat, target_q), tried, len(candidates))
