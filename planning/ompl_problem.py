"""One OMPL solve: the problem :func:`planning.ompl_planner.plan` hands over, and everything OMPL sees.

:func:`solve` builds the space (lever-arm-scaled when a motion step is set), the validity checker
(:class:`GuardedValidity` around the caller's function), the travel-bound motion validator
(:class:`TravelBound`), the planner and its termination condition (:class:`Budget`, a count of
iterations with a wall-clock safety net), and simplifies the path. Every OMPL object lives inside one
:func:`solve` call.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from planning.planners import PlannerInfo, ompl_seed
from planning.verify import ValidityFn, bisection_fractions

log = logging.getLogger(__name__)


@contextlib.contextmanager
def ompl_log_level(level_name: str) -> Iterator[None]:
    """Set OMPL's (process-wide, stderr) log level for the duration of a call, then restore it."""
    from ompl import util as ou

    previous = ou.getLogLevel()
    ou.setLogLevel(getattr(ou.LogLevel, level_name))
    try:
        yield
    finally:
        ou.setLogLevel(previous)



class GuardedValidity:
    """Wraps the caller's validity function: counts calls, turns an exception into 'invalid + stop'."""

    def __init__(self, is_valid: ValidityFn) -> None:
        self._is_valid = is_valid
        self.calls = 0
        self.error: BaseException | None = None

    def __call__(self, q: np.ndarray) -> bool:
        if self.error is not None:
            return False
        self.calls += 1
        try:
            return bool(self._is_valid(q))
        except Exception as exc:  # a fault in the checker is an outcome, never an exception out of plan()
            log.exception("validity function raised at q=%s", q)
            self.error = exc
            return False


@dataclass(frozen=True)
class Problem:
    start_v: np.ndarray
    goals_v: np.ndarray
    """(K, dof): the goal set, preferred goal first."""
    lower_v: np.ndarray
    upper_v: np.ndarray
    info: PlannerInfo
    time_limit_s: float
    resolution: float
    scale: np.ndarray | None
    """Lever arms: OMPL's coordinate j is ``scale[j] * q[j]`` (None: plain joint space)."""
    motion_step_m: float | None
    arms_at: Callable[[np.ndarray], np.ndarray] | None
    range_m: float | None
    simplify: bool | str
    seed: int
    max_iterations: int | None
    simplify_steps: int
    try_direct: bool


@dataclass(frozen=True)
class Solved:
    path_q: np.ndarray | None
    raw_length: float
    simplify_time_s: float
    status: str
    iterations: int = 0
    simplify_checks: int = 0


def path_length(path_q: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(path_q, axis=0), axis=1))) if len(path_q) > 1 else 0.0


class TravelBound:
    """The robot-point travel bound of a motion, in the lever-arm-scaled coordinates ``x = r_max * q``.

    Without ``arms_at``: ``sum_j |dx_j|`` (the L1 norm). With it, also the state-dependent bound
    ``sum_j |dq_j| (r_j(a) + sum_{k>j} r_k^max |dq_k|)`` (see :func:`planning.ompl_planner.plan`), and the
    smaller one is used.
    ``r(a)`` is cached per start state (tree states start many motions).
    """

    CACHE_LIMIT = 20000

    def __init__(self, scale: np.ndarray, arms_at: Callable[[np.ndarray], np.ndarray] | None, step: float) -> None:
        self.scale = scale
        self.arms_at = arms_at
        self.step = step
        self._cache: dict[bytes, np.ndarray] = {}

    def __call__(self, a: np.ndarray, d: np.ndarray) -> float:
        coarse = float(np.sum(np.abs(d)))
        if self.arms_at is None or coarse <= 4 * self.step:
            return coarse  # a state-dependent bound cannot save a check here
        key = a.tobytes()
        arms = self._cache.get(key)
        if arms is None:
            if len(self._cache) >= self.CACHE_LIMIT:
                self._cache.clear()
            arms = np.asarray(self.arms_at(a / self.scale), dtype=float)
            self._cache[key] = arms
        dq = np.abs(d) / self.scale
        later = np.cumsum((self.scale * dq)[::-1])[::-1]  # sum_{k>=j} r_k^max |dq_k|
        after = np.append(later[1:], 0.0)  # sum_{k>j}
        return min(coarse, float(np.sum(dq * (arms + after))))


def lever_arm_motion_validator(ob, si, dof: int, step: float, scale: np.ndarray, valid_q: ValidityFn,
                                bound: TravelBound):
    """An OMPL motion validator: checks so no robot point moves more than ``step`` between checked states.

    ``bound`` gives the travel bound of the whole motion; it is split evenly (the bound's integrand grows
    along the motion, so the last part has the largest share and ``ceil(bound / step)`` parts suffice).
    ``s1`` is valid by OMPL's contract; ``s2`` is checked first, then the interior in bisection order.
    The interior states are made in one numpy pass (``a + f d`` per fraction, then back to joint units):
    the same numbers as one at a time, a few microseconds less per state.
    """

    class LeverArmMotionValidator(ob.MotionValidator):
        def checkMotion(self, s1, s2, *last_valid):  # noqa: N802 (OMPL's name)
            if last_valid:
                raise NotImplementedError("checkMotion with lastValid is not provided")
            a = np.array([s1[j] for j in range(dof)])
            b = np.array([s2[j] for j in range(dof)])
            if not valid_q(b / scale):
                return False
            d = b - a
            n = math.ceil(bound(a, d) / step)
            if n > 1:
                for q in (a + np.outer(bisection_fractions(n), d)) / scale:
                    if not valid_q(q):
                        return False
            return True

    return LeverArmMotionValidator(si)


def solve(problem: Problem, guard: GuardedValidity) -> Solved:
    """Build the OMPL problem, solve, simplify. Every OMPL object is local to this call."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    pr = problem
    dof = pr.start_v.shape[0]
    scale = np.ones(dof) if pr.scale is None else pr.scale
    with ompl_log_level("LOG_NONE"):  # reseeding after first use makes OMPL log an error; we mean it
        ou.RNG.setSeed(ompl_seed(pr.seed))

    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for j in range(dof):
        bounds.setLow(j, float(pr.lower_v[j] * scale[j]))
        bounds.setHigh(j, float(pr.upper_v[j] * scale[j]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)

    def valid_x(x: np.ndarray) -> bool:
        return guard(x / scale)

    si.setStateValidityChecker(lambda state: valid_x(np.array([state[j] for j in range(dof)])))
    if pr.motion_step_m is not None:
        si.setStateValidityCheckingResolution(min(1.0, pr.motion_step_m / space.getMaximumExtent()))
        bound = TravelBound(scale, pr.arms_at, pr.motion_step_m)
        si.setMotionValidator(lever_arm_motion_validator(ob, si, dof, pr.motion_step_m, scale, guard, bound))
    else:
        si.setStateValidityCheckingResolution(min(1.0, pr.resolution / space.getMaximumExtent()))
    si.setup()

    start = si.allocState()
    for j in range(dof):
        start[j] = float(pr.start_v[j] * scale[j])
    goal_states = []
    for goal_v in pr.goals_v:
        goal = si.allocState()
        for j in range(dof):
            goal[j] = float(goal_v[j] * scale[j])
        goal_states.append(goal)

    if pr.try_direct:
        for goal_v, goal in zip(pr.goals_v, goal_states, strict=True):
            if si.checkMotion(start, goal):
                path = np.stack([pr.start_v, goal_v])
                return Solved(path, path_length(path), 0.0, "Direct motion valid")

    ss = og.SimpleSetup(si)
    if len(goal_states) == 1:
        ss.setStartAndGoalStates(start, goal_states[0])
    else:
        goals = ob.GoalStates(si)
        for goal in goal_states:
            goals.addState(goal)
        ss.setStartState(start)
        ss.setGoal(goals)
    planner = getattr(og, pr.info.ompl_class)(si)
    if pr.range_m is not None and hasattr(planner, "setRange"):
        planner.setRange(float(pr.range_m))
    ss.setPlanner(planner)

    if pr.info.threaded:
        # PRM checks for a solution in a second OMPL thread; a Python termination callback would
        # need the GIL there while solve() holds it (deadlock), so PRM gets OMPL's own timer.
        ptc = ob.timedPlannerTerminationCondition(pr.time_limit_s)
    else:
        ptc = Budget(pr.time_limit_s, pr.max_iterations, guard)
    status = ss.solve(ob.PlannerTerminationCondition(ptc) if isinstance(ptc, Budget) else ptc)
    iterations = ptc.calls if isinstance(ptc, Budget) else 0
    status_text = status.asString()
    if guard.error is not None or not ss.haveExactSolutionPath():
        return Solved(None, float("nan"), 0.0, status_text, iterations)

    path = og.PathGeometric(ss.getSolutionPath())
    simplify_time_s = 0.0
    simplify_checks = guard.calls
    if pr.simplify:
        ts = time.perf_counter()
        simplifier = og.PathSimplifier(si)
        steps = pr.simplify_steps
        empty = max(2, steps // 3)  # attempts in a row without a shortcut before giving up
        if pr.simplify == "full":
            simplifier.simplify(path, ob.PlannerTerminationCondition(Budget(pr.time_limit_s, steps, guard)))
        elif pr.simplify == "rope":
            simplifier.reduceVertices(path, steps, empty)
            simplifier.ropeShortcutPath(path)
        else:  # fast: vertex reduction only (most of the gain for a bounded count of checks)
            simplifier.reduceVertices(path, steps, empty)
        simplify_time_s = time.perf_counter() - ts
    simplify_checks = guard.calls - simplify_checks
    states = path.getStates()
    path_q = np.array([[s[j] for j in range(dof)] for s in states], dtype=float) / scale
    raw = og.PathGeometric(ss.getSolutionPath()).getStates()
    raw_q = np.array([[s[j] for j in range(dof)] for s in raw], dtype=float) / scale
    return Solved(path_q, path_length(raw_q), simplify_time_s, status_text, iterations, simplify_checks)


class Budget:
    """A termination condition on a count of evaluations and, as a safety net, on wall time.

    OMPL evaluates the condition once per planner iteration, so ``max_iterations`` is a budget that does
    not depend on machine load. It also stops as soon as the validity function has failed.
    """

    def __init__(self, time_limit_s: float, max_iterations: int | None, guard: GuardedValidity) -> None:
        self.deadline = time.perf_counter() + time_limit_s
        self.max_iterations = max_iterations
        self.guard = guard
        self.calls = 0

    def __call__(self) -> bool:
        self.calls += 1
        if self.guard.error is not None:
            return True
        if self.max_iterations is not None and self.calls > self.max_iterations:
            return True
        return time.perf_counter() >= self.deadline
