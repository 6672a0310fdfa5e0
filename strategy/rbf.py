"""Radial-basis network grown one Gaussian unit at a time, with MATLAB ``newrb`` semantics.

``newrb(P, T, goal, spread)`` starts with no hidden unit and repeats until the training mean-squared
error is below ``goal`` (or every training vector is a centre): among the training vectors not yet
used, add the one whose (orthogonalised) radial-basis response explains most of the target — the
orthogonal least-squares forward selection of Chen, Cowan & Grant (1991) as coded in MATLAB's
``designrb`` — then re-solve the linear output layer (weights and bias) by least squares. A unit's
response is ``exp(-(b |x - c|)^2)`` with ``b = sqrt(ln 2) / spread``, so it is 0.5 at distance
``spread``. The output is one real number per object, rounded to the nearest configuration as in the
paper's Table 3. ``spread`` and ``goal`` are chosen by leave-one-out (:func:`select`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from strategy.loo import LooResult, best
from strategy.tables import CONFIGURATIONS

SPREAD_GRID: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0)
"""Candidate spreads, in units of the discrete attribute values."""
GOAL_GRID: tuple[float, ...] = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5)
"""Candidate mean-squared-error goals, in configuration numbers squared."""
_B_AT_UNIT_SPREAD = float(np.sqrt(np.log(2.0)))


def round_to_configuration(value: np.ndarray) -> np.ndarray:
    """Nearest configuration 1..6 to a network's real-valued output (halves round up, like the paper)."""
    return np.clip(np.floor(np.asarray(value, dtype=np.float64) + 0.5), CONFIGURATIONS[0],
                   CONFIGURATIONS[-1]).astype(np.int64)


def design_matrix(x: np.ndarray, centres: np.ndarray, spread: float) -> np.ndarray:
    """The hidden layer's response: row i, column j is the unit centred on ``centres[j]`` at ``x[i]``."""
    d = np.sqrt(np.maximum(((x[:, None, :] - centres[None, :, :]) ** 2).sum(axis=-1), 0.0))
    return np.exp(-((_B_AT_UNIT_SPREAD / spread) * d) ** 2)


def _solve_linear(hidden: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, float]:
    """Output weights and bias minimising the squared error (MATLAB ``solvelin2``), minimum-norm."""
    a = np.hstack([hidden, np.ones((hidden.shape[0], 1))])
    sol, *_ = np.linalg.lstsq(a, targets, rcond=None)
    return sol[:-1], float(sol[-1])


@dataclass(frozen=True)
class GrowthStep:
    """The network after one more unit: which training rows are centres, and its training MSE."""

    used: tuple[int, ...]
    mse: float


def grow(x: np.ndarray, y: np.ndarray, spread: float, max_units: int | None = None) -> tuple[GrowthStep, ...]:
    """Every step of newrb's forward selection on (x, y), up to ``max_units`` (default: all rows).

    A step's MSE is that of the least-squares output layer (weights and bias) on its units, read off
    an orthonormal basis of (bias, units so far) that grows by one Gram-Schmidt column per step, so
    the output layer itself is solved (:func:`output_layer`) only for the step a goal stops at.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = len(y)
    max_units = n if max_units is None else min(max_units, n)
    design = design_matrix(x, x, spread)  # column j: response of a unit centred on row j, at every row
    p = design.copy()
    dd = float(y @ y)
    left = list(range(n))
    used: list[int] = []
    steps: list[GrowthStep] = []
    basis = np.empty((n, max_units + 1))  # orthonormal columns: bias, then each unit that adds a dimension
    basis[:, 0] = 1.0 / np.sqrt(n)
    rank = 1
    residual = y - basis[:, 0] * (basis[:, 0] @ y)
    rank_tol = np.finfo(np.float64).eps * n
    for _ in range(max_units):
        pp = np.einsum("ij,ij->j", p, p)
        with np.errstate(divide="ignore", invalid="ignore"):
            err = (p.T @ y) ** 2 / (dd * pp)
        err = np.where(np.isfinite(err), err, -np.inf)
        pick = int(np.argmax(err))
        w = p[:, pick].copy()
        used.append(left.pop(pick))
        p = np.delete(p, pick, axis=1)
        ww = float(w @ w)
        if ww > 0:
            p = p - np.outer(w, (w @ p) / ww)  # orthogonalise the remaining candidates
        q = design[:, used[-1]].copy()
        scale = float(np.linalg.norm(q))
        for _ in range(2):  # classical Gram-Schmidt twice: orthogonal to working precision
            q -= basis[:, :rank] @ (basis[:, :rank].T @ q)
        norm = float(np.linalg.norm(q))
        if norm > rank_tol * max(scale, 1.0):  # a unit already in the span adds nothing
            q /= norm
            basis[:, rank] = q
            rank += 1
            residual = residual - q * (q @ residual)
        steps.append(GrowthStep(tuple(used), float(residual @ residual) / n))
    return tuple(steps)


def output_layer(x: np.ndarray, y: np.ndarray, used: Sequence[int], spread: float) -> tuple[np.ndarray, float]:
    """Least-squares output weights and bias of the units centred on rows ``used`` of ``x``."""
    x = np.asarray(x, dtype=np.float64)
    return _solve_linear(design_matrix(x, x[list(used)], spread), np.asarray(y, dtype=np.float64))


def stop_index(steps: Sequence[GrowthStep], goal: float) -> int:
    """The first step whose training MSE is below ``goal``, else the last (newrb's stopping rule)."""
    for i, s in enumerate(steps):
        if s.mse < goal:
            return i
    return len(steps) - 1


@dataclass(frozen=True)
class RBFNetwork:
    """Gaussian units at ``centres`` with one linear output (weights and bias)."""

    centres: np.ndarray
    weights: np.ndarray
    bias: float
    spread: float
    goal: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "centres", np.ascontiguousarray(self.centres, dtype=np.float64))
        object.__setattr__(self, "weights", np.asarray(self.weights, dtype=np.float64))
        if self.centres.ndim != 2 or self.weights.shape != (self.centres.shape[0],):
            raise ValueError("RBF needs (u, k) centres and u weights")

    def value(self, x: np.ndarray) -> np.ndarray | float:
        """The real-valued output; ``x`` is (k,) or (m, k)."""
        x = np.asarray(x, dtype=np.float64)
        out = design_matrix(np.atleast_2d(x), self.centres, self.spread) @ self.weights + self.bias
        return float(out[0]) if x.ndim == 1 else out

    def predict(self, x: np.ndarray) -> np.ndarray | int:
        r = round_to_configuration(self.value(x))
        return int(r) if np.ndim(r) == 0 else r

    def to_dict(self) -> dict:
        return {"spread": self.spread, "goal": self.goal, "centres": self.centres.tolist(),
                "weights": self.weights.tolist(), "bias": self.bias}

    @classmethod
    def from_dict(cls, doc: dict) -> RBFNetwork:
        return cls(np.asarray(doc["centres"], dtype=np.float64), np.asarray(doc["weights"], dtype=np.float64),
                   float(doc["bias"]), float(doc["spread"]), float(doc["goal"]))


def fit(x: np.ndarray, y: np.ndarray, spread: float, goal: float) -> RBFNetwork:
    """newrb(x, y, goal, spread)."""
    x = np.asarray(x, dtype=np.float64)
    steps = grow(x, y, spread)
    s = steps[stop_index(steps, goal)]
    weights, bias = output_layer(x, y, s.used, spread)
    return RBFNetwork(x[list(s.used)], weights, bias, spread, goal)


def _cached_layer(cache: dict, design: np.ndarray, y: np.ndarray, fold: int, step: GrowthStep,
                  rows: np.ndarray) -> tuple[np.ndarray, float]:
    """The output layer of ``step`` grown on ``rows``, solved once per (fold, step) for all goals stopping there."""
    key = (fold, len(step.used))
    if key not in cache:
        cache[key] = _solve_linear(design[np.ix_(rows, rows[list(step.used)])], y[rows].astype(np.float64))
    return cache[key]


def select(x: np.ndarray, y: np.ndarray, spreads: Sequence[float] = SPREAD_GRID,
           goals: Sequence[float] = GOAL_GRID) -> tuple[RBFNetwork, tuple[LooResult, ...]]:
    """Choose (spread, goal) by leave-one-out (see :mod:`strategy.loo`); exact ties go to fewer units.

    One growth per fold and spread serves every goal: a goal only picks where the growth stops.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.int64)
    n = len(y)
    results: list[LooResult] = []
    for spread in spreads:
        design = design_matrix(x, x, spread)  # every unit's response at every row; folds take slices
        full_steps = grow(x, y, spread)
        fold_steps = []
        for i in range(n):
            kept = np.flatnonzero(np.arange(n) != i)
            fold_steps.append((kept, grow(x[kept], y[kept], spread)))
        layers: dict[tuple[int, int], tuple[np.ndarray, float]] = {}  # (fold, units) -> output layer
        everyone = np.arange(n)
        for goal in goals:
            values = np.empty(n)
            for i, (kept, steps) in enumerate(fold_steps):
                s = steps[stop_index(steps, goal)]
                weights, bias = _cached_layer(layers, design, y, i, s, kept)
                values[i] = design[i, kept[list(s.used)]] @ weights + bias
            pred = round_to_configuration(values)
            s_full = full_steps[stop_index(full_steps, goal)]
            weights, bias = _cached_layer(layers, design, y, n, s_full, everyone)
            fit_values = design[:, list(s_full.used)] @ weights + bias
            results.append(LooResult(
                {"spread": spread, "goal": goal}, int(np.sum(pred == y)), n,
                int(np.sum(round_to_configuration(fit_values) == y)),
                -float(np.mean((values - y) ** 2)), tuple(int(p) for p in pred),
                prefer=-len(s_full.used)))
    chosen = best(results)
    return fit(x, y, chosen.params["spread"], chosen.params["goal"]), tuple(results)
