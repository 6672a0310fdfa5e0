"""Joint-space motion planning with OMPL around an injected validity function.

OMPL sees a box-bounded ``RealVectorStateSpace`` (one dimension per joint, the URDF's limits) and a
Python ``is_valid(q) -> bool``; it never sees a simulator (the pybullet-planning seam). Every OMPL
object lives inside one :func:`plan` call, so nothing leaks at interpreter exit.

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

import contextlib
import functools
import logging
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from planning.results import PlanFailure, PlanResult
from planning.verify import recheck_path, recheck_path_tcp

log = logging.getLogger(__name__)

ValidityFn = Callable[[np.ndarray], bool]

BOUNDS_TOLERANCE = 1e-9
"""Start/goal this far outside the limits are clipped (float noise from FK/IK); further is an error."""


@dataclass(frozen=True)
class PlannerInfo:
    """A planner chosen by name: OMPL's class name, and whether it improves a solution until the limit."""

    ompl_class: str
    anytime: bool
    threaded: bool = False


PLANNERS: dict[str, PlannerInfo] = {
    "RRTConnect": PlannerInfo("RRTConnect", anytime=False),
    "RRT": PlannerInfo("RRT", anytime=False),
    "RRT*": PlannerInfo("RRTstar", anytime=True),
    "PRM": PlannerInfo("PRM", anytime=False, threaded=True),
    "BIT*": PlannerInfo("BITstar", anytime=True),
    "KPIECE1": PlannerInfo("KPIECE1", anytime=False),
}
"""Planners by the name users type. Aliases below accept OMPL's spelling (``RRTstar``, ``BITstar``)."""

SIMPLIFY_MODES = (True, False, "fast", "rope", "full")

_ALIASES = {name.lower(): name for name in PLANNERS} | {
    info.ompl_class.lower(): name for name, info in PLANNERS.items()
}


def planner_names() -> list[str]:
    return list(PLANNERS)


def canonical_planner_name(name: str) -> str | None:
    """``'rrtstar'`` -> ``'RRT*'``; None for a name no planner has."""
    return _ALIASES.get(str(name).strip().lower())


@contextlib.contextmanager
def _ompl_log_level(level_name: str) -> Iterator[None]:
    """Set OMPL's (process-wide, stderr) log level for the duration of a call, then restore it."""
    from ompl import util as ou

    previous = ou.getLogLevel()
    ou.setLogLevel(getattr(ou.LogLevel, level_name))
    try:
        yield
    finally:
        ou.setLogLevel(previous)


def ompl_seed(seed: int) -> int:
    """Map any caller seed (0 included, which OMPL ignores) to a nonzero 31-bit OMPL seed."""
    state = np.random.SeedSequence(int(seed)).generate_state(1, dtype=np.uint32)[0]
    return int(state % (2**31 - 1)) + 1


class _GuardedValidity:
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
checks the whole shortcut. Measured on 60 reach queries per scenario: 4 attempts ~130 checks, 12 ~400,
for joint-path lengths of 2.49 vs 2.40 (apple) and 3.09 vs 2.71 (citrus); no simplification 2.81 / 3.49."""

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

    guard = _GuardedValidity(is_valid)
    verifier = guard if verify_is_valid is None else _GuardedValidity(verify_is_valid)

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
        problem = _Problem(start_v, goal_set, plan_lower, plan_upper, PLANNERS[name], budget_s, resolution,
                           None if step is None else arms, step, lever_arms_at_m if step is not None else None,
                           (range_m or DEFAULT_RANGE_M) if step is not None else None, simplify,
                           seed + attempt, max_iterations if counted else None, simplify_steps, try_direct)
        ompl_level = "LOG_DEBUG" if log.isEnabledFor(logging.DEBUG) else "LOG_ERROR"
        with _ompl_log_level(ompl_level):
            solved = _solve(problem, guard)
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
                planner=label, path_length=_length(path_q), simplify_time_s=simplify_time_s,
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


@dataclass(frozen=True)
class _Problem:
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
class _Solved:
    path_q: np.ndarray | None
    raw_length: float
    simplify_time_s: float
    status: str
    iterations: int = 0
    simplify_checks: int = 0


def _length(path_q: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(path_q, axis=0), axis=1))) if len(path_q) > 1 else 0.0


@functools.lru_cache(maxsize=512)
def bisection_fractions(n: int) -> np.ndarray:
    """The interior fractions k/n (k = 1..n-1) in bisection order: the middle first, then the quarters..."""
    order: list[int] = []
    queue = [(1, n - 1)]
    while queue:
        lo, hi = queue.pop(0)
        if lo > hi:
            continue
        mid = (lo + hi) // 2
        order.append(mid)
        queue.append((lo, mid - 1))
        queue.append((mid + 1, hi))
    fractions = np.array(order, dtype=float) / n
    fractions.setflags(write=False)
    return fractions


class _TravelBound:
    """The robot-point travel bound of a motion, in the lever-arm-scaled coordinates ``x = r_max * q``.

    Without ``arms_at``: ``sum_j |dx_j|`` (the L1 norm). With it, also the state-dependent bound
    ``sum_j |dq_j| (r_j(a) + sum_{k>j} r_k^max |dq_k|)`` (see :func:`plan`), and the smaller one is used.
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


def _lever_arm_motion_validator(ob, si, dof: int, step: float, scale: np.ndarray, valid_q: ValidityFn,
                                bound: _TravelBound):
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


def _solve(problem: _Problem, guard: _GuardedValidity) -> _Solved:
    """Build the OMPL problem, solve, simplify. Every OMPL object is local to this call."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    pr = problem
    dof = pr.start_v.shape[0]
    scale = np.ones(dof) if pr.scale is None else pr.scale
    with _ompl_log_level("LOG_NONE"):  # reseeding after first use makes OMPL log an error; we mean it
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
        bound = _TravelBound(scale, pr.arms_at, pr.motion_step_m)
        si.setMotionValidator(_lever_arm_motion_validator(ob, si, dof, pr.motion_step_m, scale, guard, bound))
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
                return _Solved(path, _length(path), 0.0, "Direct motion valid")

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
        ptc = _Budget(pr.time_limit_s, pr.max_iterations, guard)
    status = ss.solve(ob.PlannerTerminationCondition(ptc) if isinstance(ptc, _Budget) else ptc)
    iterations = ptc.calls if isinstance(ptc, _Budget) else 0
    status_text = status.asString()
    if guard.error is not None or not ss.haveExactSolutionPath():
        return _Solved(None, float("nan"), 0.0, status_text, iterations)

    path = og.PathGeometric(ss.getSolutionPath())
    simplify_time_s = 0.0
    simplify_checks = guard.calls
    if pr.simplify:
        ts = time.perf_counter()
        simplifier = og.PathSimplifier(si)
        steps = pr.simplify_steps
        empty = max(2, steps // 3)  # attempts in a row without a shortcut before giving up
        if pr.simplify == "full":
            simplifier.simplify(path, ob.PlannerTerminationCondition(_Budget(pr.time_limit_s, steps, guard)))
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
    return _Solved(path_q, _length(raw_q), simplify_time_s, status_text, iterations, simplify_checks)


class _Budget:
    """A termination condition on a count of evaluations and, as a safety net, on wall time.

    OMPL evaluates the condition once per planner iteration, so ``max_iterations`` is a budget that does
    not depend on machine load. It also stops as soon as the validity function has failed.
    """

    def __init__(self, time_limit_s: float, max_iterations: int | None, guard: _GuardedValidity) -> None:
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
