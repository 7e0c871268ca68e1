"""The paper's claims about the risk-sensitive gradient, checked against exact objectives.

- the likelihood-ratio gradient with the stable weights matches finite differences of
  closed-form objectives: the folded-normal MGF (exploration toy) and a linear-Gaussian
  return R = aᵀθ + noise, whose risk is aᵀμ − (γ/2)(aᵀΣa + s²) (the portfolio's Gaussian form);
- γ → 0 gives the policy gradient with a mean-return baseline;
- at q = π the REPS weighted-ML gradient is the risk-sensitive gradient at γ = −1/η, up to η;
- a risk-averse update shrinks exploration variance everywhere on the grid, a risk-seeking
  one can grow it.
"""

import math

import numpy as np
import pytest

from birdie.learning import objectives
from birdie.learning.distributions import Gaussian
from birdie.learning.experiments import exploration


def _lr_gradient(dist, theta, returns, gamma, **kwargs):
    return (
        objectives.gradient_weights(returns, gamma, **kwargs) @ dist.score(theta) / theta.shape[0]
    )


@pytest.mark.parametrize("gamma", [-1.0, 0.0, 0.5, 2.0])
def test_lr_gradient_matches_finite_differences_of_the_folded_normal_objective(gamma):
    """On θ ~ N(μ, σ²), R = −|θ|: the sampled gradient equals FD of −(1/γ) log E e^{γ|θ|} within 4 std errors."""
    mu, log_sigma = 0.4, -0.2
    dist = Gaussian(mean=np.array([mu]), cholesky=np.array([[math.exp(log_sigma)]]))
    rng = np.random.default_rng(0)
    estimates = []
    for _ in range(12):
        theta = dist.sample(20_000, rng)
        estimates.append(_lr_gradient(dist, theta, -np.abs(theta[:, 0]), gamma))
    estimates = np.array(estimates)
    h = 1e-5
    fd = np.array(
        [
            (
                exploration.objective(mu + h, log_sigma, gamma).value
                - exploration.objective(mu - h, log_sigma, gamma).value
            )
            / (2 * h),
            (
                exploration.objective(mu, log_sigma + h, gamma).value
                - exploration.objective(mu, log_sigma - h, gamma).value
            )
            / (2 * h),
        ]
    )
    stderr = estimates.std(axis=0) / math.sqrt(len(estimates))
    np.testing.assert_array_less(np.abs(estimates.mean(axis=0) - fd), 4 * stderr + 1e-3)


def test_closed_form_exploration_gradient_matches_its_own_finite_differences():
    """The analytic (μ, log σ) gradient of the folded-normal objective equals central differences."""
    mu, log_sigma = np.meshgrid(np.linspace(-2, 2, 5), np.linspace(-1.5, 0.8, 4))
    for gamma in (-3.0, -1.0, 0.0, 1.0, 4.0):
        exact = exploration.objective(mu, log_sigma, gamma)
        h = 1e-6
        d_mu = (
            exploration.objective(mu + h, log_sigma, gamma).value
            - exploration.objective(mu - h, log_sigma, gamma).value
        ) / (2 * h)
        d_ls = (
            exploration.objective(mu, log_sigma + h, gamma).value
            - exploration.objective(mu, log_sigma - h, gamma).value
        ) / (2 * h)
        np.testing.assert_allclose(exact.d_mu, d_mu, atol=1e-6)
        np.testing.assert_allclose(exact.d_log_sigma, d_ls, atol=1e-6)


def test_lr_gradient_matches_the_linear_gaussian_closed_form_with_full_covariance():
    """R = aᵀθ + s·ξ, θ ~ N(μ, LLᵀ): the sampled gradient equals FD of aᵀμ − (γ/2)(aᵀΣa + s²) (all params)."""
    gamma, s = 1.5, 0.3
    a = np.array([1.0, -0.5, 0.25])
    dist = Gaussian.from_covariance(
        np.zeros(3), np.array([[0.3, 0.05, 0.0], [0.05, 0.2, 0.02], [0.0, 0.02, 0.1]])
    )

    def exact(params):
        d = dist.with_params(params)
        return a @ d.mean - 0.5 * gamma * (a @ d.covariance @ a + s * s)

    params = dist.params()
    h = 1e-6
    fd = np.array(
        [(exact(params + h * e) - exact(params - h * e)) / (2 * h) for e in np.eye(params.size)]
    )
    rng = np.random.default_rng(1)
    estimates = []
    for _ in range(12):
        theta = dist.sample(30_000, rng)
        returns = theta @ a + s * rng.standard_normal(theta.shape[0])
        estimates.append(_lr_gradient(dist, theta, returns, gamma))
    estimates = np.array(estimates)
    stderr = estimates.std(axis=0) / math.sqrt(len(estimates))
    np.testing.assert_array_less(np.abs(estimates.mean(axis=0) - fd), 4 * stderr + 1e-4)


def test_gamma_to_zero_gives_the_policy_gradient_with_a_mean_baseline():
    """Eq. risk_pg_with_baseline: at γ = 0 the estimate is (1/n) Σ s_i (R_i − R̄); at γ = 1e-7 it is within 1e-6."""
    dist = Gaussian.from_covariance(np.array([0.5, -0.2]), np.array([[0.4, 0.1], [0.1, 0.3]]))
    rng = np.random.default_rng(2)
    theta = dist.sample(5000, rng)
    returns = -np.sum(theta**2, axis=1) + 0.1 * rng.standard_normal(5000)
    score = dist.score(theta)
    baseline_pg = (returns - returns.mean()) @ score / 5000
    np.testing.assert_allclose(_lr_gradient(dist, theta, returns, 0.0), baseline_pg, rtol=1e-12)
    np.testing.assert_allclose(
        _lr_gradient(dist, theta, returns, 1e-7), baseline_pg, rtol=1e-5, atol=1e-6
    )
    vanilla = returns @ score / 5000
    assert np.abs(vanilla - baseline_pg).max() > 1e-3


def test_reps_weighted_ml_gradient_at_q_equals_risk_seeking_gradient_times_eta():
    """§Connection to REPS: ∇_ω E_q[log π_ω(θ) e^{(R−ψ)/η}] at π = q equals η⁻¹ × the risk gradient at γ = −1/η."""
    eta = 0.7
    gamma = -1.0 / eta
    q = Gaussian.from_covariance(np.array([0.2, 0.1]), np.array([[0.5, 0.1], [0.1, 0.4]]))
    rng = np.random.default_rng(3)
    theta = q.sample(2000, rng)
    returns = -np.sum((theta - 1.0) ** 2, axis=1)
    psi = objectives.entropic_risk(returns, gamma)
    reps_weights = np.exp((returns - psi) / eta)

    def weighted_log_likelihood(params):
        return np.mean(q.with_params(params).log_prob(theta) * reps_weights)

    params = q.params()
    h = 1e-6
    reps_gradient = np.array(
        [
            (weighted_log_likelihood(params + h * e) - weighted_log_likelihood(params - h * e))
            / (2 * h)
            for e in np.eye(params.size)
        ]
    )
    # the paper's raw weight −(1/γ) e^{−γ(R−ψ)} is the stable weight plus the baseline 1/γ
    risk_gradient = _lr_gradient(q, theta, returns, gamma, baseline=1.0 / gamma)
    np.testing.assert_allclose(eta * reps_gradient, risk_gradient, rtol=1e-6, atol=1e-8)
    # in expectation the constant does not matter: the stable form agrees up to sampling noise
    stable = _lr_gradient(q, theta, returns, gamma)
    assert np.abs(stable - risk_gradient).max() < 0.1 * np.abs(risk_gradient).max()


def test_risk_averse_update_shrinks_exploration_everywhere_risk_seeking_can_grow_it():
    """On the exploration grid, ∂J/∂log σ < 0 at every point for γ = 1 and γ = 0, and > 0 somewhere for γ = −1."""
    fields = exploration.fields()
    assert fields["averse"]["fraction_sigma_shrinks"] == 1.0
    assert fields["neutral"]["fraction_sigma_shrinks"] == 1.0
    assert fields["seeking"]["fraction_sigma_grows"] > 0.05
    seeking = np.asarray(fields["seeking"]["grad_log_sigma"])
    mu = np.asarray(fields["seeking"]["mu"])
    # growth happens far from the optimum θ = 0, where more spread buys a chance of a small |θ|
    assert np.all(np.abs(mu[np.any(seeking > 0, axis=0)]) > 0.25)
