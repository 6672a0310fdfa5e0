"""Typed outcomes of planning: why a plan failed, what a plan or an IK solve returned.

A planning call never raises for an unreachable or colliding goal: it returns one of these records
with ``ok=False``, a :class:`PlanFailure` and a human-readable ``reason``. The episode engineer turns
them into pick outcomes (e.g. ``unreachable``).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class PlanFailure(enum.Enum):
    """Why a planning request produced no usable path."""

    INVALID_INPUT = "invalid_input"
    """Wrong shape, NaN, bounds inverted, unknown planner name: the request itself is malformed."""
    START_OUT_OF_BOUNDS = "start_out_of_bounds"
    GOAL_OUT_OF_BOUNDS = "goal_out_of_bounds"
    START_IN_COLLISION = "start_in_collision"
    GOAL_IN_COLLISION = "goal_in_collision"
    NO_IK = "no_ik"
    """No verified, collision-free joint configuration reaches the desired TCP pose."""
    TIMEOUT = "timeout"
    """The planner used its whole time (or iteration) budget without an exact solution."""
    PATH_INVALID = "path_invalid"
    """A returned path failed the independent fine-resolution re-check."""
    CARTESIAN_BLOCKED = "cartesian_blocked"
    """A straight-line TCP motion runs into a collision or a joint limit before its end."""
    CHECKER_ERROR = "checker_error"
    """The injected validity function raised; the exception text is in ``reason``."""


@dataclass(frozen=True)
class PlanResult:
    """A joint-space path (``N x dof``; start first, goal last) or a typed failure.

    ``planning_time_s`` is the wall time of the whole call (validation, solve, simplification and
    re-check); ``simplify_time_s`` is the simplification share of it. ``path_length`` is OMPL's
    joint-space length (Euclidean over q; radians and, for the lift, metres).
    """

    ok: bool
    path_q: np.ndarray
    failure: PlanFailure | None
    reason: str
    planning_time_s: float
    planner: str
    path_length: float
    simplify_time_s: float = 0.0
    raw_path_length: float = float("nan")
    validity_checks: int = 0
    status: str = ""
    """OMPL's planner status string (e.g. 'Exact solution', 'Timeout'), or '' when OMPL was not run."""
    simplify_checks: int = 0
    """The share of ``validity_checks`` spent simplifying."""
    recheck_checks: int = 0
    """The share of ``validity_checks`` spent re-checking the finished path at the fine TCP step."""
    iterations: int = 0
    """Planner iterations used (the deterministic budget counts these; 0 when OMPL's solver was not run)."""
    goal_index: int = 0
    """The row of the goal set (``plan``'s ``goal_q``) the path ends on; 0 for a single goal."""
    goals: int = 1
    """How many goals of the set were in bounds and collision-free (the ones OMPL planned to)."""

    @property
    def goal_q(self) -> np.ndarray:
        """The goal the path reached (its last state); empty for a failure."""
        return self.path_q[-1] if self.ok and len(self.path_q) else np.empty(0)

    @staticmethod
    def failed(failure: PlanFailure, reason: str, planner: str, dof: int, planning_time_s: float = 0.0,
               validity_checks: int = 0, status: str = "", iterations: int = 0) -> PlanResult:
        return PlanResult(
            ok=False, path_q=np.empty((0, max(dof, 0))), failure=failure, reason=reason,
            planning_time_s=planning_time_s, planner=planner, path_length=float("nan"),
            validity_checks=validity_checks, status=status, iterations=iterations,
        )


@dataclass(frozen=True)
class IKResult:
    """A verified joint configuration for a TCP pose, or a typed failure (``PlanFailure.NO_IK``).

    Errors are those of the returned ``q`` (or of the best rejected candidate when ``ok`` is False).
    """

    ok: bool
    q: np.ndarray
    failure: PlanFailure | None
    reason: str
    position_error_m: float
    orientation_error_rad: float
    seeds_tried: int
    candidates: int = 0
    """Converged, in-limit, collision-free solutions found; the one closest to the reference is returned."""


@dataclass(frozen=True)
class Trajectory:
    """A time-parameterized joint trajectory sampled every ``dt``: ``q`` and ``qd`` are ``N x dof``."""

    times_s: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1]) if len(self.times_s) else 0.0
