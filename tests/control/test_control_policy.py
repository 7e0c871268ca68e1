"""The controller's policy wrapper: mean vs per-serve samples, files, bus updates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from birdie.control.policy import HitPolicy, PolicyError
from birdie.learning.features import RandomFourierFeatures
from birdie.learning.policy import ContextualGaussianPolicy, PolicyInfo


def _policy(version: int = 1, theta_dim: int = 14, seed: int = 0) -> ContextualGaussianPolicy:
    rng = np.random.default_rng(seed)
    contexts = rng.normal(size=(50, 6))
    features = RandomFourierFeatures.from_contexts(contexts, 20, rng)
    cholesky = np.tril(rng.normal(0, 0.05, (theta_dim, theta_dim)), -1) + np.diag(
        rng.uniform(0.05, 0.2, theta_dim)
    )
    return ContextualGaussianPolicy(
        features=features,
        mean_weights=rng.normal(size=(features.feature_dim, theta_dim)),
        cholesky=cholesky,
        theta_offset=rng.normal(size=theta_dim),
        info=PolicyInfo(name="test", version=version),
    )


def test_evaluation_mode_is_the_feature_mean_computed_by_hand() -> None:
    """θ = Mᵀφ(s) + θ₀ with φ(s) = sqrt(2/D) cos(W (s − offset)/scale + b) and a bias 1,
    written out independently of the feature map's code."""
    inner = _policy()
    policy = HitPolicy(inner)
    s = np.array([0.7, 0.1, 1.4, -1.3, 0.0, -6.0])
    f = inner.features
    phi = math.sqrt(2.0 / f.n_features) * np.cos(f.weights @ ((s - f.offset) / f.scale) + f.phases)
    expected = np.append(phi, 1.0) @ inner.mean_weights + inner.theta_offset
    assert np.allclose(policy.theta(s), expected, atol=1e-12)
    policy.new_serve()
    assert np.allclose(policy.theta(s), expected, atol=1e-12)


def test_learning_mode_keeps_one_draw_per_serve_with_the_policy_covariance() -> None:
    """In learning mode re-plans of one serve share their noise (θ − mean is the same for
    two contexts), serves differ, the same seed repeats the draws, and over 4000 serves the
    deviations' covariance is L Lᵀ within 10 % of its largest entry."""
    inner = _policy()
    a = HitPolicy(inner, mode="learning", rng=np.random.default_rng(5))
    b = HitPolicy(inner, mode="learning", rng=np.random.default_rng(5))
    s1 = np.array([0.7, 0.1, 1.4, -1.3, 0.0, -6.0])
    s2 = np.array([0.7, -0.2, 1.1, -1.2, 0.1, -6.1])
    a.new_serve()
    b.new_serve()
    d1 = a.theta(s1) - inner.mean(s1)
    d2 = a.theta(s2) - inner.mean(s2)
    assert np.allclose(d1, d2)
    assert np.allclose(a.theta(s1), b.theta(s1))
    deviations = []
    for _ in range(4000):
        a.new_serve()
        deviations.append(a.theta(s1) - inner.mean(s1))
    deviations = np.array(deviations)
    assert not np.allclose(deviations[0], deviations[1])
    empirical = np.cov(deviations.T)
    covariance = inner.covariance
    assert np.max(np.abs(empirical - covariance)) < 0.1 * np.max(np.abs(covariance))


def test_policy_loads_from_a_file_and_refuses_bad_ones(tmp_path) -> None:
    """A saved policy loads back with the same mean; a missing file, a policy of the wrong
    θ size and a bad mode are refused with PolicyError."""
    inner = _policy()
    path = inner.save(tmp_path / "p.json")
    loaded = HitPolicy.load(path)
    s = np.array([0.7, 0.0, 1.2, -1.3, 0.0, -6.0])
    assert np.allclose(loaded.theta(s), inner.mean(s))
    with pytest.raises(PolicyError, match="cannot load"):
        HitPolicy.load(tmp_path / "missing.json")
    wrong = _policy(theta_dim=7).save(tmp_path / "w.json")
    with pytest.raises(PolicyError, match="θ of 14"):
        HitPolicy.load(wrong)
    with pytest.raises(PolicyError, match="mode"):
        HitPolicy(inner, mode="greedy")
    with pytest.raises(PolicyError, match="context"):
        loaded.theta(np.zeros(5))


def test_bus_updates_take_newer_versions_and_refuse_older_or_malformed() -> None:
    """A birdie.Policy of a newer version replaces the policy; an older one, or one whose
    θ size is wrong, is refused and counted."""
    policy = HitPolicy(_policy(version=3))
    newer = _policy(version=4, seed=1)
    assert policy.update(newer.to_proto())
    assert policy.version == 4
    s = np.array([0.7, 0.0, 1.2, -1.3, 0.0, -6.0])
    assert np.allclose(policy.theta(s), newer.mean(s))
    assert not policy.update(_policy(version=2).to_proto())
    assert not policy.update(_policy(version=9, theta_dim=7).to_proto())
    assert policy.version == 4 and policy.refused_updates == 2 and policy.updates == 1
