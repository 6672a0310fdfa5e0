"""Least-squares shape fits to 3-D surface points: sphere (closed form + Gauss-Newton) and ellipsoid (LM).

A camera sees only the near cap of a fruit, and that cap is nearer than the centre by up to a radius,
so averaging the points or counting pixels gives a biased centre and size. Fitting the surface itself
gives both without bias when the cap is wide enough; the Huber-weighted Gauss-Newton steps keep a few
stray pixels (a stem, a leaf rim that got the fruit's colour) from pulling the fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SphereFit:
    centre: np.ndarray
    """(3,) in the frame of the points."""
    radius_m: float
    rms_m: float
    """RMS of the geometric residuals of the inliers."""
    inlier_fraction: float


def fit_sphere(points: np.ndarray, iterations: int = 6, huber_m: float = 0.001) -> SphereFit:
    """Sphere through (N, 3) points, N >= 4. Raises ValueError when the points do not fix a sphere."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 4:
        raise ValueError("need at least four points to fit a sphere")
    mean = pts.mean(axis=0)
    q = pts - mean  # centring keeps the normal equations well conditioned
    a = np.c_[2.0 * q, np.ones(len(q))]
    b = (q**2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(a, b, rcond=None)
    c = sol[:3]
    r2 = sol[3] + c @ c
    if not np.isfinite(r2) or r2 <= 0:
        raise ValueError("points do not fix a sphere")
    r = float(np.sqrt(r2))
    w = np.ones(len(q))
    for _ in range(iterations):
        diff = q - c
        dist = np.linalg.norm(diff, axis=1)
        dist = np.maximum(dist, 1e-12)
        res = dist - r
        # Huber weights: quadratic near the surface, linear for outliers.
        w = np.where(np.abs(res) <= huber_m, 1.0, huber_m / np.maximum(np.abs(res), 1e-12))
        jac = np.c_[-diff / dist[:, None], -np.ones(len(q))]
        jw = jac * w[:, None]
        h = jw.T @ jac
        g = jw.T @ res
        try:
            step = np.linalg.solve(h + 1e-12 * np.eye(4), -g)
        except np.linalg.LinAlgError:
            raise ValueError("degenerate sphere fit") from None
        c = c + step[:3]
        r = r + float(step[3])
        if np.abs(step).max() < 1e-7:
            break
    res = np.linalg.norm(q - c, axis=1) - r
    inlier = np.abs(res) <= 3.0 * huber_m
    rms = float(np.sqrt(np.mean(res[inlier] ** 2))) if inlier.any() else float("inf")
    if not (np.isfinite(r) and r > 0):
        raise ValueError("degenerate sphere fit")
    return SphereFit(c + mean, r, rms, float(inlier.mean()))


@dataclass(frozen=True)
class EllipsoidFit:
    centre: np.ndarray
    rotation: np.ndarray
    """(3, 3) columns are the unit axes, in the frame of the points."""
    semi_axes_m: np.ndarray
    """(3,) semi-axis lengths along the columns of ``rotation``."""
    rms_m: float


def _rotation_from_vector(w: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation by ``|w|`` about ``w``."""
    theta = math.sqrt(float(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]))
    if theta < 1e-12:
        return np.eye(3)
    kx, ky, kz = w[0] / theta, w[1] / theta, w[2] / theta
    k = np.array([[0.0, -kz, ky], [kz, 0.0, -kx], [-ky, kx, 0.0]])
    return np.eye(3) + math.sin(theta) * k + (1.0 - math.cos(theta)) * (k @ k)


def _sampson(q: np.ndarray, c: np.ndarray, rot: np.ndarray, a: np.ndarray):
    """Residuals and the pieces of their Jacobian for points ``q`` against an ellipsoid."""
    v = (q - c) @ rot
    local = v / a
    rho = np.sqrt(np.einsum("ij,ij->i", local, local))
    np.maximum(rho, 1e-12, out=rho)
    la = local / a
    g = np.sqrt(np.einsum("ij,ij->i", la, la)) / rho
    np.maximum(g, 1e-12, out=g)
    return (rho - 1.0) / g, v, local, la, rho, g


def fit_ellipsoid(points: np.ndarray, start: SphereFit, rotation0: np.ndarray,
                  semi_axes0: np.ndarray, max_points: int = 160, iterations: int = 25,
                  tolerance_m: float = 1e-7) -> EllipsoidFit:
    """Triaxial ellipsoid through the points, from a starting orientation and size (Levenberg-Marquardt).

    The residual is the first-order (Sampson) distance ``(rho - 1) / |grad rho|`` with
    ``rho = |diag(1/a) R^T (p - c)|``: within micrometres of the point-to-surface distance for fruit
    shapes. Parameters: centre, a rotation increment about the current axes, and log semi-axes, with
    the analytic Jacobian (a generic solver with numeric derivatives took 20-700 ms per fruit). It stops
    when a step moves nothing by more than ``tolerance_m`` (0.1 um; radians for the rotation).
    """
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) > max_points:  # an even subsample: the fit is limited by coverage, not by point count
        pts = pts[np.linspace(0, len(pts) - 1, max_points).astype(int)]
    mean = pts.mean(axis=0)
    q = pts - mean
    c = np.asarray(start.centre, dtype=float) - mean
    rot = np.asarray(rotation0, dtype=float).copy()
    log_a = np.log(np.asarray(semi_axes0, dtype=float))
    a = np.exp(log_a)
    res, v, local, la, rho, g = _sampson(q, c, rot, a)
    cost = float(res @ res)
    lam = 1e-3
    jac = np.empty((len(q), 9))
    for _ in range(iterations):
        u_a = la / rho[:, None]  # d rho / d local, divided by a
        inv_g = 1.0 / g
        jac[:, 0:3] = -(u_a @ rot.T)
        # d rho / d w  =  (u/a) . (v x w)  =  ((u/a) x v) . w
        jac[:, 3] = u_a[:, 1] * v[:, 2] - u_a[:, 2] * v[:, 1]
        jac[:, 4] = u_a[:, 2] * v[:, 0] - u_a[:, 0] * v[:, 2]
        jac[:, 5] = u_a[:, 0] * v[:, 1] - u_a[:, 1] * v[:, 0]
        jac[:, 6:9] = -(local * local) / rho[:, None]
        jac *= inv_g[:, None]
        h = jac.T @ jac
        grad = jac.T @ res
        diag = np.diag(h).copy() + 1e-12
        improved = converged = False
        for _ in range(6):
            h_damped = h.copy()
            h_damped[np.diag_indices(9)] += lam * diag
            try:
                step = np.linalg.solve(h_damped, -grad)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            # A near-spherical fruit barely fixes its axes: keep each step inside a trust region so an
            # ill-determined rotation cannot throw the fit away (0.25 rad, 10 % of a semi-axis).
            turn = math.sqrt(float(step[3:6] @ step[3:6]))
            if turn > 0.25:
                step[3:6] *= 0.25 / turn
            np.clip(step[6:9], -0.1, 0.1, out=step[6:9])
            c_new = c + step[:3]
            rot_new = rot @ _rotation_from_vector(step[3:6])
            log_a_new = log_a + step[6:9]
            a_new = np.exp(log_a_new)
            trial = _sampson(q, c_new, rot_new, a_new)
            new_cost = float(trial[0] @ trial[0])
            small = float(np.abs(step[:6]).max()) < tolerance_m and float(
                np.abs(step[6:] * a_new).max()) < tolerance_m
            if new_cost < cost:
                # Converged: the step is negligible, or it buys less than 1e-6 of the cost (the floor
                # is the depth buffer's quantisation, tens of micrometres RMS).
                converged = small or cost - new_cost < 1e-6 * cost
                c, rot, log_a, a, cost = c_new, rot_new, log_a_new, a_new, new_cost
                res, v, local, la, rho, g = trial
                lam = max(lam / 5.0, 1e-9)
                improved = True
                break
            if small:
                break
            lam *= 10.0
        if not improved or converged:
            break
    if not np.all(np.isfinite(a)):
        raise ValueError("degenerate ellipsoid fit")
    return EllipsoidFit(c + mean, rot, a, float(np.sqrt(np.mean(res**2))))
