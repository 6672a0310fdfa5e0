"""Goal sets for reach queries: several verified joint configurations of one TCP pose.

A TCP pose fixes six degrees of freedom; the lift makes the arm redundant, so one pose has a family of
IK solutions, one per lift height (and arm branch). A goal the planner cannot connect to (the open
fingers straddling a fruit near the top of the lift's travel, say) often has a neighbour a few
centimetres of lift away that it can. :func:`build_goal_set` collects a few of them, deterministically:
the caller's goal first, then one solution per lift offset, the smallest offsets first, each inside the
joint limits and accepted by the validity function, until ``max_goals``. ``plan(start, goals_q, ...)``
then plans to whichever it reaches (OMPL's ``GoalStates``).

The hand's roll about the approach axis is *not* varied here: a roll moves the fingers, so a rolled
pre-grasp is another task (another TCP pose), not another solution of the same one. The episode tries
rolled approaches as candidates of their own (``workcell.skills.mover.APPROACH_ROLLS_RAD``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

DEFAULT_SPAN_M = 0.15
DEFAULT_STEP_M = 0.05
DEFAULT_MAX_GOALS = 4
"""Goals in a set: each costs IK and a validity check to build, and RRTConnect roots one goal tree per goal."""
LIFT_TOLERANCE_M = 1e-6
"""A lift this close to a goal's in the set already has its goal (one goal per lift height)."""


@dataclass(frozen=True)
class GoalSet:
    """The goals (``K x dof``, the given goal first) and what building them cost."""

    goals_q: np.ndarray
    lifts_m: tuple[float, ...]
    """The lift height of each goal (joint 0)."""
    checks: int
    """Validity checks spent (the given goal's included)."""
    candidates: int
    """IK solutions looked at (in limits or not)."""


def lift_offsets_m(span_m: float = DEFAULT_SPAN_M, step_m: float = DEFAULT_STEP_M) -> tuple[float, ...]:
    """``0, -step, +step, -2 step, ...`` out to ``span_m``: the smallest lift changes first (down before up)."""
    if not (math.isfinite(span_m) and math.isfinite(step_m) and span_m >= 0 and step_m > 0):
        raise ValueError(f"lift offsets need span >= 0 and step > 0, got {span_m!r}, {step_m!r}")
    out = [0.0]
    for k in range(1, int(math.floor(span_m / step_m + 1e-9)) + 1):
        out += [-k * step_m, k * step_m]
    return tuple(out)


def build_goal_set(
    goal_q: Sequence[float],
    solutions_at_lift: Callable[[float], Iterable[np.ndarray]],
    is_valid: Callable[[np.ndarray], bool],
    lower: Sequence[float],
    upper: Sequence[float],
    *,
    offsets_m: Sequence[float] = lift_offsets_m(),
    max_goals: int = DEFAULT_MAX_GOALS,
    accept: Callable[[np.ndarray], bool] | None = None,
) -> GoalSet:
    """The goal set of one TCP pose around its verified goal ``goal_q`` (whose joint 0 is the lift).

    ``solutions_at_lift(lift_m)`` yields exact IK solutions of the pose with the lift at ``lift_m``, the
    preferred first (e.g. closed-form, nearest the working posture); per lift offset (one goal per lift
height, so a lift that already has a goal is skipped) the first one inside
    the limits, accepted by ``accept`` (e.g. "on the working branch") and by ``is_valid`` joins the set.
    ``goal_q`` itself is checked too (so the set holds only valid goals) and comes first when valid.
    Deterministic: no random numbers, a fixed order.
    """
    if max_goals < 1:
        raise ValueError(f"max_goals must be at least 1, got {max_goals!r}")
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    first = np.asarray(goal_q, dtype=float)
    goals: list[np.ndarray] = []
    checks = 0
    candidates = 0

    checks += 1
    if is_valid(first):
        goals.append(first)
    for offset in offsets_m:
        if len(goals) >= max_goals:
            break
        lift = float(first[0] + offset)
        if not lo[0] <= lift <= hi[0] or any(abs(lift - g[0]) <= LIFT_TOLERANCE_M for g in goals):
            continue
        for q in solutions_at_lift(lift):
            candidates += 1
            q = np.asarray(q, dtype=float)
            if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
                continue
            if accept is not None and not accept(q):
                continue
            checks += 1
            if is_valid(q):
                goals.append(q)
                break
    goals_q = np.array(goals, dtype=float).reshape(len(goals), first.shape[0])
    return GoalSet(goals_q, tuple(float(g[0]) for g in goals_q), checks, candidates)
