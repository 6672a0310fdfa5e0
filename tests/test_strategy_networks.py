"""BP, RBF and PNN: behaviour, brute-force cross-checks, leave-one-out selection and determinism."""

from __future__ import annotations

import numpy as np
import pytest

from strategy import bp, pnn, rbf, scg
from strategy.roughsets import analyse
from strategy.tables import load_table, shipped_table_path

REDUCED = analyse(load_table(shipped_table_path("table1_decision_scheme"))).reduced
X = REDUCED.values.astype(float)
Y = REDUCED.decisions


def test_pnn_log_scores_match_a_direct_parzen_sum():
    net = pnn.PNN(X, Y, 0.7)
    rng = np.random.default_rng(1)
    for x in rng.uniform(0, 2, size=(20, 4)):
        direct = [np.log(sum(np.exp(-np.sum((x - X[i]) ** 2) / (2 * 0.7**2)) for i in np.flatnonzero(Y == c)))
                  for c in net.classes]
        assert np.allclose(net.log_scores(x), direct, rtol=1e-12, atol=1e-12)
        assert np.allclose(net.log_scores(x[None, :])[0], direct)
    assert np.allclose(net.posteriors(X).sum(axis=1), 1.0)


def test_pnn_far_classes_keep_finite_ordered_scores():
    net = pnn.PNN(X, Y, 0.01)  # direct sums underflow to exactly zero here
    scores = net.log_scores(np.array([1.0, 1.0, 1.0, 1.0]))
    assert np.all(np.isfinite(scores)) and len(set(scores.tolist())) > 1


def test_pnn_loo_matches_refitting_without_each_row():
    sigma = 0.5
    result = pnn.loo_sigma(X, Y, sigma)
    for i in range(len(Y)):
        keep = np.arange(len(Y)) != i
        assert result.predictions[i] == pnn.PNN(X[keep], Y[keep], sigma).predict(X[i])


def test_newrb_stops_at_the_goal_and_interpolates_with_goal_zero():
    steps = rbf.grow(X, Y, 1.0)
    assert len(steps) == len(Y)
    mses = [s.mse for s in steps]
    assert all(b <= a + 1e-9 for a, b in zip(mses[:-1], mses[1:], strict=True))  # adding a unit never hurts the fit
    net = rbf.fit(X, Y, 1.0, goal=0.2)
    assert net.centres.shape[0] < len(Y)
    assert np.mean((net.value(X) - Y) ** 2) < 0.2
    exact = rbf.fit(X, Y, 0.75, goal=0.0)
    assert np.allclose(exact.value(X), Y, atol=1e-6)


def test_newrb_growth_mse_is_the_least_squares_fit_of_each_step():
    for spread in (0.25, 1.0, 4.0):  # 4.0: nearly collinear units, the basis must not break
        for s in rbf.grow(X, Y, spread):
            hidden = rbf.design_matrix(X, X[list(s.used)], spread)
            weights, bias = rbf.output_layer(X, Y, s.used, spread)
            assert s.mse == pytest.approx(np.mean((Y - hidden @ weights - bias) ** 2), abs=1e-9)


def test_rbf_loo_matches_refitting_without_each_row():
    _, results = rbf.select(X, Y, spreads=(0.75, 2.0), goals=(0.0, 0.1))
    for r in results:
        refit = [rbf.fit(np.delete(X, i, axis=0), np.delete(Y, i), r.params["spread"], r.params["goal"]).predict(X[i])
                 for i in range(len(Y))]
        assert list(r.predictions) == refit, r.params


def test_scg_minimises_a_quadratic_batch():
    a = np.array([[3.0, 1.0], [1.0, 2.0]])

    def loss_grad(theta, rows):
        return 0.5 * np.einsum("bi,ij,bj->b", theta, a, theta), theta @ a

    start = np.array([[1.0, -2.0], [5.0, 4.0]])
    exact = scg.minimise(loss_grad, start, [2, 30], min_grad=0.0)
    assert np.allclose(exact[30], 0.0, atol=1e-8)
    # trainscg's min_grad stop: each problem stops once its gradient is below 1e-6, and stays there
    stopped = scg.minimise(loss_grad, start, [30, 60])
    g = stopped[30] @ a
    assert np.all(np.linalg.norm(g, axis=1) < scg.MIN_GRAD) and np.array_equal(stopped[30], stopped[60])
    assert np.all(np.linalg.norm(start @ a, axis=1) > scg.MIN_GRAD)


def test_scg_stopped_problems_leave_the_others_untouched():
    a = np.array([[3.0, 1.0], [1.0, 2.0]])

    def loss_grad(theta, rows):
        scale = np.array([1.0, 1e-3, 10.0])[rows, None]  # problem 1 is nearly flat: it stops first
        return 0.5 * np.einsum("bi,ij,bj->b", theta, a, theta) * scale[:, 0], scale * (theta @ a)

    start = np.array([[1.0, -2.0], [1e-3, 1e-3], [5.0, 4.0]])
    together = scg.minimise(loss_grad, start, [1, 5, 40])
    for i in range(3):
        alone = scg.minimise(lambda th, rows, i=i: loss_grad(th, np.full(len(th), i)), start[i:i + 1], [1, 5, 40])
        for epoch in (1, 5, 40):
            assert np.array_equal(together[epoch][i], alone[epoch][0]), (i, epoch)


def test_bp_gradient_matches_finite_differences():
    rng = np.random.default_rng(0)
    xs = rng.uniform(-1, 1, (10, 4))
    t = rng.uniform(-1, 1, 10)
    theta = rng.normal(size=(1, bp.n_parameters(4)))
    lg = bp.loss_and_gradient(xs, t, np.ones((1, 10)))
    rows = np.arange(1)
    _, g = lg(theta, rows)
    eps = 1e-6
    num = np.array([(lg(theta + eps * e, rows)[0] - lg(theta - eps * e, rows)[0])[0] / (2 * eps)
                    for e in np.eye(theta.shape[1])[:, None, :]])
    assert np.allclose(g[0], num, atol=1e-7)


def test_bp_fits_the_training_table_and_is_deterministic():
    lo, hi = np.zeros(4), np.array([2.0, 2.0, 2.0, 1.0])
    a = bp.fit(X, Y, lo, hi, restarts=3, iterations=200, seed=5)
    b = bp.fit(X, Y, lo, hi, restarts=3, iterations=200, seed=5)
    assert np.array_equal(a.theta, b.theta)
    assert np.mean(a.predict(X) == Y) >= 0.9
    assert rbf.round_to_configuration(np.array([0.2, 1.49, 1.5, 6.7])).tolist() == [1, 1, 2, 6]


@pytest.mark.parametrize("net", ["pnn", "rbf"])
def test_selected_networks_beat_chance_in_leave_one_out(net):
    if net == "pnn":
        _, results = pnn.select_sigma(X, Y)
    else:
        _, results = rbf.select(X, Y, spreads=(0.5, 0.75, 1.0), goals=(0.0, 0.1))
    best = max(results, key=lambda r: r.key())
    chance = max(np.bincount(Y)) / len(Y)  # always answering the most common configuration
    assert best.fit_correct == len(Y)
    assert best.accuracy > chance


def test_shipped_model_bp_reproduces_its_table_and_beats_chance_in_leave_one_out():
    """BP's leave-one-out depends on its random initialisation (8-13 of 29 over seeds 0-3); the shipped one."""
    from strategy import model_io

    sel = model_io.load().selection["bp"]
    chance = max(np.bincount(Y)) / len(Y)
    assert sel["fit_correct"] == len(Y) and sel["loo_accuracy"] > chance
