"""Probabilistic neural network (Specht 1990): one Gaussian Parzen kernel per training pattern.

The score of class c at x is  S_c(x) = sum_{i in c} exp(-|x - x_i|^2 / (2 sigma^2)),  which is
N * P(c) * f_c(x) with class priors n_c / N and Parzen densities f_c (the constant (2 pi sigma^2)^(-k/2)
cancels in the posteriors). Scores are kept in log space so that a far class still gets a finite,
comparable score instead of an underflowed zero; the ranking of all classes uses these log scores.
The one hyper-parameter, sigma, is chosen by leave-one-out on the training table (:func:`select_sigma`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strategy.loo import LooResult, best

SIGMA_GRID: tuple[float, ...] = tuple(float(s) for s in np.round(np.geomspace(0.05, 3.0, 41), 4))
"""Candidate kernel widths, in units of the discrete attribute values."""


def _class_log_scores(log_kernel: np.ndarray, onehot: np.ndarray) -> np.ndarray:
    """log sum_{i in c} exp(log_kernel[..., i]) per class c, stable even when a class is far away.

    ``log_kernel`` is (m, n) (``-inf`` allowed), ``onehot`` (n, C) booleans; returns (m, C).
    """
    masked = np.where(onehot[None, :, :], log_kernel[:, :, None], -np.inf)  # (m, n, C)
    top = masked.max(axis=1)  # (m, C)
    safe_top = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.exp(masked - safe_top[:, None, :]).sum(axis=1)) + safe_top


@dataclass(frozen=True)
class PNN:
    """A trained PNN: the patterns themselves, their classes and the kernel width."""

    patterns: np.ndarray
    """float64 (n, k) training attribute vectors."""
    labels: np.ndarray
    """int64 (n,) configurations of the patterns."""
    sigma: float
    classes: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        patterns = np.ascontiguousarray(self.patterns, dtype=np.float64)
        labels = np.asarray(self.labels, dtype=np.int64)
        if patterns.ndim != 2 or labels.shape != (patterns.shape[0],) or len(labels) == 0:
            raise ValueError("PNN needs (n, k) patterns and n labels, n >= 1")
        if not (np.isfinite(self.sigma) and self.sigma > 0):
            raise ValueError(f"PNN sigma must be finite and > 0, got {self.sigma}")
        classes = tuple(int(c) for c in np.unique(labels))
        object.__setattr__(self, "patterns", patterns)
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "classes", classes)
        object.__setattr__(self, "_onehot", labels[:, None] == np.asarray(classes)[None, :])
        object.__setattr__(self, "_half_inv_var", 0.5 / self.sigma**2)
        object.__setattr__(self, "_sq_norms", np.einsum("ij,ij->i", patterns, patterns))
        # the single-object fast path: patterns grouped by class, per-class reductions with reduceat
        order = np.argsort(labels, kind="stable")
        counts = np.bincount(np.searchsorted(classes, labels[order]), minlength=len(classes))
        object.__setattr__(self, "_sorted", patterns[order])
        object.__setattr__(self, "_starts", np.concatenate([[0], np.cumsum(counts)[:-1]]))
        object.__setattr__(self, "_counts", counts)

    def log_scores(self, x: np.ndarray) -> np.ndarray:
        """log S_c for each class in ``classes``; ``x`` is (k,) or (m, k); returns (C,) or (m, C)."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim == 1:
            diff = self._sorted - x
            e = -self._half_inv_var * np.einsum("ij,ij->i", diff, diff)
            top = np.maximum.reduceat(e, self._starts)
            return np.log(np.add.reduceat(np.exp(e - np.repeat(top, self._counts)), self._starts)) + top
        single = False
        x2 = x
        d2 = np.einsum("ij,ij->i", x2, x2)[:, None] - 2.0 * x2 @ self.patterns.T + self._sq_norms[None, :]
        scores = _class_log_scores(-self._half_inv_var * np.maximum(d2, 0.0), self._onehot)
        return scores[0] if single else scores

    def posteriors(self, x: np.ndarray) -> np.ndarray:
        """P(c | x) for each class in ``classes`` (rows sum to 1)."""
        s = self.log_scores(x)
        s = s - s.max(axis=-1, keepdims=True)
        p = np.exp(s)
        return p / p.sum(axis=-1, keepdims=True)

    def predict(self, x: np.ndarray) -> np.ndarray | int:
        """The most probable configuration (lowest number on an exact tie)."""
        s = self.log_scores(x)
        idx = np.argmax(s, axis=-1)
        classes = np.asarray(self.classes)
        return int(classes[idx]) if np.ndim(idx) == 0 else classes[idx]

    def to_dict(self) -> dict:
        return {"sigma": self.sigma, "patterns": self.patterns.tolist(), "labels": self.labels.tolist()}

    @classmethod
    def from_dict(cls, doc: dict) -> PNN:
        return cls(np.asarray(doc["patterns"], dtype=np.float64), np.asarray(doc["labels"], dtype=np.int64),
                   float(doc["sigma"]))


def loo_sigma(patterns: np.ndarray, labels: np.ndarray, sigma: float) -> LooResult:
    """Leave-one-out of a PNN with width ``sigma`` in closed form (the kernel matrix without its diagonal).

    A held-out pattern whose class has no other pattern cannot be right; it scores log(1e-12).
    """
    x = np.asarray(patterns, dtype=np.float64)
    y = np.asarray(labels, dtype=np.int64)
    classes = np.unique(y)
    onehot = y[:, None] == classes[None, :]
    d2 = ((x[:, None, :] - x[None, :, :]) ** 2).sum(axis=-1)
    log_k = -d2 / (2.0 * sigma**2)
    np.fill_diagonal(log_k, -np.inf)
    scores = _class_log_scores(log_k, onehot)  # (n, C)
    pred = classes[np.argmax(scores, axis=1)]
    top = scores.max(axis=1, keepdims=True)
    log_post = scores - top - np.log(np.exp(scores - top).sum(axis=1, keepdims=True))
    true_log_post = np.maximum(log_post[np.arange(len(y)), np.searchsorted(classes, y)], np.log(1e-12))
    fit = PNN(x, y, sigma).predict(x)
    return LooResult({"sigma": sigma}, int(np.sum(pred == y)), len(y), int(np.sum(fit == y)),
                     float(true_log_post.mean()), tuple(int(p) for p in pred), prefer=sigma)


def select_sigma(patterns: np.ndarray, labels: np.ndarray,
                 grid: tuple[float, ...] = SIGMA_GRID) -> tuple[float, tuple[LooResult, ...]]:
    """The sigma ranked best by :func:`strategy.loo.best`; exact ties go to the wider (smoother) kernel."""
    results = tuple(loo_sigma(patterns, labels, s) for s in grid)
    return float(best(results).params["sigma"]), results
