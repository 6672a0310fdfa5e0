"""Independent path re-checking at a bounded TCP step, and the joint step that guarantees it.

OMPL checks a motion at a fixed joint-space resolution. What matters around thin branches is how far
the *tool* moves between two checked states. For a serial chain the TCP displacement caused by a
joint step ``dq`` is bounded by ``sum_j lever_arm_m[j] * |dq[j]|``, where ``lever_arm_m[j]`` is an
upper bound of the distance from joint ``j``'s axis to the TCP (1 for a prismatic joint: it moves
the TCP by exactly its own displacement). Subdividing every segment by that bound guarantees the TCP
never moves more than ``tcp_step_m`` between two checks, whatever the configuration.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

ValidityFn = Callable[[np.ndarray], bool]


@dataclass(frozen=True)
class PathCheck:
    """The outcome of re-checking a path: ``ok``, how many states were checked, where it failed."""

    ok: bool
    checks: int
    first_invalid_q: np.ndarray | None = None
    segment_index: int = -1


def tcp_step_bound_m(dq: np.ndarray, lever_arms_m: np.ndarray) -> float:
    """Upper bound of the TCP displacement (m) caused by the joint step ``dq``."""
    return float(np.sum(np.abs(dq) * lever_arms_m))


def joint_step_for_tcp(tcp_step_m: float, lever_arms_m: Sequence[float]) -> float:
    """The Euclidean joint-space step that keeps the TCP displacement under ``tcp_step_m``.

    By Cauchy-Schwarz ``sum_j r_j |dq_j| <= ||r||_2 ||dq||_2``, so a joint-space resolution of
    ``tcp_step_m / ||r||_2`` (OMPL's "longest valid segment") bounds the TCP step everywhere.
    """
    norm = float(np.linalg.norm(np.asarray(lever_arms_m, dtype=float)))
    if not math.isfinite(norm) or norm <= 0.0:
        raise ValueError("lever_arms_m must contain a positive finite value")
    return tcp_step_m / norm


def recheck_path(
    path_q: np.ndarray,
    is_valid: ValidityFn,
    lever_arms_m: Sequence[float],
    tcp_step_m: float = 0.005,
) -> PathCheck:
    """Check every waypoint and enough interpolated states that the TCP moves <= ``tcp_step_m``."""
    path_q = np.asarray(path_q, dtype=float)
    arms = np.asarray(lever_arms_m, dtype=float)
    checks = 0
    if len(path_q) == 0:
        return PathCheck(ok=False, checks=0)
    if not is_valid(path_q[0]):
        return PathCheck(ok=False, checks=1, first_invalid_q=path_q[0].copy(), segment_index=0)
    checks += 1
    for i in range(len(path_q) - 1):
        a, b = path_q[i], path_q[i + 1]
        n = max(1, math.ceil(tcp_step_bound_m(b - a, arms) / tcp_step_m))
        for k in range(1, n + 1):
            q = a + (b - a) * (k / n)
            checks += 1
            if not is_valid(q):
                return PathCheck(ok=False, checks=checks, first_invalid_q=q, segment_index=i)
    return PathCheck(ok=True, checks=checks)


def recheck_path_tcp(
    path_q: np.ndarray,
    is_valid: ValidityFn,
    tcp_position_m: Callable[[np.ndarray], np.ndarray],
    tcp_step_m: float = 0.005,
    max_depth: int = 16,
) -> PathCheck:
    """Check a path so that consecutive checked states put the TCP at most ``tcp_step_m`` apart.

    Each segment is first split evenly by its TCP chord (``ceil(chord / tcp_step_m)`` parts, checked in
    bisection order so a collision shows early), then any part whose ends are still farther apart than
    ``tcp_step_m`` (the TCP moves on an arc) is bisected on the measured TCP positions (FK). It costs
    about ``TCP path length / tcp_step_m`` checks, rather than the worst-case lever-arm bound of
    :func:`recheck_path` or the up-to-2x of pure bisection. ``tcp_position_m`` is asked right after the
    state was checked (a checker can answer from the same pass).
    """
    from planning.ompl_planner import bisection_fractions

    path_q = np.asarray(path_q, dtype=float)
    if len(path_q) == 0:
        return PathCheck(ok=False, checks=0)
    checks = 0

    def check(q: np.ndarray) -> np.ndarray | None:
        """The TCP position at ``q`` when valid, None when not."""
        nonlocal checks
        checks += 1
        return np.asarray(tcp_position_m(q), dtype=float) if is_valid(q) else None

    pa = check(path_q[0])
    if pa is None:
        return PathCheck(False, checks, path_q[0].copy(), 0)
    for i in range(len(path_q) - 1):
        a, b = path_q[i], path_q[i + 1]
        pb = check(b)
        if pb is None:
            return PathCheck(False, checks, b.copy(), i)
        n = max(1, math.ceil(float(np.linalg.norm(pb - pa)) / tcp_step_m))
        qs = [a + (b - a) * (k / n) for k in range(n + 1)]
        ps: list[np.ndarray | None] = [pa] + [None] * (n - 1) + [pb]
        for f in bisection_fractions(n) if n > 1 else ():
            k = int(round(f * n))
            ps[k] = check(qs[k])
            if ps[k] is None:
                return PathCheck(False, checks, qs[k].copy(), i)
        stack = [(qs[k], ps[k], qs[k + 1], ps[k + 1], 0) for k in range(n - 1, -1, -1)]
        while stack:
            qa, pa_, qb, pb_, depth = stack.pop()
            if np.linalg.norm(pb_ - pa_) <= tcp_step_m or depth >= max_depth:
                continue
            qm = 0.5 * (qa + qb)
            pm = check(qm)
            if pm is None:
                return PathCheck(False, checks, qm, i)
            stack.append((qm, pm, qb, pb_, depth + 1))
            stack.append((qa, pa_, qm, pm, depth + 1))
        pa = pb
    return PathCheck(True, checks)
