"""Joint-space motion planning with OMPL around an injected validity function.

OMPL sees a box-bounded ``RealVectorStateSpace`` (one dimension per joint, the URDF's limits) and a
Python ``is_valid(q) -> bool``; it never sees a simulator (the pybullet-planning seam). Every OMPL
object lives inside one :func:`plan` call (built by :mod:`planning.ompl_problem`), so nothing leaks at
interpreter exit. The planners by name are in :mod:`planning.planners`.

Determinism. OMPL's random numbers come from a process-wide seed generator: :func:`plan` reseeds it
from the caller's ``seed`` before it creates any OMPL object, so the space's samplers, the planner
and the simplifier draw the same numbers every time. By default every stage stops on a *count*, not
on the clock: the planner after ``max_iterations`` iterations (OMPL evaluates the termination
condition once per iteration), the simplifier after ``simplify_steps`` shortcut attempts, so the same
seed gives the same path bit for bit on a quiet or a loaded machine, in any process. The wall clock
(``WALL_CLOCK_SAFETY_FACTOR * time_limit_s``) is only a last-resort stop far above normal. With
``max_iterations=None`` the planner stops on ``time_limit_s`` instead (load-dependent). PRM is never
reproducible: OMPL's PRM looks for a solution in a second thread while the roadmap grows, and a
Python termination condition cannot run there (it would need the GIL ``solve()`` holds), so PRM always
stops on OMPL's own timer.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence

import numpy as np

from planning.ompl_problem import GuardedValidity, Problem, ompl_log_level, path_length, solve
from planning.planners import PLANNERS, canonical_planner_name
from planning.results import PlanFailure, PlanResult
from planning.verify import ValidityFn, recheck_path, recheck_path_tcp

log = logging.getLogger(__name__)

BOUNDS_TOLERANCE = 1e-9
"""Start/goal this far outside the limits are clipped (float noise from FK/IK); further is an error."""

SIMPLIFY_MODES = (True, False, "fast", "rope", "full")


def _as_goal_set(value: object, dof: int) -> np.ndarray:
    """``goal_q`` as a (K, dof) array: one goal (a vector) or a goal set (K rows), K >= 1."""
    arr = np.array(value, dtype=float)  # a copy: bounds clipping below must not touch the caller's array
    if arr.ndim == 1:
        return _as_vector(arr, dof, "goal_q")[None, :]
    if arr.ndim != 2 or arr.shape[1] != dof or arr.shape[0] == 0:
        raise ValueError(f"goal_q must be {dof} values or a (K, {dof}) goal set, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("goal_q contains NaN or infinity")
    return arr


def _as_vector(value: object, dof: int | None, what: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1 or (dof is not None and arr.shape[0] != dof) or arr.shape[0] == 0:
        want = f"{dof} values" if dof is not None else "a non-empty 1-D vector"
        raise ValueError(f"{what} must be {want}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} contains NaN or infinity")
    return arr


def _check_bounds(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Clip float noise; return the joints truly outside their limits."""
    outside = [int(j) for j in np.flatnonzero((q < lower - BOUNDS_TOLERANCE) | (q > upper + BOUNDS_TOLERANCE))]
    return np.clip(q, lower, upper), outside


DEFAULT_RANGE_M = 0.15
"""RRT-family extension length in the lever-arm metric (m of robot-point travel) when ``motion_step_m`` is set."""

DEFAULT_MAX_ITERATIONS = 1000
"""The planner's deterministic budget (iterations). Sized on the shipped reach queries: RRTConnect solves
them in a median of ~30 iterations and at most a few hundred; a hopeless query then costs ~1,000 x ~12
checks (a few seconds), well inside the wall-clock safety net."""

WALL_CLOCK_SAFETY_FACTOR = 10.0
"""With an iteration budget, the wall clock stops a call only after this many times ``time_limit_s``."""

DEFAULT_SIMPLIFY_STEPS = 4
"""Shortcut attempts of the simplifier (vertex reduction): most of the length gain for a bounded count of
checks. Each attempt checks one shortcut motion (stopping at its first invalid state); a successful one
checks the whole shortcut (docs/planning.md weighs 4 attempts against 12)."""

REPAIRS = 2
"""Re-plans with half the motion step when a finished path fails the fine re-check (rare with a margin)."""


def plan(
    start_q: Sequence[float],
    goal_q: Sequence[float] | np.ndarray,
    is_valid: ValidityFn,
    lower: Sequence[float],
    upper: Sequence[float],
    *,
    planner: str = "RRTConnect",
    time_limit_s: float = 1.0,
    resolution: float = 0.01,
    simplify: bool | str = True,
    seed: int = 0,
    max_iterations: int | None = DEFAULT_MAX_ITERATIONS,
    simplify_steps: int = DEFAULT_SIMPLIFY_STEPS,
    try_direct: bool = True,
    lever_arms_m: Sequence[float] | None = None,
    lever_arms_at_m: Callable[[np.ndarray], np.ndarray] | None = None,
    verify_tcp_step_m: float = 0.005,
    motion_step_m: float | None = None,
    range_m: float | None = None,
    window_rad: float | None = None,
    verify_is_valid: ValidityFn | None = None,
    tcp_position_m: Callable[[np.ndarray], np.ndarray] | None = None,
) -> PlanResult:
    """Plan a collision-free joint-space path from ``start_q`` to ``goal_q``, one goal or any of a goal set.

    ``goal_q`` is one configuration (``dof`` values) or a goal set, a ``(K, dof)`` array: e.g. several
    verified IK solutions of one TCP pose (the lift makes the arm redundant). Goals outside the limits or
    in collision are dropped (all of them: ``GOAL_OUT_OF_BOUNDS`` / ``GOAL_IN_COLLISION``); OMPL gets the
    rest as one ``GoalStates`` goal, which RRTConnect grows its goal tree from in the given order (so put
    the preferred goal first); with ``try_direct`` the direct motion to each goal is tried in that order.
    The path ends exactly on the goal it reached: ``result.goal_index`` is its row in ``goal_q``. PRM (a
    threaded planner) plans to the first valid goal only: its second thread would add the others to the
    roadmap by calling the Python validity function while ``solve()`` holds the GIL (a deadlock).

    Motion checking, two ways:

    - ``resolution`` (the default way) is OMPL's longest valid segment in joint space (the units of q):
      motions are checked at states no further apart than this.
    - ``motion_step_m`` with ``lever_arms_m``: OMPL plans in the lever-arm metric (coordinate j scaled
      by ``lever_arms_m[j]``, so distances are metres of robot-point travel and the 2.6 m lift does not
      dominate), and a motion is checked at states between which no robot point moves more than
      ``motion_step_m`` (bound: ``sum_j lever_arm_j * |dq_j|``), in bisection order. With a checker that
      keeps a clearance ``m`` this is conservative for ``motion_step_m <= 2 m``. ``range_m`` is then the
      RRT extension length in that metric (default :data:`DEFAULT_RANGE_M`).
    - ``lever_arms_at_m(q)`` (optional, e.g. :meth:`CollisionChecker.lever_arms_at`): the lever arms *at*
      ``q`` (distance of the farthest moving point from each joint axis). A motion from ``a`` then gets
      the tighter of the two provable travel bounds ``sum_j r_j^max |dq_j|`` and ``sum_j |dq_j| (r_j(a) +
      sum_{k>j} r_k^max |dq_k|)`` (a point's distance from axis j grows at most as fast as the joints
      after j move it), so fewer states are checked for the same guarantee.

    ``window_rad`` narrows, for planning only, each joint whose limits span more than a full turn to
    ``[min(start, goal) - window_rad, max(start, goal) + window_rad]`` (the +-2 pi wrists): a reach never
    needs the wrist to wind an extra turn, and the sampler then wastes no time there.

    Budgets (see the module docstring on determinism): ``max_iterations`` stops the planner after that many
    iterations (default :data:`DEFAULT_MAX_ITERATIONS`; anytime planners use all of them), and the wall clock
    only at ``WALL_CLOCK_SAFETY_FACTOR * time_limit_s``. ``max_iterations=None``: the planner stops at
    ``time_limit_s`` (not reproducible under load). ``simplify`` is ``True``/``"fast"`` (vertex reduction,
    ``simplify_steps`` shortcut attempts), ``"rope"`` (plus rope shortcutting), ``"full"`` (OMPL's whole
    ``PathSimplifier.simplify``, its loop bounded by ``simplify_steps`` rounds) or ``False``. With
    ``try_direct`` the straight joint-space motion is checked first and returned when free.

    Re-check: when ``tcp_position_m`` (FK of the TCP) is given, every returned path is re-checked by bisection
    until consecutive checked states put the TCP at most ``verify_tcp_step_m`` apart; else, when
    ``lever_arms_m`` is given, at the lever-arm bound of that step. The re-check uses ``verify_is_valid``
    (e.g. the checker without its margin; default ``is_valid``). A path that fails it is re-planned with half
    the motion step (at most :data:`REPAIRS` times, each with the same budgets) before ``PATH_INVALID``.

    Never raises for a bad request or an infeasible problem: returns ``PlanResult(ok=False, ...)``.
    """
    t0 = time.perf_counter()
    name = canonical_planner_name(planner) if isinstance(planner, str) else None
    label = name or str(planner)
    try:
        lower_v = _as_vector(lower, None, "lower")
        dof = lower_v.shape[0]
        upper_v = _as_vector(upper, dof, "upper")
        start_v = _as_vector(start_q, dof, "start_q")
        goals_v = _as_goal_set(goal_q, dof)
        if np.any(upper_v <= lower_v):
            raise ValueError("every upper limit must exceed its lower limit")
        if name is None:
            raise ValueError(f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
        for value, what in ((time_limit_s, "time_limit_s"), (resolution, "resolution"),
                            (verify_tcp_step_m, "verify_tcp_step_m"), (motion_step_m, "motion_step_m"),
                            (range_m, "range_m"), (window_rad, "window_rad")):
            if value is None and what in ("motion_step_m", "range_m", "window_rad"):
                continue
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{what} must be a positive finite number, got {value!r}")
        if simplify not in SIMPLIFY_MODES:
            raise ValueError(f"simplify must be one of {SIMPLIFY_MODES}, got {simplify!r}")
        if max_iterations is not None and (not isinstance(max_iterations, int) or max_iterations < 1):
            raise ValueError(f"max_iterations must be a positive integer, got {max_iterations!r}")
        if not isinstance(simplify_steps, int) or simplify_steps < 1:
            raise ValueError(f"simplify_steps must be a positive integer, got {simplify_steps!r}")
        arms = None if lever_arms_m is None else _as_vector(lever_arms_m, dof, "lever_arms_m")
        if arms is not None and np.any(arms <= 0):
            raise ValueError("every lever arm must be positive")
        if motion_step_m is not None and arms is None:
            raise ValueError("motion_step_m needs lever_arms_m")
    except (TypeError, ValueError) as exc:
        dof_guess = int(np.size(start_q)) if np.ndim(start_q) == 1 else 0
        return PlanResult.failed(PlanFailure.INVALID_INPUT, str(exc), label, dof_guess,
                                 time.perf_counter() - t0)

    guard = GuardedValidity(is_valid)
    verifier = guard if verify_is_valid is None else GuardedValidity(verify_is_valid)

    def checks() -> int:
        return guard.calls + (verifier.calls if verifier is not guard else 0)

    iterations = 0
    simplify_checks = 0

    def failed(failure: PlanFailure, reason: str, status: str = "") -> PlanResult:
        log.debug("plan %s failed: %s (%s)", label, failure.value, reason)
        return PlanResult.failed(failure, reason, label, dof, time.perf_counter() - t0, checks(), status,
                                 iterations)

    def checker_error() -> PlanResult | None:
        for g in (guard, verifier):
            if g.error is not None:
                return failed(PlanFailure.CHECKER_ERROR, f"validity function raised: {g.error!r}")
        return None

    start_v, start_out = _check_bounds(start_v, lower_v, upper_v)
    if start_out:
        return failed(PlanFailure.START_OUT_OF_BOUNDS, f"start outside the joint limits at joints {start_out}")
    in_bounds: list[int] = []
    goal_out: list[int] = []
    for k in range(len(goals_v)):
        goals_v[k], outside = _check_bounds(goals_v[k], lower_v, upper_v)
        if outside:
            goal_out = goal_out or outside
        else:
            in_bounds.append(k)
    if not in_bounds:
        return failed(PlanFailure.GOAL_OUT_OF_BOUNDS, f"goal outside the joint limits at joints {goal_out}")

    if not guard(start_v):
        return checker_error() or failed(PlanFailure.START_IN_COLLISION, "the start configuration is in collision")
    goal_rows = []
    for k in in_bounds:
        if guard(goals_v[k]):
            goal_rows.append(k)
        elif (err := checker_error()) is not None:
            return err
    if not goal_rows:
        what = "the goal configuration is" if len(goals_v) == 1 else f"all {len(in_bounds)} goals in bounds are"
        return checker_error() or failed(PlanFailure.GOAL_IN_COLLISION, f"{what} in collision")
    if len(goal_rows) > 1 and PLANNERS[name].threaded:
        # PRM's second thread adds the further goals of a GoalStates goal to its roadmap, which runs the
        # Python validity function there while solve() holds the GIL: a deadlock. PRM gets the first goal.
        log.debug("%s plans to the first of %d goals (threaded planner)", label, len(goal_rows))
        goal_rows = goal_rows[:1]
    goal_set = goals_v[goal_rows]

    plan_lower, plan_upper = _planning_bounds(start_v, goal_set, lower_v, upper_v, window_rad)
    counted = max_iterations is not None and not PLANNERS[name].threaded
    wall_s = time_limit_s * (WALL_CLOCK_SAFETY_FACTOR if counted else 1.0)
    deadline = t0 + wall_s
    step = motion_step_m
    simplify_time_s = 0.0
    failure_text = ""
    for attempt in range(1 + (REPAIRS if step is not None else 0)):
        budget_s = deadline - time.perf_counter()
        if budget_s <= 0:
            break
        problem = Problem(start_v, goal_set, plan_lower, plan_upper, PLANNERS[name], budget_s, resolution,
                           None if step is None else arms, step, lever_arms_at_m if step is not None else None,
                           (range_m or DEFAULT_RANGE_M) if step is not None else None, simplify,
                           seed + attempt, max_iterations if counted else None, simplify_steps, try_direct)
        ompl_level = "LOG_DEBUG" if log.isEnabledFor(logging.DEBUG) else "LOG_ERROR"
        with ompl_log_level(ompl_level):
            solved = solve(problem, guard)
        simplify_time_s += solved.simplify_time_s
        iterations += solved.iterations
        simplify_checks += solved.simplify_checks
        if (err := checker_error()) is not None:
            return err
        if solved.path_q is None:
            if attempt == 0:
                budget = (f"{max_iterations} iterations (wall-clock stop {wall_s:g} s)" if counted
                          else f"{time_limit_s:g} s")
                return failed(PlanFailure.TIMEOUT, f"{label} found no exact solution within {budget} "
                              f"({solved.status})", solved.status)
            break
        path_q = solved.path_q
        reached = int(np.argmin(np.sum(np.abs(goal_set - path_q[-1]), axis=1)))  # the goal OMPL copied
        path_q[0], path_q[-1] = start_v, goal_set[reached]  # exact endpoints (keep them bit-exact)
        check = None
        if tcp_position_m is not None:
            check = recheck_path_tcp(path_q, verifier, tcp_position_m, verify_tcp_step_m)
        elif arms is not None:
            check = recheck_path(path_q, verifier, arms, verify_tcp_step_m)
        if (err := checker_error()) is not None:
            return err
        if check is None or check.ok:
            return PlanResult(
                ok=True, path_q=path_q, failure=None, reason="", planning_time_s=time.perf_counter() - t0,
                planner=label, path_length=path_length(path_q), simplify_time_s=simplify_time_s,
                raw_path_length=solved.raw_length, validity_checks=checks(), status=solved.status,
                iterations=iterations, recheck_checks=0 if check is None else check.checks,
                simplify_checks=simplify_checks, goal_index=goal_rows[reached], goals=len(goal_rows),
            )
        failure_text = (f"path segment {check.segment_index} collides when re-checked at "
                        f"{verify_tcp_step_m * 1000:g} mm TCP resolution")
        log.debug("%s (attempt %d)", failure_text, attempt)
        if step is None:
            break
        step = step / 2
    return failed(PlanFailure.PATH_INVALID, failure_text or f"no path passed the re-check within {wall_s:g} s")


def _planning_bounds(start_v: np.ndarray, goals_v: np.ndarray, lower_v: np.ndarray, upper_v: np.ndarray,
                     window_rad: float | None) -> tuple[np.ndarray, np.ndarray]:
    """The limits OMPL samples in: the joint limits, narrowed around start and goals for multi-turn joints."""
    if window_rad is None:
        return lower_v, upper_v
    multi_turn = (upper_v - lower_v) > 2 * math.pi + 1e-6
    ends = np.vstack([start_v, goals_v])
    lo = np.where(multi_turn, np.maximum(lower_v, ends.min(axis=0) - window_rad), lower_v)
    hi = np.where(multi_turn, np.minimum(upper_v, ends.max(axis=0) + window_rad), upper_v)
    return lo, hi
