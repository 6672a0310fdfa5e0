"""Time parameterization of a piecewise-linear joint path under velocity and acceleration limits.

The planner returns waypoints joined by straight joint-space segments, and collision checking
certified exactly those segments, so the trajectory must stay on them (a spline through the
waypoints would cut corners through unchecked space). Along each segment the motion follows a
trapezoidal (or triangular) speed profile. At an interior waypoint the direction changes, so the
joint velocities jump; the speed there is limited so that the jump of every joint, spread over one
control period ``dt``, stays within ``corner_fraction`` of its acceleration limit, while the along-
path acceleration uses the remaining ``1 - corner_fraction``. Consequence: the finite-difference
acceleration of the sampled trajectory never exceeds ``max_acceleration`` (tested), and a sharp
corner is taken at (nearly) zero speed while a gentle bend of a dense Cartesian path is taken at speed.

Waypoint speeds come from the classic backward/forward pass (as in CNC junction planners and the
first step of TOPP on piecewise-linear paths): each waypoint's speed is capped by its corner limit,
by what can still be braked to zero before the end, and by what can be reached from the start.

Known limitation: the corner bound assumes at most one corner per control period. Segments shorter
than the distance travelled in one ``dt`` (sub-millimetre at these speeds) can stack two corner jumps
into one period and exceed the acceleration limit by a few per cent (found by the property test).

No library fits: OMPL has no time parameterization in Python, and TOPP-RA/Ruckig interpolate
through the waypoints (leaving the checked segments) or plan point-to-point only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planning.results import Trajectory

_MIN_SEGMENT = 1e-12


@dataclass(frozen=True)
class _Segment:
    start_q: np.ndarray
    direction: np.ndarray  # unit vector in joint space
    length: float
    speed_cap: float  # the path speed at which the first joint hits its velocity limit
    accel: float  # the path acceleration usable on this segment


def _validate_limits(values: Sequence[float], dof: int, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 0:
        arr = np.full(dof, float(arr))
    if arr.shape != (dof,):
        raise ValueError(f"{what} must have {dof} values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{what} must be positive and finite")
    return arr


def _segments(path_q: np.ndarray, vmax: np.ndarray, amax: np.ndarray, accel_share: float) -> list[_Segment]:
    segments = []
    for a, b in zip(path_q[:-1], path_q[1:], strict=True):
        delta = b - a
        length = float(np.linalg.norm(delta))
        if length < _MIN_SEGMENT:
            continue
        u = delta / length
        # A component below 1e-12 never sets the cap (the largest |u| is >= 1/sqrt(dof)); leaving it
        # out avoids an overflow to inf on denormal components.
        moving = np.abs(u) > 1e-12
        speed_cap = float(np.min(vmax[moving] / np.abs(u[moving])))
        accel = float(np.min(accel_share * amax[moving] / np.abs(u[moving])))
        segments.append(_Segment(a, u, length, speed_cap, accel))
    return segments


def _profile_duration(vs: float, ve: float, vcap: float, a: float, length: float) -> tuple[float, float, float, float]:
    """Trapezoid from ``vs`` to ``ve`` over ``length``: (cruise speed, t_accel, t_cruise, t_decel)."""
    peak = math.sqrt(max(0.0, (2.0 * a * length + vs * vs + ve * ve) / 2.0))
    vc = min(vcap, peak)
    vc = max(vc, vs, ve)  # float safety: the passes guarantee vs, ve <= reachable peak
    t_acc = (vc - vs) / a
    t_dec = (vc - ve) / a
    d_acc = (vc * vc - vs * vs) / (2.0 * a)
    d_dec = (vc * vc - ve * ve) / (2.0 * a)
    d_cruise = max(0.0, length - d_acc - d_dec)
    t_cruise = d_cruise / vc if vc > 0 else 0.0
    return vc, t_acc, t_cruise, t_dec


def time_parameterize(
    path_q: np.ndarray,
    max_velocity: Sequence[float] | float,
    max_acceleration: Sequence[float] | float,
    dt: float,
    corner_fraction: float = 0.25,
    corner_blend_s: float | None = None,
) -> Trajectory:
    """Sample, every ``dt`` seconds, a trajectory along ``path_q`` that starts and ends at rest.

    ``max_velocity`` and ``max_acceleration`` are per joint (or one value for all), in the units of q
    per second (squared). ``corner_blend_s``: the time over which a waypoint's velocity jump may be
    spread (default ``dt``, the strict bound above). A joint servo blends a jump over its own time
    constant anyway, so a longer window (tens of ms) lets a dense Cartesian path, whose waypoints all
    bend a little, be taken at speed, at the price of a servo lag of about ``jump * blend / 2`` at
    each corner (measured as the TCP tracking error). Raises ``ValueError`` for malformed input.
    """
    path = np.asarray(path_q, dtype=float)
    if path.ndim != 2 or path.shape[0] < 1 or path.shape[1] < 1:
        raise ValueError(f"path_q must be N x dof with N >= 1, got shape {path.shape}")
    if not np.all(np.isfinite(path)):
        raise ValueError("path_q contains NaN or infinity")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be positive and finite, got {dt!r}")
    if not 0.0 <= corner_fraction < 1.0:
        raise ValueError(f"corner_fraction must be in [0, 1), got {corner_fraction!r}")
    blend_s = dt if corner_blend_s is None else float(corner_blend_s)
    if not (math.isfinite(blend_s) and blend_s >= dt):
        raise ValueError(f"corner_blend_s must be finite and at least dt, got {corner_blend_s!r}")
    dof = path.shape[1]
    vmax = _validate_limits(max_velocity, dof, "max_velocity")
    amax = _validate_limits(max_acceleration, dof, "max_acceleration")

    segments = _segments(path, vmax, amax, 1.0 - corner_fraction)
    if not segments:
        zeros = np.zeros((1, dof))
        return Trajectory(np.zeros(1), path[-1:].copy(), zeros, zeros.copy())

    # Speed limits at the waypoints between segments: velocity caps and the corner jump.
    n = len(segments)
    v_limit = np.zeros(n + 1)
    for k in range(1, n):
        prev, nxt = segments[k - 1], segments[k]
        jump = np.abs(nxt.direction - prev.direction)
        with np.errstate(divide="ignore"):
            corner = np.min(np.where(jump > 1e-12, corner_fraction * amax * blend_s / jump, np.inf))
        v_limit[k] = min(prev.speed_cap, nxt.speed_cap, float(corner))
    # Backward pass (can we still brake?) then forward pass (can we get there?).
    v = v_limit.copy()
    for k in range(n - 1, -1, -1):
        v[k] = min(v[k], math.sqrt(v[k + 1] ** 2 + 2.0 * segments[k].accel * segments[k].length))
    for k in range(n):
        v[k + 1] = min(v[k + 1], math.sqrt(v[k] ** 2 + 2.0 * segments[k].accel * segments[k].length))

    profiles = [_profile_duration(v[k], v[k + 1], s.speed_cap, s.accel, s.length) for k, s in enumerate(segments)]
    durations = np.array([ta + tc + td for _, ta, tc, td in profiles])
    seg_start_t = np.concatenate([[0.0], np.cumsum(durations)])
    total = float(seg_start_t[-1])

    count = int(math.floor(total / dt)) + 1
    times = np.arange(count) * dt
    if total - times[-1] > 1e-9 * max(1.0, total):
        times = np.append(times, total)
    q = np.empty((len(times), dof))
    qd = np.empty_like(q)
    qdd = np.empty_like(q)
    index = np.clip(np.searchsorted(seg_start_t, times, side="right") - 1, 0, n - 1)
    for i, (t, k) in enumerate(zip(times, index, strict=True)):
        seg = segments[k]
        vc, ta, tc, td = profiles[k]
        s, sd, sdd = _along(t - seg_start_t[k], v[k], v[k + 1], vc, ta, tc, td, seg.accel, seg.length)
        q[i] = seg.start_q + seg.direction * s
        qd[i] = seg.direction * sd
        qdd[i] = seg.direction * sdd
    q[-1] = path[-1]
    qd[-1] = 0.0
    return Trajectory(times, q, qd, qdd)


def _along(t: float, vs: float, ve: float, vc: float, ta: float, tc: float, td: float, a: float,
           length: float) -> tuple[float, float, float]:
    """Arc length, speed and acceleration ``t`` seconds into one segment's trapezoid."""
    if t <= ta:
        return vs * t + 0.5 * a * t * t, vs + a * t, a
    d_acc = vs * ta + 0.5 * a * ta * ta
    if t <= ta + tc:
        return d_acc + vc * (t - ta), vc, 0.0
    t3 = min(t - ta - tc, td)
    s = d_acc + vc * tc + vc * t3 - 0.5 * a * t3 * t3
    return min(s, length), max(ve, vc - a * t3), -a
