"""The compiled EKF kernels against filterpy's own ExtendedKalmanFilter predict and update.

filterpy is the reference: its ``predict`` (``predict_x`` overridden by the drag flow,
then P = F P Fᵀ + Q) and its ``update`` (Joseph form, H = [I 0], no gate). On random
states the compiled kernels agree with it to rounding: x and F exactly (the same RK4
step), P of the predict to a relative 1e-12, x, K and P of the update to a relative 1e-9,
1e-9 and 1e-8 (filterpy inverts S where the kernel solves it).
"""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from shuttle_truth import random_serve

from birdie.estimation import compiled
from birdie.estimation.ekf import EkfConfig, ShuttleEkf
from birdie.estimation.errors import ConfigError
from birdie.estimation.estimator import EstimatorConfig
from birdie.estimation.flight import FlightModel
from birdie.estimation.noise import ProcessNoise
from birdie.estimation.observation import Observation

MODEL = FlightModel()
H = np.hstack([np.eye(3), np.zeros((3, 4))])


class FilterpyDrag(ExtendedKalmanFilter):
    """filterpy's EKF, its predict_x the RK4 step of the drag ODE with F its Jacobian."""

    def __init__(self, step_s: float) -> None:
        super().__init__(dim_x=7, dim_z=3)
        self.step_s = step_s

    def predict_x(self, u: object = 0) -> None:
        flow = MODEL.step_with_stm(self.x[:, 0], self.step_s)
        self.x, self.F = flow.state.reshape(7, 1), flow.stm


def _state_and_covariance(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    state = MODEL.state(rng.uniform(-1, 6, 3), rng.uniform(-20, 20, 3))
    state[6] *= rng.uniform(0.5, 1.5)
    a = rng.normal(size=(7, 7)) * 1e-2
    return state, a @ a.T + np.eye(7) * 1e-6


def test_compiled_predict_is_filterpys_predict() -> None:
    """On 100 random states, steps and process noises the compiled predict gives
    filterpy's x, F (exactly) and P = F P Fᵀ + Q (relative 1e-12)."""
    rng = np.random.default_rng(11)
    for _ in range(100):
        state, covariance = _state_and_covariance(rng)
        h = rng.uniform(1e-4, 0.02)
        q = ProcessNoise(
            acceleration_density=rng.uniform(0, 1e-2), drag_density=rng.uniform(0, 1e-4)
        ).discrete(h)
        reference = FilterpyDrag(h)
        reference.x, reference.P, reference.Q = state.reshape(7, 1).copy(), covariance.copy(), q
        reference.predict()
        x, p, f = state.copy(), covariance.copy(), np.empty((7, 7))
        compiled.ekf_predict(x, p, f, q, MODEL.gravity, h)
        np.testing.assert_array_equal(x, reference.x[:, 0])
        np.testing.assert_array_equal(f, reference.F)
        np.testing.assert_allclose(p, reference.P, rtol=1e-12, atol=1e-18)
        assert not np.allclose(p, covariance, rtol=1e-6)  # the step moved P


def test_compiled_ungated_update_is_filterpys_update() -> None:
    """On 200 random states and observations the compiled update without a gate gives
    filterpy's update: x (relative 1e-9), K (1e-9), P (1e-8)."""
    rng = np.random.default_rng(12)
    for _ in range(200):
        state, covariance = _state_and_covariance(rng)
        b = rng.normal(size=(3, 3)) * 3e-3
        r_cov = b @ b.T + np.eye(3) * 1e-6
        z = state[0:3] + rng.normal(size=3) * 0.05
        reference = FilterpyDrag(0.0)
        reference.x, reference.P = state.reshape(7, 1).copy(), covariance.copy()
        reference.update(z.reshape(3, 1), lambda x: H, lambda x: x[0:3], R=r_cov)
        x, p, k = state.copy(), covariance.copy(), np.zeros((7, 3))
        fused, _ = compiled.ekf_gated_update(x, p, z, r_cov, np.inf, k)
        assert fused
        expected = reference.x[:, 0].copy()
        expected[6] = max(expected[6], 0.0)  # the kernel keeps k = 1/L >= 0
        np.testing.assert_allclose(x, expected, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(k, reference.K, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(p, reference.P, rtol=1e-8, atol=1e-15)
        assert np.abs(x - state).max() > 1e-4  # the update moved x


def _flight(kernels: str, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """Mean, covariance and gate decision after each observation of one noisy serve."""
    serve = random_serve(rng)
    stamps = np.arange(0.0, serve.crossing_time_s, 0.005)
    observations = [
        Observation(
            stamp_ns=round(t * 1e9),
            position=serve.position(t) + rng.normal(0.0, 0.002, 3) + (0.5 if i % 7 == 3 else 0),
            covariance=np.eye(3) * 0.002**2,
        )
        for i, t in enumerate(stamps)
    ]
    config = EkfConfig(kernels=kernels)
    ekf = ShuttleEkf.from_observations(observations[0], observations[1], model=MODEL, config=config)
    history = []
    for observation in observations[2:]:
        fused = ekf.gated_update(observation, 16.0)
        history.append((ekf.mean, ekf.covariance, fused))
    return history


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_shuttle_ekf_on_filterpy_tracks_as_the_compiled_one(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """ShuttleEkf with kernels="filterpy" (filterpy's predict and update, the same gate)
    gives the compiled filter's gate decisions, means (1e-9 m, m/s, 1/m) and covariances
    (relative 1e-6) over a serve with outliers, every observation."""
    compiled_run = _flight("compiled", np.random.default_rng(seed))
    calls = {"predict": 0, "update": 0}
    for name in calls:
        original = getattr(ExtendedKalmanFilter, name)

        def counted(self, *args, _name=name, _original=original, **kwargs):
            calls[_name] += 1
            return _original(self, *args, **kwargs)

        monkeypatch.setattr(ExtendedKalmanFilter, name, counted)
    filterpy_run = _flight("filterpy", np.random.default_rng(seed))
    fused = sum(f for _, _, f in filterpy_run)
    assert calls["update"] == fused and calls["predict"] >= len(filterpy_run)  # filterpy ran
    assert len(compiled_run) > 50
    assert not all(fused for _, _, fused in compiled_run)  # the outliers are gated out
    for (m_c, p_c, f_c), (m_f, p_f, f_f) in zip(compiled_run, filterpy_run, strict=True):
        assert f_c == f_f
        np.testing.assert_allclose(m_f, m_c, rtol=0, atol=1e-9)
        np.testing.assert_allclose(p_f, p_c, rtol=1e-6, atol=1e-15)


def test_kernels_option_is_checked_and_reaches_the_estimator() -> None:
    """An unknown kernels value is a ConfigError naming the allowed set; the estimator's
    ``ekf`` parameter section selects filterpy."""
    with pytest.raises(ConfigError, match=r"compiled.*filterpy"):
        EkfConfig(kernels="scipy")
    config = EstimatorConfig.from_params({"ekf": {"kernels": "filterpy"}})
    assert config.ekf.kernels == "filterpy"
    assert EstimatorConfig().ekf.kernels == "compiled"
