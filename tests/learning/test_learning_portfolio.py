"""The portfolio experiment against an independently computed optimum (SLSQP on the simplex)."""

import time

import numpy as np
import pytest
from scipy.optimize import minimize

from birdie.learning.experiments import portfolio

#: The issue's goals: relative gap to the optimum for each γ, and L1 distance for γ ≤ 1.
GAP_GOALS = {0.1: 0.005, 1.0: 0.005, 5.0: 0.01, 10.0: 0.02}
L1_GOAL = 0.2
BEST = portfolio.BEST_METHOD


def qp_optimum(gamma):
    """argmax μᵀx − (γ/2) xᵀΣx subject to x ≥ 0, Σx = 1, by SLSQP (independent of the module)."""
    mu = np.linspace(4.0, 0.5, 30)
    sigma2 = np.linspace(2.0, 0.01, 30) ** 2
    result = minimize(
        lambda x: -(mu @ x - 0.5 * gamma * x @ (sigma2 * x)),
        np.full(30, 1 / 30),
        jac=lambda x: -(mu - gamma * sigma2 * x),
        bounds=[(0.0, 1.0)] * 30,
        constraints=[{"type": "eq", "fun": lambda x: x.sum() - 1.0, "jac": lambda x: np.ones(30)}],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 1000},
    )
    assert result.success
    return result.x, -result.fun


@pytest.mark.parametrize("gamma", portfolio.GAMMAS)
def test_water_filling_optimum_equals_the_qp_solution(gamma):
    """The module's KKT water-filling optimum matches SLSQP's in weights (1e-5) and value (1e-9 relative)."""
    x_qp, value_qp = qp_optimum(gamma)
    problem = portfolio.PortfolioProblem.paper()
    x = problem.optimum(gamma)
    np.testing.assert_allclose(x, x_qp, atol=1e-5)
    assert problem.risk(x, gamma) == pytest.approx(value_qp, rel=1e-9)
    assert problem.risk(x, gamma) >= problem.risk(np.eye(30)[0], gamma)


@pytest.mark.parametrize("common", [False, True])
def test_sampled_returns_have_the_portfolio_mean_and_variance(common):
    """R ~ N(μᵀx, xᵀΣx) for x = softmax(θ), with independent or common scenarios: 2·10⁵ draws match both moments."""
    problem = portfolio.PortfolioProblem.paper()
    theta = np.random.default_rng(0).normal(size=(2, 30))
    x = portfolio.softmax(theta)
    r = problem.sample_returns(theta, 200_000, np.random.default_rng(1), common=common)
    for i in range(2):
        assert r[i].mean() == pytest.approx(
            x[i] @ problem.means, abs=4 * r[i].std() / np.sqrt(r.shape[1])
        )
        assert r[i].var() == pytest.approx((x[i] * x[i]) @ problem.stds**2, rel=0.01)
    exact = (x[0] * x[1]) @ problem.stds**2 if common else 0.0
    assert np.cov(r)[0, 1] == pytest.approx(exact, abs=0.01)


def test_best_method_meets_the_goals_on_two_seeds():
    """npg-separated at the full per-trial budget, 2 seeds: gaps within the goals for every γ, L1 ≤ 0.2 for γ ≤ 1."""
    for gamma in portfolio.GAMMAS:
        x_qp, value_qp = qp_optimum(gamma)
        for seed in (0, 1):
            trial = portfolio.run_trial(
                gamma=gamma, method=BEST, seed=seed, iterations=portfolio.DEFAULT_ITERATIONS
            )
            gap = (value_qp - trial["objective"]) / value_qp
            assert gap < GAP_GOALS[gamma], (gamma, seed, gap)
            if gamma <= 1.0:
                assert np.abs(np.array(trial["weights"]) - x_qp).sum() < L1_GOAL, (gamma, seed)


def test_higher_risk_aversion_learns_lower_variance_portfolios():
    """The paper's trend: the learned portfolio's mean and variance both fall as γ grows (short run)."""
    trials = [
        portfolio.run_trial(gamma=g, method=BEST, seed=0, iterations=300) for g in portfolio.GAMMAS
    ]
    variances = [t["variance"] for t in trials]
    means = [t["mean_return"] for t in trials]
    assert all(np.diff(variances) < 0) and all(np.diff(means) < 0)


@pytest.mark.slow
def test_full_portfolio_experiment_meets_the_goals_and_time(tmp_path):
    """Full run (4 γ × 10 seeds, best method): within the goals on average; its trials' CPU time fits 20 s on 2 cores."""
    start = time.perf_counter()
    data = portfolio.run(tmp_path, seeds=10, jobs=2, methods=(BEST,), progress=False)
    elapsed = time.perf_counter() - start
    for entry in data["results"]:
        _, value_qp = qp_optimum(entry["gamma"])
        gap = (value_qp - entry["objective"]["mean"]) / value_qp
        assert gap < GAP_GOALS[entry["gamma"]]
        if entry["gamma"] <= 1.0:
            assert entry["l1_to_optimum"]["mean"] < L1_GOAL
    assert (tmp_path / "portfolio.json").exists() and (tmp_path / "portfolio.png").exists()
    # wall time depends on what else shares the two cores; the trials' own CPU time does not
    assert data["trial_cpu_s"] / 2 < 20.0
    assert elapsed < 120.0
