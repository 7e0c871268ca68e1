"""The controller's policy wrapper: mean vs per-serve samples, files, bus updates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from birdie.bus.schemas.birdie_pb2 import Policy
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


def test_bus_updates_are_held_until_activated_and_refuse_older_or_malformed() -> None:
    """A birdie.Policy of a newer version is held as pending — θ still comes from the
    policy in use — and replaces it only when activated; an older one, or one whose θ size
    is wrong, is refused and counted by reason, and the policy held stays."""
    policy = HitPolicy(_policy(version=3))
    newer = _policy(version=4, seed=1)
    s = np.array([0.7, 0.0, 1.2, -1.3, 0.0, -6.0])
    update = policy.update(newer.to_proto())
    assert update.accepted and update.status == "pending" and update.version == 4
    assert policy.version == 3 and policy.pending_version == 4
    assert np.allclose(policy.theta(s), _policy(version=3).mean(s))
    assert policy.activate_pending() == 4 and policy.activate_pending() is None
    assert policy.version == 4 and policy.pending_version is None
    assert np.allclose(policy.theta(s), newer.mean(s))
    assert policy.update(_policy(version=2).to_proto()).status == "older_version"
    assert policy.update(_policy(version=9, theta_dim=7).to_proto()).status == "wrong_dimensions"
    assert policy.version == 4 and policy.refused_updates == 2 and policy.updates == 1
    assert policy.refused["older_version"] == 1 and policy.refused["wrong_dimensions"] == 1
    assert "v9 refused (wrong_dimensions)" in policy.last_refusal


def _message_with(version: int, **changes) -> Policy:
    message = _policy(version=version, seed=version).to_proto()
    for name, values in changes.items():
        field = message.features if name.startswith("features.") else message
        target = getattr(field, name.removeprefix("features."))
        if isinstance(values, float):
            setattr(field, name.removeprefix("features."), values)
        else:
            del target[:]
            target.extend(values)
    return message


@pytest.mark.parametrize(
    ("changes", "reason", "detail"),
    [
        ({"mean_weights": [0.0] * 5}, "wrong_dimensions", "`mean_weights` must hold 294"),
        ({"theta_offset": [0.0] * 13}, "wrong_dimensions", "`theta_offset` must hold 14"),
        ({"features.phases": [0.0] * 3}, "wrong_dimensions", "`features.phases` must hold 20"),
        ({"mean_weights": [float("nan")] * 294}, "non_finite", "`mean_weights`"),
        ({"theta_offset": [float("inf")] * 14}, "non_finite", "`theta_offset`"),
        ({"features.bandwidth": float("nan")}, "non_finite", "`features.bandwidth`"),
        (
            {"covariance_cholesky": np.diag(np.r_[1.0, -1.0, np.ones(12)]).ravel().tolist()},
            "not_positive_definite",
            "not positive definite",
        ),
        (
            {"covariance_cholesky": np.zeros((14, 14)).ravel().tolist()},
            "not_positive_definite",
            "L's diagonal must be > 0",
        ),
        (
            {"covariance_cholesky": np.triu(np.ones((14, 14))).ravel().tolist()},
            "malformed",
            "lower triangular",
        ),
        ({"features.scale": [0.0] * 6}, "malformed", "`scale` entries must be > 0"),
    ],
)
def test_each_bad_bus_policy_is_refused_with_its_reason(changes, reason, detail) -> None:
    """Wrong sizes, non-finite numbers, a covariance that is not positive definite, and a
    feature map the policy class refuses are each refused under their own reason, with a
    detail naming the field; the policy in use and the pending one are kept."""
    policy = HitPolicy(_policy(version=3))
    assert policy.update(_policy(version=4, seed=4).to_proto()).status == "pending"
    update = policy.update(_message_with(5, **changes))
    assert not update.accepted and update.status == reason
    assert detail in update.detail and detail in policy.last_refusal
    assert policy.refused[reason] == 1 and policy.refused_updates == 1
    assert policy.version == 3 and policy.pending_version == 4


def test_the_version_held_again_is_unchanged_only_with_the_same_parameters() -> None:
    """The version held (in use or pending) arriving again with the same parameters (the
    learner's start-up policy) is "unchanged"; with other parameters it is refused as a
    conflicting version; a newer pending one replaces an older pending one."""
    policy = HitPolicy(_policy(version=3))
    assert policy.update(_policy(version=3).to_proto()).status == "unchanged"
    assert policy.update(_policy(version=3, seed=7).to_proto()).status == "conflicting_version"
    assert policy.update(_policy(version=4, seed=4).to_proto()).status == "pending"
    assert policy.update(_policy(version=4, seed=4).to_proto()).status == "unchanged"
    assert policy.update(_policy(version=6, seed=6).to_proto()).status == "pending"
    assert policy.update(_policy(version=5, seed=5).to_proto()).status == "older_version"
    assert policy.activate_pending() == 6
    assert policy.refused_updates == 2 and policy.updates == 2


def test_every_eval_every_th_serve_is_played_with_the_mean() -> None:
    """In learning mode with eval_every = 3, serves 3, 6, 9 are evaluations (θ is the
    mean), the others are samples; the samples are those of eval_every = 0 with the same
    seed (the noise is drawn on evaluation serves too); in evaluation mode every serve is
    one; a negative eval_every is refused."""
    inner = _policy()
    s = np.array([0.7, 0.1, 1.4, -1.3, 0.0, -6.0])
    every3 = HitPolicy(inner, mode="learning", rng=np.random.default_rng(2), eval_every=3)
    never = HitPolicy(inner, mode="learning", rng=np.random.default_rng(2))
    flags = []
    for _ in range(9):
        every3.new_serve()
        never.new_serve()
        flags.append(every3.evaluation)
        if every3.evaluation:
            assert np.array_equal(every3.theta(s), inner.mean(s))
            assert not never.evaluation and not np.allclose(never.theta(s), inner.mean(s))
        else:
            assert np.array_equal(every3.theta(s), never.theta(s))
    assert flags == [False, False, True] * 3
    evaluating = HitPolicy(inner, eval_every=3)
    evaluating.new_serve()
    assert evaluating.evaluation and np.array_equal(evaluating.theta(s), inner.mean(s))
    with pytest.raises(PolicyError, match="`eval_every` must be an integer >= 0"):
        HitPolicy(inner, mode="learning", rng=np.random.default_rng(0), eval_every=-1)
