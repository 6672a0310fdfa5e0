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
from scipy.spatial.transform import Rotation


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


# --- batched fits: every fruit of a frame at once ----------------------------------------------------
#
# A frame holds 15-30 fruit and each fit takes tens of small NumPy operations per iteration, so fitting
# them one by one is dominated by per-call overhead (about 5 ms a fruit). Stacking the fruit along a
# leading axis (points padded to a common count with zero weight) does the same arithmetic for all of
# them in one call per operation: the whole frame costs about what one fruit did.


def _pad(point_sets: list[np.ndarray], max_points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(F, P, 3) points centred per set, (F, P) weights (0 for padding), (F, 3) the set means."""
    n = max(min(len(s), max_points) for s in point_sets)
    q = np.zeros((len(point_sets), n, 3))
    w = np.zeros((len(point_sets), n))
    means = np.zeros((len(point_sets), 3))
    for i, s in enumerate(point_sets):
        s = np.asarray(s, dtype=np.float64)
        if len(s) > max_points:  # an even subsample: the fit is limited by coverage, not by point count
            s = s[np.linspace(0, len(s) - 1, max_points).astype(int)]
        means[i] = s.mean(axis=0)
        q[i, :len(s)] = s - means[i]
        w[i, :len(s)] = 1.0
    return q, w, means


def fit_spheres(point_sets: list[np.ndarray], iterations: int = 6, huber_m: float = 0.001,
                max_points: int = 160) -> list[SphereFit | None]:
    """:func:`fit_sphere` for many point sets at once; None where a set does not fix a sphere.

    160 points by default, as the ellipsoid fit: the sphere is the ellipsoid's start and fallback, and
    like it limited by the cap's coverage, not by the count (400 points cost 2.5x as much)."""
    if not point_sets:
        return []
    ok = np.array([len(s) >= 4 for s in point_sets])
    q, w, means = _pad([s if len(s) >= 4 else np.zeros((4, 3)) for s in point_sets], max_points)
    f = len(point_sets)
    # Algebraic start: |p|^2 = 2 p.c + (r^2 - |c|^2), weighted normal equations per set.
    a = np.concatenate([2.0 * q, np.ones(q.shape[:2] + (1,))], axis=2) * w[..., None]
    b = (q * q).sum(axis=2) * w
    ata = np.einsum("fpi,fpj->fij", a, a) + 1e-18 * np.eye(4)
    atb = np.einsum("fpi,fp->fi", a, b)
    try:
        sol = np.linalg.solve(ata, atb[..., None])[..., 0]
    except np.linalg.LinAlgError:
        sol = np.stack([np.linalg.lstsq(ata[i], atb[i], rcond=None)[0] for i in range(f)])
    c = sol[:, :3]
    r2 = sol[:, 3] + (c * c).sum(axis=1)
    ok &= np.isfinite(r2) & (r2 > 0)
    r = np.sqrt(np.where(ok, r2, 1.0))
    c = np.where(ok[:, None], c, 0.0)
    eye = 1e-12 * np.eye(4)
    for _ in range(iterations):
        diff = q - c[:, None]
        dist = np.maximum(np.sqrt((diff * diff).sum(axis=2)), 1e-12)
        res = dist - r[:, None]
        hw = np.where(np.abs(res) <= huber_m, 1.0, huber_m / np.maximum(np.abs(res), 1e-12)) * w
        jac = np.concatenate([-diff / dist[..., None], -np.ones(res.shape + (1,))], axis=2)
        jw = jac * hw[..., None]
        jwt = jw.transpose(0, 2, 1)
        h = jwt @ jac + eye
        g = (jwt @ res[..., None])[..., 0]
        try:
            step = np.linalg.solve(h, -g[..., None])[..., 0]
        except np.linalg.LinAlgError:
            return [fit_sphere_or_none(s) for s in point_sets]
        step = np.where(np.isfinite(step), step, 0.0)
        c = c + step[:, :3]
        r = r + step[:, 3]
        if np.abs(step).max() < 1e-7:
            break
    diff = q - c[:, None]
    res = np.sqrt((diff * diff).sum(axis=2)) - r[:, None]
    inlier = (np.abs(res) <= 3.0 * huber_m) & (w > 0)
    out: list[SphereFit | None] = []
    for i in range(f):
        if not (ok[i] and np.isfinite(r[i]) and r[i] > 0 and np.all(np.isfinite(c[i]))):
            out.append(None)
            continue
        n_in = int(inlier[i].sum())
        rms = float(np.sqrt(np.mean(res[i][inlier[i]] ** 2))) if n_in else float("inf")
        out.append(SphereFit(c[i] + means[i], float(r[i]), rms, n_in / float(w[i].sum())))
    return out


def fit_sphere_or_none(points: np.ndarray) -> SphereFit | None:
    try:
        return fit_sphere(points)
    except ValueError:
        return None


def _sampson_batch(q, w, c, rot, a):
    v = (q - c[:, None]) @ rot
    local = v / a[:, None]
    rho = np.maximum(np.sqrt((local * local).sum(axis=2)), 1e-12)
    la = local / a[:, None]
    g = np.maximum(np.sqrt((la * la).sum(axis=2)) / rho, 1e-12)
    return (rho - 1.0) / g * w, v, local, la, rho, g


def fit_ellipsoids(point_sets: list[np.ndarray], starts: list[SphereFit], rotations0: np.ndarray,
                   semi_axes0: np.ndarray, max_points: int = 160, iterations: int = 20,
                   tolerance_m: float = 1e-7, hanging: bool = False, equatorial_ratio_min: float | None = None,
                   ratio_sigma: float = 0.01, noise_m: float = 2e-4,
                   huber_m: float | None = 5e-4) -> list[EllipsoidFit | None]:
    """Triaxial ellipsoids through each point set, from starting orientations and sizes (Levenberg-Marquardt),
    every fruit of a frame at once (each keeps its own damping and stops on its own). None where a fit
    degenerates.

    The residual is the first-order (Sampson) distance ``(rho - 1) / |grad rho|`` with
    ``rho = |diag(1/a) R^T (p - c)|``: within micrometres of the point-to-surface distance for fruit
    shapes. Parameters: centre, a rotation increment about the current axes, and log semi-axes, with
    the analytic Jacobian (a generic solver with numeric derivatives took 20-700 ms per fruit). A fit
    stops when a step moves nothing by more than ``tolerance_m`` (0.1 um; radians for the rotation).

    ``hanging``: the third axis of each ``rotations0`` stays put (a fruit hangs on its stem, polar axis
    vertical) and the fit turns the ellipsoid only about it (yaw): 7 parameters, not 9.

    ``equatorial_ratio_min``: a prior that the first two semi-axes (the equatorial ones when hanging)
    are no more out of round than this ratio: free inside it (no bias for a truly out-of-round fruit),
    beyond it a penalty ``(|log(a0 / a1)| - log(1 / ratio_min)) / ratio_sigma``, weighted like the
    whole point set at ``noise_m`` RMS. A camera sees a fruit's near cap only, and the cap barely fixes
    the semi-axis along the line of sight (it trades against the centre's depth): a free fit of a
    lemon seen from the side sometimes settled 20-35 mm too wide that way at sub-millimetre RMS.

    ``huber_m``: Huber weights (iteratively reweighted within each LM step), so that a few pixels that
    are not the fruit's skin (its stem, which is nearly the colour of a lemon, a leaf's rim) cannot
    inflate the fit: ten stem pixels of a thousand, 10 mm off the surface, made a 54 mm lemon fit 87 mm
    wide in plain least squares. ``rms_m`` is then over the inliers (within 3 ``huber_m``). None: plain.
    """
    if not point_sets:
        return []
    q_all, w_all, means = _pad(point_sets, max_points)
    f = len(point_sets)
    c = np.stack([np.asarray(s.centre, dtype=float) for s in starts]) - means
    rot = np.array(rotations0, dtype=float).reshape(f, 3, 3).copy()
    log_a = np.log(np.asarray(semi_axes0, dtype=float).reshape(f, 3))
    a = np.exp(log_a)
    free = np.array([0, 1, 2, 5, 6, 7, 8]) if hanging else np.arange(9)
    n_free = len(free)
    # The prior as one extra residual per fruit, zero while the equatorial axes are within the ratio.
    k_prior = (np.zeros(f) if equatorial_ratio_min is None
               else np.sqrt(w_all.sum(axis=1)) * noise_m / float(ratio_sigma))
    slack = 0.0 if equatorial_ratio_min is None else -math.log(float(equatorial_ratio_min))

    def prior_residual(log_axes: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The residual and its derivative by log a0 (minus that by log a1)."""
        gap = log_axes[:, 0] - log_axes[:, 1]
        beyond = np.abs(gap) > slack
        return k * np.sign(gap) * np.maximum(np.abs(gap) - slack, 0.0), np.where(beyond, k, 0.0)

    def robust_scale(res: np.ndarray) -> np.ndarray:
        """sqrt of the Huber weights of the residuals (1 without ``huber_m``)."""
        if huber_m is None:
            return np.ones_like(res)
        return np.sqrt(np.minimum(1.0, huber_m / np.maximum(np.abs(res), 1e-12)))

    cost = np.full(f, np.inf)
    lam = np.full(f, 1e-3)
    active = np.ones(f, dtype=bool)
    diag_idx = np.arange(n_free)
    i6, i7 = int(np.nonzero(free == 6)[0][0]), int(np.nonzero(free == 7)[0][0])
    for _ in range(iterations):
        idx = np.nonzero(active)[0]
        if len(idx) == 0:
            break
        q, w, k = q_all[idx], w_all[idx], k_prior[idx]
        ci, roti, ai = c[idx], rot[idx], a[idx]
        res, v, local, la, rho, g = _sampson_batch(q, w, ci, roti, ai)
        s = robust_scale(res)  # the weights stay fixed through this step's trial, so costs compare
        res = res * s
        cost[idx] = (res * res).sum(axis=1) + prior_residual(log_a[idx], k)[0] ** 2
        u_a = la / rho[..., None]
        scale = (s * w / g)[..., None]
        jac = np.empty(q.shape[:2] + (9,))
        jac[..., 0:3] = -(u_a @ roti.transpose(0, 2, 1))
        jac[..., 3:6] = np.cross(u_a, v)
        jac[..., 6:9] = -(local * local) / rho[..., None]
        jac *= scale
        if hanging:
            jac = jac[..., free]
        jt = jac.transpose(0, 2, 1)
        h = jt @ jac
        grad = (jt @ res[..., None])[..., 0]
        r_prior, d_prior = prior_residual(log_a[idx], k)
        h[:, i6, i6] += d_prior * d_prior
        h[:, i7, i7] += d_prior * d_prior
        h[:, i6, i7] -= d_prior * d_prior
        h[:, i7, i6] -= d_prior * d_prior
        grad[:, i6] += d_prior * r_prior
        grad[:, i7] -= d_prior * r_prior
        hd = h.copy()
        hd[:, diag_idx, diag_idx] += lam[idx, None] * (h[:, diag_idx, diag_idx] + 1e-12)
        try:
            step_free = -np.linalg.solve(hd, grad[..., None])[..., 0]
        except np.linalg.LinAlgError:
            step_free = np.stack([-np.linalg.lstsq(hd[j], grad[j], rcond=None)[0] for j in range(len(idx))])
        step = np.zeros((len(idx), 9))
        step[:, free] = np.where(np.isfinite(step_free), step_free, 0.0)
        turn = np.sqrt((step[:, 3:6] ** 2).sum(axis=1))
        step[:, 3:6] *= np.minimum(1.0, 0.25 / np.maximum(turn, 1e-12))[:, None]
        np.clip(step[:, 6:9], -0.1, 0.1, out=step[:, 6:9])
        c_new = ci + step[:, :3]
        rot_new = roti @ Rotation.from_rotvec(step[:, 3:6]).as_matrix()
        log_a_new = log_a[idx] + step[:, 6:9]
        a_new = np.exp(log_a_new)
        trial, *_ = _sampson_batch(q, w, c_new, rot_new, a_new)
        trial = trial * s
        new_cost = (trial * trial).sum(axis=1) + prior_residual(log_a_new, k)[0] ** 2
        small = (np.abs(step[:, :6]).max(axis=1) < tolerance_m) & (np.abs(step[:, 6:] * a_new).max(axis=1)
                                                                   < tolerance_m)
        better = new_cost < cost[idx]
        # Converged: the step moves nothing, or it buys (or, by the model, would buy) less than 1e-4 of
        # the cost; the floor is the depth buffer's quantisation, tens of micrometres RMS.
        # The model's best achievable decrease (Gauss-Newton, undamped): g^T H^-1 g / 2.
        h_reg = h.copy()
        h_reg[:, diag_idx, diag_idx] *= 1.0 + 1e-9
        h_reg[:, diag_idx, diag_idx] += 1e-18
        try:
            predicted = 0.5 * (grad * np.linalg.solve(h_reg, grad[..., None])[..., 0]).sum(axis=1)
        except np.linalg.LinAlgError:
            predicted = np.full(len(idx), np.inf)
        converged = small | (better & (cost[idx] - new_cost < 1e-4 * cost[idx])) | (predicted < 1e-4 * cost[idx])
        acc = idx[better]
        c[acc], rot[acc], log_a[acc], a[acc], cost[acc] = (
            c_new[better], rot_new[better], log_a_new[better], a_new[better], new_cost[better])
        lam[idx] = np.where(better, np.maximum(lam[idx] / 5.0, 1e-9), lam[idx] * 10.0)
        active[idx[converged | (lam[idx] > 1e8)]] = False
    res, *_ = _sampson_batch(q_all, w_all, c, rot, a)
    inlier = (w_all > 0) & ((np.abs(res) <= 3.0 * huber_m) if huber_m is not None else True)
    rms = np.sqrt((res * res * inlier).sum(axis=1) / np.maximum(inlier.sum(axis=1), 1))
    return [EllipsoidFit(c[i] + means[i], rot[i], a[i], float(rms[i])) if np.all(np.isfinite(a[i])) and
            np.all(np.isfinite(c[i])) else None for i in range(f)]
