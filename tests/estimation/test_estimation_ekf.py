"""Shuttle EKF: Jacobian vs finite differences, nonlinear predict, update vs the closed form."""

from __future__ import annotations

import numpy as np
import pytest
from shuttle_truth import random_serve

from birdie.estimation.ekf import EkfConfig, ShuttleEkf
from birdie.estimation.errors import ConfigError, StateError
from birdie.estimation.flight import FlightModel
from birdie.estimation.noise import ProcessNoise
from birdie.estimation.observation import Observation

MODEL = FlightModel()


def _filter(config: EkfConfig | None = None) -> ShuttleEkf:
    mean = MODEL.state(np.array([7.0, 0.1, 1.4]), np.array([-18.0, 0.5, 3.0]))
    covariance = np.diag([1e-4, 1e-4, 1e-4, 0.04, 0.04, 0.04, 1e-3])
    return ShuttleEkf(
        model=MODEL, config=config or EkfConfig(), stamp_ns=0, mean=mean, covariance=covariance
    )


def _observation(stamp_ns: int, position, std: float = 0.002) -> Observation:
    return Observation(
        stamp_ns=stamp_ns, position=np.asarray(position), covariance=np.eye(3) * std**2
    )


def test_transition_is_the_jacobian_of_the_discrete_step():
    """F used by predict equals finite differences of the one-step transition at the prior."""
    ekf = _filter()
    prior = ekf.mean
    ekf.predict_to(5_000_000)
    eps = 1e-6
    numeric = np.empty((7, 7))
    for i in range(7):
        delta = np.zeros(7)
        delta[i] = eps
        numeric[:, i] = (
            MODEL.step_with_stm(prior + delta, 0.005).state
            - MODEL.step_with_stm(prior - delta, 0.005).state
        ) / (2 * eps)
    np.testing.assert_allclose(ekf.transition, numeric, rtol=1e-6, atol=1e-9)


def test_predict_is_nonlinear_and_covariance_is_f_p_ft_plus_q():
    """The mean follows the drag ODE (not the linear F x), and P = F P Fᵀ + Q in one sub-step."""
    config = EkfConfig(max_step_s=0.01)
    ekf = _filter(config)
    prior_mean, prior_cov = ekf.mean, ekf.covariance
    ekf.predict_to(8_000_000)
    expected_mean = MODEL.propagate(prior_mean, 0.008, max_step=0.01).state
    np.testing.assert_allclose(ekf.mean, expected_mean, atol=1e-12)
    linear_mean = ekf.transition @ prior_mean
    assert np.abs(linear_mean - expected_mean).max() > 1e-3
    f = ekf.transition
    expected_cov = f @ prior_cov @ f.T + config.process_noise.discrete(0.008)
    np.testing.assert_allclose(ekf.covariance, expected_cov, rtol=1e-12, atol=1e-18)


def test_update_matches_the_closed_form_kalman_update():
    """Fusing a position gives K = P Hᵀ (H P Hᵀ + R)⁻¹ and x + K r, P − K S Kᵀ."""
    ekf = _filter()
    mean, cov = ekf.mean, ekf.covariance
    r = np.diag([4e-6, 9e-6, 1e-6])
    z = mean[0:3] + np.array([0.004, -0.002, 0.001])
    ekf.update(Observation(stamp_ns=0, position=z, covariance=r))
    h = np.hstack((np.eye(3), np.zeros((3, 4))))
    s = h @ cov @ h.T + r
    gain = cov @ h.T @ np.linalg.inv(s)
    np.testing.assert_allclose(ekf.mean, mean + gain @ (z - mean[0:3]), atol=1e-12)
    np.testing.assert_allclose(ekf.covariance, cov - gain @ s @ gain.T, atol=1e-14)


def test_innovation_distance_is_the_mahalanobis_distance():
    """distance2 = rᵀ S⁻¹ r with S = P_pp + R."""
    ekf = _filter()
    obs = _observation(0, ekf.mean[0:3] + np.array([0.01, 0.0, -0.01]))
    innovation = ekf.innovation(obs)
    s = ekf.covariance[0:3, 0:3] + obs.covariance
    assert innovation.distance2 == pytest.approx(
        innovation.residual @ np.linalg.inv(s) @ innovation.residual
    )


def test_an_observation_at_the_gate_edge_moves_the_estimate_less_than_the_gate():
    """Fusing an observation on the 99.73 % χ²(3) gate boundary shifts the position by less
    than the gate radius in the innovation metric (the shift is P_pp S⁻¹ r, P_pp < S)."""
    gate = 14.16
    ekf = _filter()
    ekf.predict_to(5_000_000)
    probe = _observation(5_000_000, ekf.mean[0:3])
    s = ekf.innovation(probe).covariance
    for direction in np.eye(3):
        ekf_copy = _filter()
        ekf_copy.predict_to(5_000_000)
        prior = ekf_copy.mean[0:3]
        edge = prior + np.linalg.cholesky(s) @ direction * np.sqrt(gate)
        assert ekf_copy.innovation(_observation(5_000_000, edge)).distance2 == pytest.approx(gate)
        ekf_copy.update(_observation(5_000_000, edge))
        shift = ekf_copy.mean[0:3] - prior
        assert 0.1 * gate < shift @ np.linalg.solve(s, shift) < gate


def test_filter_is_consistent_on_a_simulated_flight():
    """With q = 0 on exact-model data, the mean normalised innovation is ≈ 3 (χ², 3 dof) and
    the final state error is consistent with the covariance (NEES over serves ≈ 7)."""
    rng = np.random.default_rng(3)
    config = EkfConfig(process_noise=ProcessNoise(acceleration_density=0.0, drag_density=0.0))
    nis, nees = [], []
    for _ in range(20):
        serve = random_serve(rng)
        stamps = np.arange(0.0, serve.crossing_time_s, 0.005)
        obs = [
            _observation(round(t * 1e9), serve.position(t) + rng.normal(0.0, 0.002, 3))
            for t in stamps
        ]
        ekf = ShuttleEkf.from_observations(obs[0], obs[1], model=MODEL, config=config)
        for o in obs[2:]:
            ekf.predict_to(o.stamp_ns)
            nis.append(ekf.innovation(o).distance2)
            ekf.update(o)
        truth = np.concatenate((serve.solution.sol(stamps[-1]), [1.0 / 4.96]))
        error = ekf.mean - truth
        nees.append(error @ np.linalg.solve(ekf.covariance, error))
    assert 2.7 < np.mean(nis) < 3.3
    assert 4.0 < np.mean(nees) < 10.0


def test_two_point_start_recovers_the_velocity():
    """Two noise-free observations 5 ms apart give the velocity at the second to < 2 cm/s."""
    serve = random_serve(np.random.default_rng(1))
    first = _observation(0, serve.position(0.0))
    second = _observation(5_000_000, serve.position(0.005))
    ekf = ShuttleEkf.from_observations(first, second, model=MODEL, config=EkfConfig())
    np.testing.assert_allclose(ekf.mean[3:6], serve.solution.sol(0.005)[3:6], atol=0.02)
    assert ekf.stamp_ns == 5_000_000
    q = EkfConfig().process_noise.acceleration_density
    assert ekf.covariance[3, 3] == pytest.approx(2 * 0.002**2 / 0.005**2 + q * 0.005)


def test_predicting_backwards_and_bad_config_are_errors():
    """predict_to an earlier stamp is a StateError; out-of-range tuning a ConfigError;
    non-PD, asymmetric covariances and non-integer stamps are StateErrors."""
    ekf = _filter()
    ekf.predict_to(10_000_000)
    with pytest.raises(StateError, match="backwards"):
        ekf.predict_to(5_000_000)
    with pytest.raises(ConfigError, match="drag_prior_relative_std"):
        EkfConfig(drag_prior_relative_std=2.0)
    with pytest.raises(ConfigError, match="max_step_s"):
        EkfConfig(max_step_s=0.0)
    with pytest.raises(ConfigError, match="acceleration_density"):
        ProcessNoise(acceleration_density=-1.0)
    with pytest.raises(StateError, match="positive definite"):
        Observation(stamp_ns=0, position=np.zeros(3), covariance=-np.eye(3))
    with pytest.raises(StateError, match="symmetric"):
        Observation(
            stamp_ns=0, position=np.zeros(3), covariance=np.eye(3) + np.triu(np.ones((3, 3)), 1)
        )
    with pytest.raises(StateError, match="integer"):
        Observation(stamp_ns=0.5, position=np.zeros(3), covariance=np.eye(3))


def test_gated_update_gates_and_fuses_like_distance2_and_update():
    """gated_update (one S⁻¹ for gate and gain) accepts exactly the observations whose
    distance2 is within the gate, and fuses them as update does (to round-off)."""
    rng = np.random.default_rng(8)
    gate = 14.16
    accepted = 0
    predicted = _filter()
    predicted.predict_to(5_000_000)
    for _ in range(200):
        position = predicted.position + rng.normal(scale=0.02, size=3)
        obs = _observation(5_000_000, position, std=rng.uniform(0.001, 0.01))
        reference, gated = _filter(), _filter()
        reference.predict_to(obs.stamp_ns)
        inside = reference.distance2(obs) <= gate
        assert gated.gated_update(obs, gate) == inside
        if inside:
            accepted += 1
            reference.update(obs)
        np.testing.assert_allclose(gated.mean, reference.mean, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(gated.covariance, reference.covariance, rtol=1e-9, atol=1e-18)
    assert 20 < accepted < 180


def test_add_discrete_adds_exactly_the_discrete_process_noise():
    """ProcessNoise.add_discrete(P, h) leaves P + discrete(h), bit for bit."""
    rng = np.random.default_rng(2)
    noise = ProcessNoise(acceleration_density=0.3, drag_density=1e-3)
    for h in (0.001, 0.04, -0.02):
        base = rng.normal(size=(7, 7))
        added = base.copy()
        noise.add_discrete(added, h)
        np.testing.assert_array_equal(added, base + noise.discrete(h))


def test_observation_from_message_checks_like_the_constructor():
    """from_msg's plain-float checks reject what the constructor rejects and keep the
    symmetric part of an almost symmetric covariance."""
    from birdie.bus.schemas import birdie_pb2

    def message(covariance, position=(1.0, 2.0, 3.0)):
        msg = birdie_pb2.BallObservation(stamp_ns=5, covariance=list(np.ravel(covariance)))
        msg.position.x, msg.position.y, msg.position.z = position
        return msg

    cov = np.array([[4e-6, 1e-7, 0.0], [1.0000001e-7, 5e-6, 2e-7], [0.0, 2e-7, 6e-6]])
    obs = Observation.from_msg(message(cov))
    built = Observation(stamp_ns=5, position=np.array([1.0, 2.0, 3.0]), covariance=cov)
    np.testing.assert_array_equal(obs.covariance, built.covariance)
    np.testing.assert_array_equal(obs.position, built.position)
    for bad, match in (
        (-np.eye(3), "positive definite"),
        (np.diag([1.0, -1.0, 1.0]), "positive definite"),
        (np.eye(3) + np.triu(np.ones((3, 3)), 1), "symmetric"),
        (np.diag([1.0, np.nan, 1.0]), "finite"),
    ):
        with pytest.raises(StateError, match=match):
            Observation.from_msg(message(bad))
        with pytest.raises(StateError, match=match):
            Observation(stamp_ns=0, position=np.zeros(3), covariance=bad)
    with pytest.raises(StateError, match="finite"):
        Observation.from_msg(message(np.eye(3), position=(1.0, np.inf, 0.0)))
