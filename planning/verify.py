"""Independent path re-checking at a bounded TCP step, and the joint step that guarantees it.

OMPL checks a motion at a fixed joint-space resolution. What matters around thin branches is how far
the *tool* moves between two checked states. For a serial chain the TCP displacement caused by a
joint step ``dq`` is bounded by ``sum_j lever_arm_m[j] * |dq[j]|``, where ``lever_arm_m[j]`` is an
upper bound of the distance from joint ``j``'s axis to the TCP (1 for a prismatic joint: it moves
the TCP by exactly its own displacement). Subdividing every segment by that bound guarantees the TCP
never moves more than ``tcp_step_m`` between two checks, whatever the configuration.
"""

from __future__ import annotations

import functools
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


COARSE_PARTS = 16
"""The re-check splits a stretch whose TCP ends are more than this many steps apart into parts of about this
many steps first, measures their ends, then splits each part by its own chord (see :func:`recheck_path_tcp`)."""


def recheck_path_tcp(
    path_q: np.ndarray,
    is_valid: ValidityFn,
    tcp_position_m: Callable[[np.ndarray], np.ndarray],
    tcp_step_m: float = 0.005,
    max_depth: int = 16,
    coarse_parts: int = COARSE_PARTS,
) -> PathCheck:
    """Check a path so that consecutive checked states put the TCP at most ``tcp_step_m`` apart.

    Every waypoint is checked, then each stretch between checked states whose TCP positions (measured,
    by FK) are more than ``tcp_step_m`` apart is split evenly in joint space: into ``ceil(chord /
    tcp_step_m)`` parts when that is at most ``coarse_parts``, else into parts of about ``coarse_parts``
    steps; the new states are checked (in bisection order, so a collision shows early), their TCP
    measured, and every part still longer than ``tcp_step_m`` is split again the same way. A stretch is
    done only when its measured ends are within ``tcp_step_m``, so the guarantee holds whatever the arc.

    Why the coarse level: the TCP moves on an arc, longer than the chord of a long joint-space segment
    (a shortcut), so splitting the whole segment by its chord leaves most parts just over the step, and
    bisecting those doubles them (measured on the apple reach paths: 1.46x the arc length / step). Parts
    of ``coarse_parts`` steps are nearly straight, so their chords predict their arcs: ~1.06x, a quarter
    fewer checks for the same guarantee. ``tcp_position_m`` is asked right after the state was checked (a
    checker can answer from the same pass). A stretch still too long after ``max_depth`` splits fails.
    """
    path_q = np.asarray(path_q, dtype=float)
    if len(path_q) == 0:
        return PathCheck(ok=False, checks=0)
    if coarse_parts < 2:
        raise ValueError(f"coarse_parts must be at least 2, got {coarse_parts!r}")
    checks = 0

    def check(q: np.ndarray) -> tuple[float, ...] | None:
        """The TCP position at ``q`` when valid, None when not (a tuple: ``math.dist`` is ~10x ``norm``)."""
        nonlocal checks
        checks += 1
        return tuple(float(v) for v in tcp_position_m(q)) if is_valid(q) else None

    pa = check(path_q[0])
    if pa is None:
        return PathCheck(False, checks, path_q[0].copy(), 0)
    for i in range(len(path_q) - 1):
        a, b = path_q[i], path_q[i + 1]
        pb = check(b)
        if pb is None:
            return PathCheck(False, checks, b.copy(), i)
        stack = [(a, pa, b, pb, 0)]
        while stack:
            qa, pa_, qb, pb_, depth = stack.pop()
            steps = math.ceil(math.dist(pa_, pb_) / tcp_step_m)
            if steps <= 1:
                continue
            if depth >= max_depth:
                return PathCheck(False, checks, qa.copy(), i)
            parts = steps if steps <= coarse_parts else math.ceil(steps / coarse_parts)
            qs = qa + np.outer(np.arange(parts + 1) / parts, qb - qa)
            qs[0], qs[-1] = qa, qb  # the ends exactly: their TCP is already measured
            ps: list[tuple[float, ...] | None] = [pa_] + [None] * (parts - 1) + [pb_]
            for f in bisection_fractions(parts):
                k = int(round(f * parts))
                ps[k] = check(qs[k])
                if ps[k] is None:
                    return PathCheck(False, checks, qs[k].copy(), i)
            stack.extend((qs[k], ps[k], qs[k + 1], ps[k + 1], depth + 1) for k in range(parts - 1, -1, -1))
        pa = pb
    return PathCheck(True, checks)
