"""Least-squares shape fits to 3-D surface points: sphere (closed form + Gauss-Newton) and spheroid.

A camera sees only the near cap of a fruit, and that cap is nearer than the centre by up to a radius,
so averaging the points or counting pixels gives a biased centre and size. Fitting the surface itself
gives both without bias when the cap is wide enough; the Huber-weighted Gauss-Newton steps keep a few
stray pixels (a stem, a leaf rim that got the fruit's colour) from pulling the fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares


@dataclass(frozen=True)
class SphereFit:
    centre: np.ndarray
    """(3,) in the frame of the points."""
    radius_m: float
    rms_m: float
    """RMS of the geometric residuals of the inliers."""
    inlier_fraction: float


@dataclass(frozen=True)
class SpheroidFit:
    centre: np.ndarray
    axis: np.ndarray
    """Unit vector of the polar (symmetry) axis."""
    equatorial_radius_m: float
    polar_radius_m: float
    rms_m: float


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


def fit_spheroid(points: np.ndarray, start: SphereFit, axis_guess: np.ndarray,
                 aspect_guess: float) -> SpheroidFit:
    """Spheroid (an ellipsoid with two equal axes) through the points, started from a sphere fit.

    The residual is the scaled radial distance ``a * (|p|_ellipsoid - 1)``, close to the geometric distance
    for fruit-like aspect ratios and cheap to differentiate.
    """
    pts = np.asarray(points, dtype=np.float64)
    axis_guess = np.asarray(axis_guess, dtype=float) / np.linalg.norm(axis_guess)
    theta0 = np.arccos(np.clip(axis_guess[2], -1.0, 1.0))
    phi0 = np.arctan2(axis_guess[1], axis_guess[0])
    a0 = start.radius_m / max(aspect_guess, 1e-3) ** (1.0 / 3.0)
    x0 = np.r_[start.centre, theta0, phi0, np.log(a0), np.log(a0 * aspect_guess)]

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        th, ph = x[3], x[4]
        u = np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
        return x[:3], u, float(np.exp(x[5])), float(np.exp(x[6]))

    def residual(x: np.ndarray) -> np.ndarray:
        c, u, a, b = unpack(x)
        d = pts - c
        par = d @ u
        perp2 = np.maximum((d**2).sum(axis=1) - par**2, 0.0)
        rho = np.sqrt(perp2 / a**2 + par**2 / b**2)
        return (rho - 1.0) * min(a, b)

    out = least_squares(residual, x0, loss="huber", f_scale=0.001, max_nfev=60, x_scale="jac")
    c, u, a, b = unpack(out.x)
    res = residual(out.x)
    return SpheroidFit(c, u, a, b, float(np.sqrt(np.mean(res**2))))
