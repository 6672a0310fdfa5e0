"""Back-propagation network as the paper describes it: k inputs, 7 tanh hidden neurons, one linear output,
trained by a conjugate-gradient method: Møller's scaled conjugate gradient (:mod:`strategy.scg`, MATLAB's
``trainscg``) with analytic gradients, batched so that every leave-one-out fold trains at once.

Inputs are scaled to [-1, 1] by each attribute's known range and the target configuration 1..6 to
[-1, 1] (MATLAB's ``mapminmax`` convention); the output is mapped back and rounded to a configuration,
as in the paper's Table 3. The initial weights follow Nguyen & Widrow (1990), MATLAB's ``initnw``,
drawn from a ``numpy.random.Generator`` passed in. Two hyper-parameters are chosen by leave-one-out
(:func:`select`): the number of random initialisations tried (the one with the lowest training error
is kept) and the number of SCG epochs (the stopping rule).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from strategy import scg
from strategy.loo import LooResult, best
from strategy.rbf import round_to_configuration

HIDDEN = 7
RESTART_GRID: tuple[int, ...] = (1, 3, 10)
ITERATION_GRID: tuple[int, ...] = (25, 50, 100, 200, 400, 800)
_Y_MID, _Y_HALF = 3.5, 2.5  # configurations 1..6 <-> [-1, 1]


def n_parameters(k: int) -> int:
    return HIDDEN * (k + 2) + 1


def _unpack(theta: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Split (B, P) parameter rows into w1 (B, H, k), b1 (B, H), w2 (B, H), b2 (B,)."""
    w1 = theta[:, : HIDDEN * k].reshape(-1, HIDDEN, k)
    b1 = theta[:, HIDDEN * k: HIDDEN * (k + 1)]
    w2 = theta[:, HIDDEN * (k + 1): HIDDEN * (k + 2)]
    return w1, b1, w2, theta[:, -1]


def _forward(theta: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hidden activations (B, H, n) and outputs (B, n) of B networks on the same scaled inputs (n, k).

    The B networks' first layers are one (B H, k) x (k, n) product, not B small ones.
    """
    w1, b1, w2, b2 = _unpack(theta, x.shape[1])
    h = _tanh((w1.reshape(-1, x.shape[1]) @ x.T).reshape(len(theta), HIDDEN, len(x)) + b1[:, :, None])
    return h, np.matmul(w2[:, None, :], h)[:, 0, :] + b2[:, None]


def _tanh(z: np.ndarray) -> np.ndarray:
    """tanh via exp (4x faster than numpy's tanh here; equal to it within 1e-15)."""
    with np.errstate(over="ignore"):
        return 1.0 - 2.0 / (np.exp(2.0 * z) + 1.0)


def loss_and_gradient(x: np.ndarray, t: np.ndarray, weight: np.ndarray):
    """Half the weighted mean squared error of B networks and its exact gradient.

    ``weight`` (B, n) is 1 for a row in problem b's training set and 0 for its held-out row; the
    returned function takes the parameters of the problems ``rows`` (indices into B), as
    :func:`strategy.scg.minimise` passes them.
    """
    norm_all = weight / weight.sum(axis=1, keepdims=True)

    def loss_grad(theta: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        norm = norm_all[rows]
        h, out = _forward(theta, x)
        err = out - t[None, :]
        g_out = norm * err  # (b, n)
        w2 = _unpack(theta, x.shape[1])[2]
        g_pre = (g_out[:, None, :] * w2[:, :, None]) * (1.0 - h * h)  # (b, H, n)
        grad = np.concatenate([
            (g_pre.reshape(-1, len(x)) @ x).reshape(len(theta), -1),
            g_pre.sum(axis=2),
            np.matmul(h, g_out[:, :, None])[:, :, 0],
            g_out.sum(axis=1, keepdims=True),
        ], axis=1)
        return 0.5 * np.einsum("bn,bn->b", norm, err * err), grad

    return loss_grad


def nguyen_widrow(k: int, rng: np.random.Generator) -> np.ndarray:
    """Initial parameters: hidden rows of norm 0.7 H^(1/k), biases spread over the active region."""
    beta = 0.7 * HIDDEN ** (1.0 / k)
    w1 = rng.uniform(-1.0, 1.0, size=(HIDDEN, k))
    w1 *= beta / np.linalg.norm(w1, axis=1, keepdims=True)
    b1 = beta * np.linspace(-1.0, 1.0, HIDDEN) * np.sign(w1[:, 0])
    w2 = rng.uniform(-0.5, 0.5, size=HIDDEN)
    b2 = rng.uniform(-0.5, 0.5)
    return np.concatenate([w1.ravel(), b1, w2, [b2]])


@dataclass(frozen=True)
class BPNetwork:
    """A trained k-7-1 tanh network with its input scaling."""

    theta: np.ndarray
    input_low: np.ndarray
    input_high: np.ndarray
    restarts: int
    iterations: int

    def __post_init__(self) -> None:
        for name in ("theta", "input_low", "input_high"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        if self.theta.shape != (n_parameters(len(self.input_low)),):
            raise ValueError("BP parameter vector has the wrong length for its inputs")

    def _scale(self, x: np.ndarray) -> np.ndarray:
        return 2.0 * (x - self.input_low) / (self.input_high - self.input_low) - 1.0

    def value(self, x: np.ndarray) -> np.ndarray | float:
        """The real-valued output in configuration units; ``x`` is (k,) or (m, k)."""
        x = np.asarray(x, dtype=np.float64)
        out = _forward(self.theta[None, :], self._scale(np.atleast_2d(x)))[1][0] * _Y_HALF + _Y_MID
        return float(out[0]) if x.ndim == 1 else out

    def predict(self, x: np.ndarray) -> np.ndarray | int:
        r = round_to_configuration(self.value(x))
        return int(r) if np.ndim(r) == 0 else r

    def to_dict(self) -> dict:
        return {"restarts": self.restarts, "iterations": self.iterations, "theta": self.theta.tolist(),
                "input_low": self.input_low.tolist(), "input_high": self.input_high.tolist()}

    @classmethod
    def from_dict(cls, doc: dict) -> BPNetwork:
        return cls(np.asarray(doc["theta"], dtype=np.float64), np.asarray(doc["input_low"], dtype=np.float64),
                   np.asarray(doc["input_high"], dtype=np.float64), int(doc["restarts"]), int(doc["iterations"]))


def _initialisations(k: int, restarts: int, seed: int) -> np.ndarray:
    """The same ``restarts`` starting points (restarts, P) for every fold and the final fit, from one seed."""
    rng = np.random.default_rng(seed)
    return np.stack([nguyen_widrow(k, rng) for _ in range(restarts)])


def _train_all(xs: np.ndarray, t: np.ndarray, inits: np.ndarray, epochs: Sequence[int]):
    """Train every (fold, initialisation) pair at once; fold n is the full table.

    Returns theta (n + 1, restarts, P) and the training loss (n + 1, restarts) at each epoch count.
    """
    n = len(t)
    weight = np.ones((n + 1, n))
    weight[np.arange(n), np.arange(n)] = 0.0  # fold i leaves row i out
    weight = np.repeat(weight, len(inits), axis=0)
    theta0 = np.tile(inits, (n + 1, 1))
    loss_grad = loss_and_gradient(xs, t, weight)
    out = {}
    everyone = np.arange(len(theta0))
    for epoch, theta in scg.minimise(loss_grad, theta0, epochs).items():
        loss, _ = loss_grad(theta, everyone)
        out[epoch] = (theta.reshape(n + 1, len(inits), -1), loss.reshape(n + 1, len(inits)))
    return out


def _best_of(theta: np.ndarray, loss: np.ndarray, restarts: int) -> np.ndarray:
    """Per fold, the parameters of the lowest-loss run among the first ``restarts`` initialisations."""
    pick = np.argmin(loss[:, :restarts], axis=1)
    return theta[np.arange(len(theta)), pick]


def fit(x: np.ndarray, y: np.ndarray, input_low: np.ndarray, input_high: np.ndarray, restarts: int,
        iterations: int, seed: int) -> BPNetwork:
    """Train ``restarts`` initialisations for ``iterations`` SCG epochs; keep the lowest training error."""
    proto = BPNetwork(np.zeros(n_parameters(len(input_low))), input_low, input_high, restarts, iterations)
    xs = proto._scale(np.asarray(x, dtype=np.float64))
    t = (np.asarray(y, dtype=np.float64) - _Y_MID) / _Y_HALF
    inits = _initialisations(xs.shape[1], restarts, seed)
    loss_grad = loss_and_gradient(xs, t, np.ones((restarts, len(t))))
    theta = scg.minimise(loss_grad, inits, [iterations])[iterations]
    loss, _ = loss_grad(theta, np.arange(restarts))
    return BPNetwork(theta[int(np.argmin(loss))], input_low, input_high, restarts, iterations)


def select(x: np.ndarray, y: np.ndarray, input_low: np.ndarray, input_high: np.ndarray, seed: int,
           restarts_grid: Sequence[int] = RESTART_GRID,
           iteration_grid: Sequence[int] = ITERATION_GRID) -> tuple[BPNetwork, tuple[LooResult, ...]]:
    """Choose (restarts, iterations) by leave-one-out; exact ties go to the cheaper setting.

    All folds and initialisations train together; every epoch count is read off that one run.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.int64)
    n = len(y)
    proto = BPNetwork(np.zeros(n_parameters(x.shape[1])), input_low, input_high, 1, 1)
    xs = proto._scale(x)
    t = (y - _Y_MID) / _Y_HALF
    inits = _initialisations(xs.shape[1], max(restarts_grid), seed)
    runs = _train_all(xs, t, inits, iteration_grid)
    rows = np.arange(n)
    results: list[LooResult] = []
    for restarts in restarts_grid:
        for iterations in iteration_grid:
            theta = _best_of(*runs[iterations], restarts)  # (n + 1, P)
            _, out = _forward(theta, xs)  # (n + 1, n)
            values = out[rows, rows] * _Y_HALF + _Y_MID
            fitted = out[n] * _Y_HALF + _Y_MID
            pred = round_to_configuration(values)
            results.append(LooResult(
                {"restarts": restarts, "iterations": iterations}, int(np.sum(pred == y)), n,
                int(np.sum(round_to_configuration(fitted) == y)), -float(np.mean((values - y) ** 2)),
                tuple(int(p) for p in pred), prefer=-(restarts * iterations)))
    chosen = best(results)
    return fit(x, y, input_low, input_high, chosen.params["restarts"], chosen.params["iterations"],
               seed), tuple(results)
