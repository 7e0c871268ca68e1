"""Hitting-plane predictor vs scipy's event location, covariance vs Monte Carlo, bad cases."""

from __future__ import annotations

import numpy as np
import pytest
from shuttle_truth import X_HIT, plane_crossing, random_serve

from birdie.bus.schemas import birdie_pb2
from birdie.estimation.errors import ConfigError, StateError
from birdie.estimation.flight import FlightModel
from birdie.estimation.intercept import InterceptConfig, InterceptPredictor
from birdie.estimation.noise import ProcessNoise

MODEL = FlightModel()
NO_NOISE = ProcessNoise(acceleration_density=0.0, drag_density=0.0)


def _states(n: int, seed: int, kind: str = "flat") -> list[np.ndarray]:
    """Flight states [p, v, k] of random serves, 50 ms to 2 s before they reach the plane."""
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        serve = random_serve(rng, kind)
        t = serve.crossing_time_s - rng.uniform(0.05, min(2.0, serve.crossing_time_s))
        states.append(np.concatenate((serve.solution.sol(t), [1.0 / 4.96])))
    return states


@pytest.mark.parametrize("kind", ["flat", "lob"])
def test_prediction_matches_scipy_event_location(kind):
    """Crossing time within 0.01 ms, position and velocity within 0.1 mm (/s) of DOP853,
    for drives and lobs (through the apex) up to 2 s before the crossing."""
    predictor = InterceptPredictor(MODEL, InterceptConfig())
    for state in _states(30, seed=11, kind=kind):
        prediction = predictor.predict(state, np.eye(7) * 1e-8)
        t_ref, y_ref = plane_crossing(state)
        assert prediction.valid, prediction.reason
        assert abs(prediction.time_to_plane_s - t_ref) < 1e-5
        np.testing.assert_allclose(prediction.position, y_ref[0:3], atol=1e-4)
        np.testing.assert_allclose(prediction.velocity, y_ref[3:6], atol=1e-4)
        assert prediction.position[0] == pytest.approx(X_HIT, abs=1e-9)


def test_prediction_with_another_plane_and_drag():
    """x_hit and the state's k are honoured: agrees with scipy for x_hit = 1.2, L = 3.5 m."""
    predictor = InterceptPredictor(MODEL, InterceptConfig(x_hit=1.2))
    state = np.array([6.5, 0.2, 1.3, -20.0, 0.5, 5.0, 1.0 / 3.5])
    prediction = predictor.predict(state, np.zeros((7, 7)))
    t_ref, y_ref = plane_crossing(state, x_hit=1.2, drag_length=3.5)
    assert abs(prediction.time_to_plane_s - t_ref) < 1e-5
    np.testing.assert_allclose(prediction.position, y_ref[0:3], atol=1e-4)
    assert prediction.drag_length == pytest.approx(3.5)


def _monte_carlo_crossings(samples: np.ndarray, dt: float = 5e-4) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised RK4 of each sample (N, 7) until x <= X_HIT; crossing times and states (N, 6)
    by cubic Hermite interpolation of each coordinate inside the crossing step."""

    def rate(x: np.ndarray) -> np.ndarray:
        v = x[:, 3:6]
        speed = np.linalg.norm(v, axis=1, keepdims=True)
        a = -x[:, 6:7] * speed * v
        a[:, 2] -= 9.81
        return np.hstack((v, a, np.zeros((x.shape[0], 1))))

    x = samples.copy()
    t = 0.0
    times = np.full(x.shape[0], np.nan)
    crossing = np.full((x.shape[0], 6), np.nan)
    while np.isnan(times).any():
        k1 = rate(x)
        k2 = rate(x + 0.5 * dt * k1)
        k3 = rate(x + 0.5 * dt * k2)
        k4 = rate(x + dt * k3)
        new = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        hit = np.isnan(times) & (new[:, 0] <= X_HIT)
        if hit.any():
            theta = (x[hit, 0] - X_HIT) / (x[hit, 0] - new[hit, 0])
            for _ in range(5):
                f0, f1 = rate(x[hit]), rate(new[hit])
                h00, h10 = 2 * theta**3 - 3 * theta**2 + 1, theta**3 - 2 * theta**2 + theta
                h01, h11 = -2 * theta**3 + 3 * theta**2, theta**3 - theta**2
                value = (
                    h00 * x[hit, 0] + h10 * dt * f0[:, 0] + h01 * new[hit, 0] + h11 * dt * f1[:, 0]
                )
                slope = (
                    (6 * theta**2 - 6 * theta) * (x[hit, 0] - new[hit, 0])
                    + (3 * theta**2 - 4 * theta + 1) * dt * f0[:, 0]
                    + (3 * theta**2 - 2 * theta) * dt * f1[:, 0]
                )
                theta -= (value - X_HIT) / slope
            f0, f1 = rate(x[hit]), rate(new[hit])
            h00, h10 = 2 * theta**3 - 3 * theta**2 + 1, theta**3 - 2 * theta**2 + theta
            h01, h11 = -2 * theta**3 + 3 * theta**2, theta**3 - theta**2
            interp = (
                h00[:, None] * x[hit, 0:6]
                + h10[:, None] * dt * f0[:, 0:6]
                + h01[:, None] * new[hit, 0:6]
                + h11[:, None] * dt * f1[:, 0:6]
            )
            times[hit] = t + theta * dt
            crossing[hit] = interp
        x, t = new, t + dt
    return times, crossing


def test_plane_covariance_and_time_variance_match_monte_carlo():
    """At small covariance the linearised plane covariance and crossing-time variance agree
    with 6000 propagated samples to within 10 % (standard deviations within 5 %), and the
    sample means agree with the predicted crossing within 4 standard errors."""
    state = np.array([5.0, 0.1, 1.4, -14.0, 0.4, 3.0, 1.0 / 4.96])
    std = np.array([2e-3, 2e-3, 2e-3, 0.03, 0.03, 0.03, 0.01 / 4.96])
    rng = np.random.default_rng(5)
    correlation = np.eye(7)
    correlation[0, 3] = correlation[3, 0] = 0.6
    correlation[2, 5] = correlation[5, 2] = -0.4
    covariance = correlation * np.outer(std, std)
    prediction = InterceptPredictor(MODEL, InterceptConfig(process_noise=NO_NOISE)).predict(
        state, covariance
    )
    samples = rng.multivariate_normal(state, covariance, size=6000)
    times, crossing = _monte_carlo_crossings(samples)
    standard_error = 4.0 / np.sqrt(len(times))
    assert abs(np.mean(times) - prediction.time_to_plane_s) < standard_error * np.std(times)
    mean_error = crossing.mean(axis=0) - np.concatenate((prediction.position, prediction.velocity))
    assert np.all(np.abs(mean_error) <= standard_error * crossing.std(axis=0) + 1e-9)
    assert np.var(times) == pytest.approx(prediction.time_variance_s2, rel=0.1)
    sample_cov = np.cov(crossing[:, 1:6].T)
    predicted = prediction.covariance[1:6, 1:6]
    np.testing.assert_allclose(np.sqrt(np.diag(sample_cov)), np.sqrt(np.diag(predicted)), rtol=0.05)
    np.testing.assert_allclose(
        sample_cov,
        predicted,
        atol=0.1 * np.sqrt(np.outer(np.diag(predicted), np.diag(predicted))).max(),
    )
    np.testing.assert_array_equal(prediction.covariance[0], np.zeros(6))


def test_coarser_covariance_steps_keep_the_mean_and_move_the_spread_by_under_one_percent():
    """covariance_substeps changes only the covariance's steps: the crossing is identical
    and the plane standard deviations stay within 1 % of those with one step per mean step."""
    covariance = np.diag([4e-6, 4e-6, 4e-6, 1e-3, 1e-3, 1e-3, 1e-6])
    for state in _states(5, seed=6, kind="lob") + _states(5, seed=6):
        fine = InterceptPredictor(MODEL, InterceptConfig(covariance_substeps=1)).predict(
            state, covariance
        )
        coarse = InterceptPredictor(MODEL, InterceptConfig()).predict(state, covariance)
        assert coarse.time_to_plane_s == fine.time_to_plane_s
        np.testing.assert_array_equal(coarse.position, fine.position)
        np.testing.assert_allclose(
            np.sqrt(np.diag(coarse.covariance)[1:]),
            np.sqrt(np.diag(fine.covariance)[1:]),
            rtol=0.01,
        )
        assert coarse.time_variance_s2 == pytest.approx(fine.time_variance_s2, rel=0.02)


def test_process_noise_only_adds_uncertainty():
    """With process noise the plane covariance exceeds the noise-free one (PSD difference)."""
    state = _states(1, seed=2)[0]
    covariance = np.eye(7) * 1e-6
    quiet = InterceptPredictor(MODEL, InterceptConfig(process_noise=NO_NOISE)).predict(
        state, covariance
    )
    noisy = InterceptPredictor(
        MODEL, InterceptConfig(process_noise=ProcessNoise(acceleration_density=0.5))
    ).predict(state, covariance)
    assert np.linalg.eigvalsh(noisy.covariance - quiet.covariance).min() > -1e-12
    assert np.trace(noisy.covariance) > 1.5 * np.trace(quiet.covariance)
    assert noisy.time_variance_s2 > quiet.time_variance_s2


@pytest.mark.parametrize(
    ("state", "reason"),
    [
        ([5.0, 0.0, 1.5, 10.0, 0.0, 2.0], "moving away"),
        ([0.5, 0.0, 1.5, -10.0, 0.0, 2.0], "past the plane"),
        ([5.0, 0.0, 0.3, -5.0, 0.0, -3.0], "lands before the plane"),
        ([5.0, 0.0, 200.0, -0.05, 0.0, 0.0], "does not reach the plane"),
    ],
)
def test_no_crossing_is_reported_with_a_reason(state, reason):
    """States that never cross the plane give valid=False and say why."""
    prediction = InterceptPredictor(MODEL, InterceptConfig()).predict(
        np.array([*state, 1.0 / 4.96]), np.eye(7) * 1e-6, stamp_ns=7
    )
    assert not prediction.valid
    assert reason in prediction.reason
    msg = prediction.to_msg(track_id=3)
    assert msg.valid is False and reason in msg.reason and msg.stamp_ns == 7


def test_to_msg_carries_the_prediction():
    """The protobuf Intercept holds the stamps, plane state and a 36-entry covariance."""
    state = _states(1, seed=4)[0]
    prediction = InterceptPredictor(MODEL, InterceptConfig()).predict(
        state, np.eye(7) * 1e-6, stamp_ns=1_000_000_000
    )
    msg = prediction.to_msg(track_id=9, source_stamp_ns=123)
    decoded = birdie_pb2.Intercept.FromString(msg.SerializeToString())
    assert decoded.valid and decoded.track_id == 9 and decoded.source_stamp_ns == 123
    assert decoded.hit_stamp_ns == 1_000_000_000 + round(prediction.time_to_plane_s * 1e9)
    assert (
        decoded.position.y == prediction.position[1]
        and decoded.velocity.x == prediction.velocity[0]
    )
    np.testing.assert_array_equal(np.array(decoded.covariance).reshape(6, 6), prediction.covariance)
    assert decoded.time_variance_s2 == prediction.time_variance_s2 > 0.0


def test_bad_inputs_and_config_are_rejected():
    """Wrong shapes and out-of-range configuration raise errors that name the problem."""
    predictor = InterceptPredictor(MODEL, InterceptConfig())
    with pytest.raises(StateError, match=r"\(7,\)"):
        predictor.predict(np.zeros(6), np.eye(7))
    with pytest.raises(StateError, match="covariance"):
        predictor.predict(np.array([5.0, 0, 1, -5, 0, 0, 0.2]), np.eye(6))
    with pytest.raises(ConfigError, match="step_fraction"):
        InterceptConfig(step_fraction=0.0)
    with pytest.raises(ConfigError, match="covariance_substeps"):
        InterceptConfig(covariance_substeps=0)
    with pytest.raises(ConfigError, match="x_hit"):
        InterceptConfig(x_hit=float("nan"))
