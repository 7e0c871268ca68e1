"""The ask/tell learners: they improve simple objectives, REPS meets its KL bound, bad input is refused."""

import math

import numpy as np
import pytest

from birdie.learning.algorithms import (
    LEARNERS,
    NaturalPolicyGradient,
    RelativeEntropyPolicySearch,
    RiskConfig,
    utilities,
)
from birdie.learning.algorithms.reps import reps_temperature, reps_weights
from birdie.learning.distributions import Gaussian
from birdie.learning.errors import InvalidParameterError, InvalidReturnsError, ShapeError
from birdie.learning.features import RandomFourierFeatures
from birdie.learning.policy import ContextualGaussianPolicy

TARGET = np.array([1.5, -1.0])
OPTIONS = {
    "pg": {"learning_rate": 0.05},
    "npg": {"kl_bound": 0.05},
    "ppo": {"learning_rate": 0.03},
    "reps": {"kl_bound": 0.5, "min_variance": 1e-4},
    "rwr": {"beta": 1.0, "min_variance": 1e-4},
}


def _quadratic(theta, rng):
    return -np.sum((theta - TARGET) ** 2, axis=1) + 0.1 * rng.standard_normal(theta.shape[0])


@pytest.mark.parametrize("name", sorted(LEARNERS))
@pytest.mark.parametrize("gamma", [-0.5, 0.0, 1.0])
def test_every_learner_finds_the_optimum_of_a_noisy_quadratic(name, gamma):
    """From N(0, I), 150 batches of 200 bring the mean within 0.15 of the optimum (all learners, three γ)."""
    rng = np.random.default_rng(0)
    learner = LEARNERS[name](
        Gaussian.isotropic(np.zeros(2), 1.0), risk=RiskConfig(gamma=gamma), rng=rng, **OPTIONS[name]
    )
    for _ in range(150):
        theta = learner.ask(200)
        update = learner.tell(theta, _quadratic(theta, rng))
        assert update.kl >= 0.0 and math.isfinite(update.objective)
    assert np.linalg.norm(learner.distribution.mean - TARGET) < 0.15


def test_npg_steps_have_the_kl_it_was_given():
    """Each NPG step's exact KL(new‖old) is within 25 % of ε (the bound is second order)."""
    rng = np.random.default_rng(1)
    learner = NaturalPolicyGradient(
        Gaussian.isotropic(np.zeros(2), 1.0), risk=RiskConfig(gamma=0.5), rng=rng, kl_bound=0.01
    )
    kls = []
    for _ in range(20):
        theta = learner.ask(500)
        kls.append(learner.tell(theta, _quadratic(theta, rng)).kl)
    np.testing.assert_allclose(kls, 0.01, rtol=0.25)


def test_reps_temperature_meets_the_kl_bound():
    """The dual's η* makes the reweighted sample distribution exactly ε away (KL to uniform) when the bound binds."""
    u = np.random.default_rng(2).normal(size=500)
    for epsilon in (0.05, 0.5, 1.0):
        eta = reps_temperature(u, epsilon)
        p = reps_weights(u, eta)
        p /= p.sum()
        assert np.sum(p * np.log(p * u.size)) == pytest.approx(epsilon, rel=1e-3)


def test_separating_exploration_finds_the_optimum_of_the_conditional_risk():
    """R = −(θ−1)² + c·θ·ξ: with k = 20 rollouts per θ, separated NPG converges to argmax of −(θ−1)² − (γ/2)c²θ²."""
    gamma, c = 2.0, 1.0
    optimum = 1.0 / (1.0 + gamma * c * c / 2.0)
    rng = np.random.default_rng(3)
    learner = NaturalPolicyGradient(
        Gaussian.isotropic(np.zeros(1), 1.0),
        risk=RiskConfig(gamma=gamma, separate_exploration=True),
        rng=rng,
        kl_bound=0.02,
    )
    for _ in range(300):
        theta = learner.ask(50, mirrored=True)
        returns = -((theta - 1.0) ** 2) + c * theta * rng.standard_normal((50, 20))
        learner.tell(theta, returns)
    assert learner.distribution.mean[0] == pytest.approx(optimum, abs=0.03)


def test_pooled_rollouts_equal_repeating_theta():
    """(n, k) returns without separation give the same per-θ weights as the θ repeated k times, averaged."""
    rng = np.random.default_rng(4)
    returns = rng.normal(size=(30, 4))
    risk = RiskConfig(gamma=1.5)
    pooled = utilities(returns, 30, risk)
    flat = utilities(returns.reshape(-1), 120, risk)
    np.testing.assert_allclose(pooled.weights, flat.weights.reshape(30, 4).mean(axis=1), rtol=1e-12)
    assert pooled.objective == pytest.approx(flat.objective)


def test_contextual_learner_learns_a_context_dependent_optimum():
    """θ*(s) = (s₀, −2 s₁): REPS over RFF features cuts the mean error to under 30 % of its start."""
    rng = np.random.default_rng(5)
    contexts = rng.uniform(-1.0, 1.0, size=(500, 2))
    features = RandomFourierFeatures.from_contexts(contexts, 30, rng)
    policy = ContextualGaussianPolicy.initial(features, np.zeros(2), 1.0)
    learner = RelativeEntropyPolicySearch(
        policy, risk=RiskConfig(gamma=0.0), rng=rng, kl_bound=0.5, min_variance=1e-4
    )

    def optimum(s):
        return np.column_stack([s[:, 0], -2.0 * s[:, 1]])

    probe = rng.uniform(-1.0, 1.0, size=(200, 2))
    start = np.mean(np.linalg.norm(learner.distribution.mean(probe) - optimum(probe), axis=1))
    for _ in range(60):
        s = rng.uniform(-1.0, 1.0, size=(300, 2))
        theta = learner.ask(300, s)
        learner.tell(theta, -np.sum((theta - optimum(s)) ** 2, axis=1), s)
    end = np.mean(np.linalg.norm(learner.distribution.mean(probe) - optimum(probe), axis=1))
    assert end < 0.3 * start


def test_bad_input_is_refused_with_the_shapes_or_ranges():
    """ε ≤ 0, returns of the wrong length, non-finite returns, missing contexts and odd mirrored n are refused."""
    rng = np.random.default_rng(6)
    dist = Gaussian.isotropic(np.zeros(2), 1.0)
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(InvalidParameterError, match="kl_bound"):
            NaturalPolicyGradient(dist, risk=RiskConfig(), rng=rng, kl_bound=bad)
        with pytest.raises(InvalidParameterError, match="kl_bound"):
            RelativeEntropyPolicySearch(dist, risk=RiskConfig(), rng=rng, kl_bound=bad)
    learner = NaturalPolicyGradient(dist, risk=RiskConfig(), rng=rng)
    theta = learner.ask(10)
    with pytest.raises(ShapeError, match=r"\(10,\).*\(9,\)"):
        learner.tell(theta, np.zeros(9))
    with pytest.raises(ShapeError, match=r"\(n, 2\).*\(10, 3\)"):
        learner.tell(np.zeros((10, 3)), np.zeros(10))
    returns = np.zeros(10)
    returns[4] = np.inf
    with pytest.raises(InvalidReturnsError, match="sample 4"):
        learner.tell(theta, returns)
    with pytest.raises(InvalidParameterError, match="even"):
        learner.ask(7, mirrored=True)
    with pytest.raises(ShapeError, match="no contexts"):
        learner.ask(4, np.zeros((4, 2)))
    with pytest.raises(InvalidParameterError, match="gamma"):
        RiskConfig(gamma=math.inf)


def test_reps_ridge_shrinks_the_contextual_fit_and_is_validated():
    """A REPS update on contexts that barely vary (as the fixed serve's) keeps its feature
    weights small with a ridge of 1e-2 but not with the default 1e-6; a negative ridge is
    refused by name."""
    rng = np.random.default_rng(0)
    contexts = 1.0 + 1e-3 * rng.standard_normal((35, 2))
    features = RandomFourierFeatures.from_contexts(contexts, 10, rng)
    start = ContextualGaussianPolicy.initial(features, np.zeros(3), 0.5)
    theta = start.sample(contexts, rng)
    returns = -np.sum((theta - 1.0) ** 2, axis=1)
    sizes = {}
    for ridge in (1e-6, 1e-2):
        learner = RelativeEntropyPolicySearch(
            start, risk=RiskConfig(), rng=np.random.default_rng(1), ridge=ridge
        )
        learner.tell(theta, returns, contexts)
        sizes[ridge] = float(np.abs(learner.distribution.mean_weights[:-1]).max())
    assert sizes[1e-2] < 0.1 * sizes[1e-6], sizes
    with pytest.raises(InvalidParameterError, match="ridge"):
        RelativeEntropyPolicySearch(start, risk=RiskConfig(), rng=rng, ridge=-1.0)
