"""Random Fourier features and the contextual linear-Gaussian policy, with its stored forms."""

import json

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from birdie.bus.schemas import birdie_pb2
from birdie.learning.errors import PolicyFormatError, ShapeError
from birdie.learning.features import RandomFourierFeatures, average_pairwise_distance
from birdie.learning.policy import ContextualGaussianPolicy, PolicyInfo


def _contexts(n=200, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal([1.0, 0.5, 1.2, -6.0, 0.3, 1.0], [0.2, 0.3, 0.1, 0.5, 0.4, 0.3], size=(n, 6))


def _policy(seed=0, covariance_type="full", n_features=40):
    rng = np.random.default_rng(seed)
    features = RandomFourierFeatures.from_contexts(_contexts(), n_features, rng)
    policy = ContextualGaussianPolicy.initial(
        features, rng.normal(size=4), 0.3, covariance_type=covariance_type
    )
    params = policy.params() + 0.05 * rng.normal(size=policy.n_params)
    return policy.with_params(params).with_info(
        PolicyInfo(
            name="test",
            version=7,
            gamma=2.5,
            algorithm="ppo",
            stamp_ns=123,
            iteration=6,
            last_episode_id=(0xDEADBEEF << 32) | 41,
        )
    )


def test_bandwidth_is_the_average_pairwise_distance_of_normalised_contexts():
    """from_contexts picks ν = mean pairwise distance after (s − mean)/std (Rajeswaran et al. 2017), as scipy's pdist."""
    contexts = _contexts()
    features = RandomFourierFeatures.from_contexts(contexts, 10, np.random.default_rng(1))
    normalised = (contexts - contexts.mean(axis=0)) / contexts.std(axis=0)
    assert features.bandwidth == pytest.approx(pdist(normalised).mean(), rel=1e-10)
    assert average_pairwise_distance(normalised) == pytest.approx(
        pdist(normalised).mean(), rel=1e-10
    )


def test_features_approximate_the_gaussian_kernel():
    """φ(s)ᵀφ(s') → exp(−|s_n − s_n'|² / 2ν²) with 20 000 features, within 0.03."""
    contexts = _contexts(30)
    features = RandomFourierFeatures.from_contexts(
        contexts, 20_000, np.random.default_rng(2), append_bias=False
    )
    phi = features(contexts)
    normalised = (contexts - features.offset) / features.scale
    distance2 = np.sum((normalised[:, None] - normalised[None]) ** 2, axis=-1)
    np.testing.assert_allclose(
        phi @ phi.T, np.exp(-distance2 / (2 * features.bandwidth**2)), atol=0.03
    )


def test_features_follow_the_proto_formula_and_shapes():
    """φ(s) = sqrt(2/D) cos(W s_n + b) with a trailing 1; one context gives a vector, a batch a matrix."""
    policy = _policy()
    f = policy.features
    s = _contexts(5, seed=3)
    expected = np.sqrt(2 / f.n_features) * np.cos(
        ((s - f.offset) / f.scale) @ f.weights.T + f.phases
    )
    np.testing.assert_allclose(f(s)[:, :-1], expected, rtol=1e-12)
    assert (f(s)[:, -1] == 1.0).all()
    assert f(s[0]).shape == (f.feature_dim,)
    assert policy.mean(s[0]).shape == (4,)
    assert policy.sample(s, np.random.default_rng(0)).shape == (5, 4)
    with pytest.raises(ShapeError, match=r"\(5, 3\)"):
        f(s[:, :3])


@pytest.mark.parametrize("covariance_type", ["diagonal", "full"])
def test_policy_score_matches_finite_differences(covariance_type):
    """∇_ω log π(θ|s) equals central differences of log_prob (M and covariance parameters)."""
    policy = _policy(4, covariance_type, n_features=5)
    s = _contexts(6, seed=5)
    theta = policy.sample(s, np.random.default_rng(6))
    params = policy.params()
    h = 1e-6
    fd = np.array(
        [
            (
                policy.with_params(params + h * e).log_prob(theta, s)
                - policy.with_params(params - h * e).log_prob(theta, s)
            )
            / (2 * h)
            for e in np.eye(params.size)
        ]
    ).T
    np.testing.assert_allclose(policy.score(theta, s), fd, rtol=1e-5, atol=1e-6)


def test_policy_fisher_matches_monte_carlo():
    """The Kronecker-form Fisher equals E_s E_θ[score scoreᵀ] over the same contexts within 0.05 (normalised)."""
    policy = _policy(7, "full", n_features=3)
    rng = np.random.default_rng(8)
    s = _contexts(50, seed=9)
    repeats = np.repeat(s, 4000, axis=0)
    score = policy.score(policy.sample(repeats, rng), repeats)
    monte_carlo = score.T @ score / score.shape[0]
    fisher = policy.fisher(s)
    scale = np.sqrt(np.outer(np.diag(fisher), np.diag(fisher)))
    np.testing.assert_allclose(fisher / scale, monte_carlo / scale, atol=0.05)


def test_weighted_fit_recovers_a_mean_linear_in_the_features_and_the_noise():
    """θ = Mᵀφ(s) + θ₀ + noise: fit() recovers M within 5 % and Σ within 10 %."""
    truth = _policy(10, "full", n_features=8)
    s = _contexts(20_000, seed=11)
    theta = truth.sample(s, np.random.default_rng(12))
    start = ContextualGaussianPolicy.initial(truth.features, truth.theta_offset, 1.0)
    fitted = start.fit(theta, np.ones(theta.shape[0]), s, ridge=0.0)
    probe = _contexts(100, seed=13)
    np.testing.assert_allclose(
        fitted.mean(probe), truth.mean(probe), atol=0.05 * np.abs(truth.mean(probe)).max()
    )
    np.testing.assert_allclose(
        fitted.covariance, truth.covariance, atol=0.1 * truth.covariance.max()
    )


def test_kl_is_zero_for_itself_and_matches_monte_carlo():
    """E_s KL(π₁‖π₂) equals the Monte-Carlo mean of log π₁ − log π₂ (contexts shared)."""
    p, q = _policy(14), _policy(15)
    q = ContextualGaussianPolicy(
        features=p.features,
        mean_weights=q.mean_weights,
        cholesky=q.cholesky,
        theta_offset=p.theta_offset,
    )
    s = np.repeat(_contexts(20, seed=16), 5000, axis=0)
    theta = p.sample(s, np.random.default_rng(17))
    assert p.kl(q, s) == pytest.approx(
        np.mean(p.log_prob(theta, s) - q.log_prob(theta, s)), rel=0.03
    )
    assert p.kl(p, s) == pytest.approx(0.0, abs=1e-12)


def test_proto_round_trip_preserves_the_distribution_and_provenance():
    """to_proto → bytes → from_proto gives the same means, Cholesky factor and info; field layouts follow birdie.proto."""
    policy = _policy(18)
    message = birdie_pb2.Policy.FromString(policy.to_proto().SerializeToString())
    assert (
        message.theta_dim == 4
        and message.features.n_features == 40
        and message.features.append_bias
    )
    assert len(message.mean_weights) == 41 * 4 and len(message.covariance_cholesky) == 16
    np.testing.assert_array_equal(np.reshape(message.mean_weights, (41, 4)), policy.mean_weights)
    again = ContextualGaussianPolicy.from_proto(message)
    s = _contexts(10, seed=19)
    np.testing.assert_array_equal(again.mean(s), policy.mean(s))
    np.testing.assert_array_equal(again.cholesky, policy.cholesky)
    assert again.info == policy.info


@pytest.mark.parametrize("suffix", [".json", ".npz", ".pb"])
def test_save_and_load_round_trip(tmp_path, suffix):
    """save() then load() reproduces the policy exactly in each file format."""
    policy = _policy(20)
    path = policy.save(tmp_path / f"policy{suffix}")
    again = ContextualGaussianPolicy.load(path)
    s = _contexts(10, seed=21)
    np.testing.assert_array_equal(again.mean(s), policy.mean(s))
    np.testing.assert_array_equal(again.cholesky, policy.cholesky)
    assert again.info == policy.info


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_files_without_the_learner_provenance_load_with_zeros(tmp_path, suffix):
    """A .json or .npz policy without `iteration` and `last_episode_id` (as the shipped
    default policy is stored) loads, with both 0 and the rest of its provenance kept."""
    policy = _policy(23)
    path = policy.save(tmp_path / f"policy{suffix}")
    if suffix == ".json":
        data = json.loads(path.read_text())
        del data["iteration"], data["last_episode_id"]
        path.write_text(json.dumps(data))
    else:
        with np.load(path) as archive:
            arrays = {k: archive[k] for k in archive.files}
        del arrays["iteration"], arrays["last_episode_id"]
        np.savez(path, **arrays)
    again = ContextualGaussianPolicy.load(path)
    assert again.info.iteration == 0 and again.info.last_episode_id == 0
    assert again.info.version == 7 and again.info.algorithm == "ppo"
    np.testing.assert_array_equal(again.mean_weights, policy.mean_weights)


def test_malformed_stored_policies_are_refused(tmp_path):
    """A wrong suffix, a wrong format tag, a truncated matrix or a message without features raise PolicyFormatError."""
    policy = _policy(22)
    with pytest.raises(PolicyFormatError, match="must end in"):
        policy.save(tmp_path / "policy.txt")
    path = policy.save(tmp_path / "policy.json")
    data = json.loads(path.read_text())
    data["format"] = "something-else"
    path.write_text(json.dumps(data))
    with pytest.raises(PolicyFormatError, match=r"not a birdie\.Policy"):
        ContextualGaussianPolicy.load(path)
    message = policy.to_proto()
    del message.mean_weights[-1]
    with pytest.raises(PolicyFormatError, match="malformed"):
        ContextualGaussianPolicy.from_proto(message)
    with pytest.raises(PolicyFormatError, match="features"):
        ContextualGaussianPolicy.from_proto(birdie_pb2.Policy(theta_dim=2))


def test_policy_and_learners_import_without_matplotlib_or_tqdm():
    """The controller can load policies and run learners without the plotting and progress-bar stack."""
    import subprocess
    import sys

    code = (
        "import sys; import birdie.learning.policy_io, birdie.learning.algorithms; "
        "assert 'matplotlib' not in sys.modules and 'tqdm' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_natural_direction_solves_the_fisher_system():
    """The block-structured F⁻¹g satisfies F (F⁻¹g) = g when there are more contexts than features."""
    policy = _policy(23, "full", n_features=6)
    s = _contexts(40, seed=24)
    g = np.random.default_rng(25).normal(size=policy.n_params)
    np.testing.assert_allclose(
        policy.fisher(s) @ policy.natural_direction(g, s), g, rtol=1e-8, atol=1e-10
    )


def test_constant_context_dimension_is_not_amplified() -> None:
    """A context dimension that is constant up to round-off (x = x_hit) gets scale 1, so a
    1e-12 change of it leaves the features unchanged to 1e-9."""
    import numpy as np

    from birdie.learning.features import RandomFourierFeatures

    rng = np.random.default_rng(0)
    contexts = rng.normal(size=(400, 3))
    contexts[:, 0] = 0.7 + rng.normal(scale=1e-16, size=400)
    features = RandomFourierFeatures.from_contexts(contexts, 50, np.random.default_rng(1))
    assert features.scale[0] == 1.0
    s = contexts[0].copy()
    shifted = s.copy()
    shifted[0] += 1e-12
    assert np.max(np.abs(features(s) - features(shifted))) < 1e-9
