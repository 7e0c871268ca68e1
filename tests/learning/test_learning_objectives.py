"""Entropic risk, its weights and the risk-sensitive gradient weights (birdie.learning.objectives)."""

import math

import numpy as np
import pytest

from birdie.learning import objectives
from birdie.learning.errors import InvalidParameterError, InvalidReturnsError


def _returns(n=2000, seed=0):
    return np.random.default_rng(seed).normal(1.0, 0.7, n)


def test_gamma_zero_is_the_mean_and_the_limit_of_small_gamma():
    """γ = 0 gives the sample mean, and |γ| = 1e-9 agrees with it to 1e-9 (no 1/γ blow-up)."""
    r = _returns()
    assert objectives.entropic_risk(r, 0.0) == pytest.approx(r.mean(), abs=1e-15)
    for gamma in (1e-9, -1e-9):
        assert objectives.entropic_risk(r, gamma) == pytest.approx(r.mean(), abs=1e-9)


def test_entropic_risk_of_gaussian_returns_matches_the_closed_form():
    """For R ~ N(m, s²), −(1/γ) log E exp(−γR) = m − γ s²/2; 10⁶ samples agree to 3 standard errors."""
    rng = np.random.default_rng(1)
    m, s = 2.0, 0.5
    r = rng.normal(m, s, 1_000_000)
    for gamma in (-2.0, -0.5, 0.5, 2.0):
        exact = m - gamma * s * s / 2
        # delta-method standard error of the log-mean-exp estimator
        w = np.exp(-gamma * (r - m))
        stderr = w.std() / w.mean() / math.sqrt(r.size) / abs(gamma)
        assert objectives.entropic_risk(r, gamma) == pytest.approx(exact, abs=3 * stderr + 1e-12)


def test_large_gamma_is_finite_and_tends_to_the_extremes():
    """|γ| = 1000 (and 10⁵) stays finite: averse tends to min R, seeking to max R, within log(n)/|γ|."""
    r = _returns(500) * 50.0
    for gamma in (1000.0, 1e5):
        value = objectives.entropic_risk(r, gamma)
        assert r.min() <= value <= r.min() + math.log(r.size) / gamma + 1e-12
        value = objectives.entropic_risk(r, -gamma)
        assert r.max() - math.log(r.size) / gamma - 1e-12 <= value <= r.max()
    weights = objectives.gradient_weights(r, 1000.0)
    assert np.isfinite(weights).all()


def test_risk_weights_are_normalised_and_tilt_the_right_way():
    """exp(−γ(R − ψ)) has mean 1, weighs low returns up for γ > 0 and high ones for γ < 0."""
    r = _returns(300)
    for gamma in (-3.0, 3.0):
        w = objectives.risk_weights(r, gamma)
        assert w.mean() == pytest.approx(1.0, rel=1e-12)
        order = np.argsort(r)
        assert (np.diff(w[order]) < 0).all() if gamma > 0 else (np.diff(w[order]) > 0).all()
    assert (objectives.risk_weights(r, 0.0) == 1.0).all()


def test_gradient_weights_equal_the_papers_form_minus_its_constant():
    """g_i = −expm1(−γ(R−ψ))/γ equals the paper's −(1/γ) e^{−γ(R−ψ)} plus 1/γ, and has sample mean 0."""
    r = _returns(400)
    for gamma in (-4.0, -0.3, 0.3, 4.0):
        psi = objectives.entropic_risk(r, gamma)
        paper = -np.exp(-gamma * (r - psi)) / gamma
        g = objectives.gradient_weights(r, gamma)
        np.testing.assert_allclose(g, paper + 1.0 / gamma, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(
            objectives.gradient_weights(r, gamma, baseline=1.0 / gamma), paper, rtol=1e-9
        )
        assert abs(g.mean()) < 1e-12


def test_gradient_weights_tend_to_the_mean_baseline_policy_gradient():
    """As γ → 0 the weights tend to R − mean(R) (eq. risk_pg_with_baseline), with an O(γ) error."""
    r = _returns(1000)
    limit = r - r.mean()
    np.testing.assert_allclose(objectives.gradient_weights(r, 0.0), limit, atol=1e-15)
    errors = [
        np.abs(objectives.gradient_weights(r, g) - limit).max() for g in (1e-2, 1e-4, 1e-6, 1e-8)
    ]
    assert errors[1] < errors[0] / 50 and errors[2] < errors[1] / 50
    assert errors[3] < 1e-7


def test_non_finite_returns_are_rejected_naming_the_sample():
    """A NaN or inf return raises InvalidReturnsError naming its index."""
    r = _returns(10)
    r[7] = np.nan
    with pytest.raises(InvalidReturnsError, match="sample 7"):
        objectives.entropic_risk(r, 1.0)
    r[7], r[3] = 1.0, np.inf
    with pytest.raises(InvalidReturnsError, match="sample 3"):
        objectives.gradient_weights(r, 0.0)


def test_bad_shapes_and_gammas_are_refused():
    """Empty or 2-D returns, a non-finite or non-numeric γ, and k < 2 for conditional risk are refused."""
    with pytest.raises(InvalidReturnsError, match=r"\(0,\)"):
        objectives.entropic_risk(np.array([]), 1.0)
    with pytest.raises(InvalidReturnsError, match=r"\(2, 2\)"):
        objectives.entropic_risk(np.ones((2, 2)), 1.0)
    for gamma in (math.inf, math.nan, "1", True):
        with pytest.raises(InvalidParameterError):
            objectives.entropic_risk(np.ones(3), gamma)
    with pytest.raises(InvalidReturnsError, match="k ≥ 2"):
        objectives.conditional_risk(np.ones((3, 1)), 1.0)


def test_conditional_risk_estimators_agree_on_gaussian_returns():
    """Per-θ risk from k rollouts: both estimators approach m − γs²/2 for Gaussian returns."""
    rng = np.random.default_rng(3)
    means = np.array([0.0, 1.0, 2.0])
    stds = np.array([0.1, 0.3, 0.5])
    r = means[:, None] + stds[:, None] * rng.standard_normal((3, 200_000))
    exact = means - 0.5 * 2.0 * stds**2
    np.testing.assert_allclose(
        objectives.conditional_risk(r, 2.0, estimator="cumulant"), exact, atol=5e-3
    )
    np.testing.assert_allclose(
        objectives.conditional_risk(r, 2.0, estimator="log-mean-exp"), exact, atol=5e-3
    )
    with pytest.raises(InvalidParameterError, match="estimator"):
        objectives.conditional_risk(r, 2.0, estimator="median")
