"""Gaussian search distribution: log-density, score, Fisher, weighted ML, KL (birdie.learning.distributions)."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from birdie.learning.distributions import Gaussian
from birdie.learning.errors import NotPositiveDefiniteError, ShapeError


def _full(seed=0, dim=3):
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(dim, dim))
    return Gaussian.from_covariance(rng.normal(size=dim), a @ a.T + 0.5 * np.eye(dim))


def _diag(seed=0, dim=3):
    rng = np.random.default_rng(seed)
    return Gaussian(mean=rng.normal(size=dim), cholesky=np.diag(rng.uniform(0.3, 2.0, dim)))


@pytest.mark.parametrize("make", [_diag, _full])
def test_log_prob_matches_scipy(make):
    """log N(θ | μ, Σ) equals scipy.stats.multivariate_normal.logpdf."""
    dist = make()
    theta = dist.sample(50, np.random.default_rng(1))
    expected = multivariate_normal(dist.mean, dist.covariance).logpdf(theta)
    np.testing.assert_allclose(dist.log_prob(theta), expected, rtol=1e-10)


@pytest.mark.parametrize("make", [_diag, _full])
def test_score_matches_finite_differences_of_log_prob(make):
    """∇_ω log π equals central differences of log_prob over the parameter vector (both kinds)."""
    dist = make(2)
    theta = dist.sample(7, np.random.default_rng(3))
    params = dist.params()
    fd = np.zeros((7, params.size))
    h = 1e-6
    for j in range(params.size):
        step = np.zeros_like(params)
        step[j] = h
        fd[:, j] = (
            dist.with_params(params + step).log_prob(theta)
            - dist.with_params(params - step).log_prob(theta)
        ) / (2 * h)
    np.testing.assert_allclose(dist.score(theta), fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("make", [_diag, _full])
def test_fisher_matches_monte_carlo_outer_product_of_scores(make):
    """The closed-form Fisher equals E[score scoreᵀ] from 1.5·10⁵ samples within 3 %."""
    dist = make(4)
    score = dist.score(dist.sample(150_000, np.random.default_rng(5)))
    monte_carlo = score.T @ score / score.shape[0]
    fisher = dist.fisher()
    scale = np.sqrt(np.outer(np.diag(fisher), np.diag(fisher)))
    np.testing.assert_allclose(fisher / scale, monte_carlo / scale, atol=0.04)


@pytest.mark.parametrize("make", [_diag, _full])
def test_natural_direction_solves_the_fisher_system(make):
    """natural_direction(g) = F⁻¹ g."""
    dist = make(6)
    g = np.random.default_rng(7).normal(size=dist.n_params)
    np.testing.assert_allclose(dist.fisher() @ dist.natural_direction(g), g, rtol=1e-9, atol=1e-12)


def test_kl_matches_monte_carlo_and_is_zero_for_itself():
    """KL(p‖q) in closed form equals E_p[log p − log q] from 3·10⁵ samples; KL(p‖p) = 0."""
    p, q = _full(8), _full(9)
    theta = p.sample(300_000, np.random.default_rng(10))
    monte_carlo = np.mean(p.log_prob(theta) - q.log_prob(theta))
    assert p.kl(q) == pytest.approx(monte_carlo, rel=0.02)
    assert p.kl(p) == pytest.approx(0.0, abs=1e-12)


def test_weighted_fit_is_the_weighted_moments_and_maximises_weighted_likelihood():
    """fit() returns the weighted mean and covariance; the weighted log-likelihood's gradient vanishes there."""
    rng = np.random.default_rng(11)
    dist = _full(12)
    theta = dist.sample(300, rng)
    w = rng.uniform(0.0, 1.0, 300)
    fitted = dist.fit(theta, w)
    mean = w @ theta / w.sum()
    cov = ((theta - mean) * w[:, None]).T @ (theta - mean) / w.sum()
    np.testing.assert_allclose(fitted.mean, mean, rtol=1e-12)
    np.testing.assert_allclose(fitted.covariance, cov, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(w @ fitted.score(theta), 0.0, atol=1e-8)
    diagonal = _diag(12).fit(theta, w)
    np.testing.assert_allclose(np.diag(diagonal.covariance), np.diag(cov), rtol=1e-10)


def test_params_round_trip_and_full_parameterization_layout():
    """with_params(params()) reproduces the distribution; full params hold log of L's diagonal."""
    dist = _full(13)
    again = dist.with_params(dist.params())
    np.testing.assert_allclose(again.cholesky, dist.cholesky, rtol=1e-14)
    rows, cols = np.tril_indices(dist.dim)
    params = dist.params()[dist.dim :]
    np.testing.assert_allclose(params[rows == cols], np.log(np.diag(dist.cholesky)))


def test_non_positive_definite_covariances_are_refused():
    """A covariance with a negative eigenvalue, a non-symmetric one, or a zero std is refused."""
    with pytest.raises(NotPositiveDefiniteError, match="eigenvalue"):
        Gaussian.from_covariance(np.zeros(2), np.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(NotPositiveDefiniteError, match="symmetric"):
        Gaussian.from_covariance(np.zeros(2), np.array([[1.0, 0.5], [0.0, 1.0]]))
    with pytest.raises(NotPositiveDefiniteError, match="positive diagonal"):
        Gaussian(mean=np.zeros(2), cholesky=np.diag([1.0, 0.0]))
    with pytest.raises(NotPositiveDefiniteError, match="diagonal"):
        Gaussian(
            mean=np.zeros(2),
            cholesky=np.array([[1.0, 0.0], [0.3, 1.0]]),
            covariance_type="diagonal",
        )


def test_mismatched_shapes_name_the_shapes():
    """θ of the wrong width and weights of the wrong length raise ShapeError with both shapes."""
    dist = _diag()
    with pytest.raises(ShapeError, match=r"\(n, 3\).*\(4, 2\)"):
        dist.log_prob(np.zeros((4, 2)))
    with pytest.raises(ShapeError, match=r"\(4,\).*\(5,\)"):
        dist.fit(np.zeros((4, 3)), np.ones(5))
