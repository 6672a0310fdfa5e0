"""Møller's scaled conjugate gradient (1993), batched over independent small problems.

This is the conjugate-gradient trainer MATLAB ships as ``trainscg`` (same defaults: sigma 5e-5,
lambda 5e-7, restart every P epochs, and its ``min_grad`` stop: a problem whose gradient norm falls
below 1e-6 is finished). It needs no line search, which lets many networks — every leave-one-out fold
times every initialisation — train in lock-step as one array program. Each problem has its own
scalars (step, scale, success flag); branches become ``numpy.where``. Finished problems leave the
working arrays, so the epochs that remain cost only what is still training.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

LossGrad = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""(theta (b, P), problems (b,) indices into the batch) -> (loss (b,), gradient (b, P))."""

SIGMA = 5e-5
LAMBDA = 5e-7
MIN_GRAD = 1e-6
"""trainscg's default ``min_grad``: training of a problem stops when its gradient norm is below this."""


def minimise(loss_grad: LossGrad, theta0: np.ndarray, checkpoints: Sequence[int],
             min_grad: float = MIN_GRAD) -> dict[int, np.ndarray]:
    """Run SCG for ``max(checkpoints)`` epochs on B problems at once; return theta (B, P) at each checkpoint.

    An epoch is one pass of Møller's loop (a successful or a rejected step). A problem stops at the
    start of the first epoch where its gradient norm is below ``min_grad`` (0: never; a vanished
    gradient always stops it) and keeps those parameters at every later checkpoint.
    """
    wanted = sorted(set(int(c) for c in checkpoints))
    if not wanted or wanted[0] < 0:
        raise ValueError("checkpoints must be non-negative epoch counts")
    w = np.array(theta0, dtype=np.float64)
    final = w.copy()  # parameters of every problem; rows of still-active problems are stale
    active = np.arange(len(w))
    n_params = w.shape[1]
    e, g = loss_grad(w, active)
    r = -g
    p = r.copy()
    lam = np.full(len(w), LAMBDA)
    lam_bar = np.zeros(len(w))
    success = np.ones(len(w), dtype=bool)
    delta = np.zeros(len(w))
    tiny = np.finfo(np.float64).tiny
    stop_below = max(float(min_grad), 0.0) ** 2
    saved: dict[int, np.ndarray] = {}

    def snapshot() -> np.ndarray:
        out = final.copy()
        out[active] = w
        return out

    if wanted[0] == 0:
        saved[0] = w.copy()
    for epoch in range(1, wanted[-1] + 1):
        stop = np.einsum("bp,bp->b", g, g) <= stop_below
        if stop.any():  # finished problems leave the working arrays
            final[active[stop]] = w[stop]
            keep = ~stop
            active = active[keep]
            w, e, g, r, p = w[keep], e[keep], g[keep], r[keep], p[keep]
            lam, lam_bar, success, delta = lam[keep], lam_bar[keep], success[keep], delta[keep]
            if not len(active):
                for c in wanted:
                    saved.setdefault(c, final.copy())
                break
        p2 = np.einsum("bp,bp->b", p, p)
        moving = p2 > tiny
        p2 = np.where(moving, p2, 1.0)
        # second-order information along p, only where the last step succeeded
        sig = SIGMA / np.sqrt(p2)
        _, g_probe = loss_grad(w + sig[:, None] * p, active)
        s = (g_probe - g) / sig[:, None]
        delta = np.where(success, np.einsum("bp,bp->b", p, s), delta)
        delta = delta + (lam - lam_bar) * p2
        neg = delta <= 0
        lam_bar = np.where(neg, 2.0 * (lam - delta / p2), lam_bar)
        delta = np.where(neg, -delta + lam * p2, delta)
        lam = np.where(neg, lam_bar, lam)
        mu = np.einsum("bp,bp->b", p, r)
        alpha = np.where(moving, mu / delta, 0.0)
        w_try = w + alpha[:, None] * p
        e_try, g_try = loss_grad(w_try, active)
        with np.errstate(divide="ignore", invalid="ignore"):
            comparison = np.where(moving & (mu != 0), 2.0 * delta * (e - e_try) / (mu * mu), -1.0)
        ok = comparison >= 0
        r_new = -g_try
        if epoch % n_params == 0:
            p_new = r_new
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                beta = np.where(mu != 0, (np.einsum("bp,bp->b", r_new, r_new)
                                          - np.einsum("bp,bp->b", r_new, r)) / mu, 0.0)
            p_new = r_new + beta[:, None] * p
        w = np.where(ok[:, None], w_try, w)
        e = np.where(ok, e_try, e)
        g = np.where(ok[:, None], g_try, g)
        r = np.where(ok[:, None], r_new, r)
        p = np.where(ok[:, None], p_new, p)
        lam_bar = np.where(ok, 0.0, lam)
        success = ok
        lam = np.where(ok & (comparison >= 0.75), 0.25 * lam, lam)
        lam = np.where(comparison < 0.25, lam + delta * (1.0 - comparison) / p2, lam)
        lam = np.minimum(lam, 1e100)
        if epoch in wanted:
            saved[epoch] = snapshot()
    return saved
