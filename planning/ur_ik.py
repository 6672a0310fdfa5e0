"""Closed-form inverse kinematics of a UR-type six-axis arm (up to eight solutions per pose).

The UR5e's geometry (standard DH, alpha = pi/2, 0, 0, pi/2, -pi/2, 0) admits an analytic solution
(Hawkins 2013, "Analytic Inverse Kinematics for the Universal Robots UR-5/UR-10 Arms"; the equations of
ROS-Industrial's ``ur_kinematics``). Numerical IK from random seeds finds a far-forward, low fruit only
by luck; the closed form gives every elbow/shoulder/wrist branch at once, which the planner's verified
IK then polishes and checks for collisions. Pure numpy: no simulator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

_EPS = 1e-9


def ur_ik(arm_base_from_flange: np.ndarray, d: Sequence[float], a: Sequence[float]) -> list[np.ndarray]:
    """Every joint solution (radians, each in (-pi, pi]) that puts the flange at the given pose.

    ``d`` = (d1, d2, d3, d4, d5, d6) and ``a`` = (a1, a2, a3, a4, a5, a6) are the DH offsets and lengths
    (UR convention: a2, a3 negative). Returns an empty list when the pose is out of reach.
    """
    T = np.asarray(arm_base_from_flange, dtype=float)
    d1, d4, d5, d6 = d[0], d[3], d[4], d[5]
    a2, a3 = a[1], a[2]
    out: list[np.ndarray] = []
    A = d6 * T[1, 2] - T[1, 3]
    B = d6 * T[0, 2] - T[0, 3]
    R = A * A + B * B
    if R < d4 * d4 - _EPS:
        return out
    arccos = math.acos(min(1.0, d4 / math.sqrt(R)))
    arctan = math.atan2(-B, A)
    for q1 in (arctan + arccos, arctan - arccos):
        s1, c1 = math.sin(q1), math.cos(q1)
        numer = T[0, 3] * s1 - T[1, 3] * c1 - d4
        if abs(numer) > abs(d6) + _EPS:
            continue
        acos5 = math.acos(max(-1.0, min(1.0, numer / d6)))
        for q5 in (acos5, -acos5):
            s5, c5 = math.sin(q5), math.cos(q5)
            if abs(s5) < 1e-7:  # wrist singularity: q6 is free, take 0
                q6 = 0.0
            else:
                sign = 1.0 if s5 > 0 else -1.0
                q6 = math.atan2(sign * -(T[0, 1] * s1 - T[1, 1] * c1), sign * (T[0, 0] * s1 - T[1, 0] * c1))
            s6, c6 = math.sin(q6), math.cos(q6)
            x04x = -s5 * (T[0, 2] * c1 + T[1, 2] * s1) - c5 * (
                s6 * (T[0, 1] * c1 + T[1, 1] * s1) - c6 * (T[0, 0] * c1 + T[1, 0] * s1))
            x04y = c5 * (T[2, 0] * c6 - T[2, 1] * s6) - T[2, 2] * s5
            p13x = (d5 * (s6 * (T[0, 0] * c1 + T[1, 0] * s1) + c6 * (T[0, 1] * c1 + T[1, 1] * s1))
                    - d6 * (T[0, 2] * c1 + T[1, 2] * s1) + T[0, 3] * c1 + T[1, 3] * s1)
            p13y = T[2, 3] - d1 - d6 * T[2, 2] + d5 * (T[2, 1] * c6 + T[2, 0] * s6)
            c3 = (p13x * p13x + p13y * p13y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
            if abs(c3) > 1.0 + 1e-9:
                continue
            acos3 = math.acos(max(-1.0, min(1.0, c3)))
            for q3 in (acos3, -acos3):
                s3 = math.sin(q3)
                denom = a2 * a2 + a3 * a3 + 2.0 * a2 * a3 * c3
                ka, kb = a2 + a3 * c3, a3 * s3
                q2 = math.atan2((ka * p13y - kb * p13x) / denom, (ka * p13x + kb * p13y) / denom)
                c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
                q4 = math.atan2(c23 * x04y - s23 * x04x, x04x * c23 + x04y * s23)
                out.append(np.array([_wrap(v) for v in (q1, q2, q3, q4, q5, q6)]))
    return out


def nearest_equivalent(q: np.ndarray, reference: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray | None:
    """``q`` with each joint shifted by whole turns to lie nearest ``reference`` within the limits."""
    out = np.array(q, dtype=float)
    for i in range(len(out)):
        best = None
        for k in (-2, -1, 0, 1, 2):
            v = out[i] + 2.0 * math.pi * k
            if lower[i] - 1e-9 <= v <= upper[i] + 1e-9 and (best is None or abs(v - reference[i]) < abs(best - reference[i])):
                best = v
        if best is None:
            return None
        out[i] = best
    return out


def _wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))
