"""The compiled EKF steps against numpy: the same predict and the same gated update."""

from __future__ import annotations

import math

import numpy as np
import pytest

from birdie.estimation import compiled
from birdie.estimation.flight import FlightModel
from birdie.estimation.noise import ProcessNoise

MODEL = FlightModel()


def _state_and_covariance(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    state = MODEL.state(rng.uniform(-1, 6, 3), rng.uniform(-20, 20, 3))
    a = rng.normal(size=(7, 7)) * 1e-2
    return state, a @ a.T + np.eye(7) * 1e-6


def test_predict_is_the_rk4_step_and_f_p_ft_plus_q() -> None:
    """x and F are flight.step_with_stm's, P is F P Fᵀ + Q (numpy), to rounding."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        state, covariance = _state_and_covariance(rng)
        h = rng.uniform(1e-4, 0.02)
        q = ProcessNoise(acceleration_density=1e-3, drag_density=1e-5).discrete(h)
        flow = MODEL.step_with_stm(state, h)
        x, p, f = state.copy(), covariance.copy(), np.empty((7, 7))
        compiled.ekf_predict(x, p, f, q, MODEL.gravity, h)
        np.testing.assert_array_equal(x, flow.state)
        np.testing.assert_array_equal(f, flow.stm)
        expected = flow.stm @ covariance @ flow.stm.T + q
        np.testing.assert_allclose(p, expected, rtol=1e-12, atol=1e-18)


def test_gated_update_is_the_joseph_form_update_and_gates_on_the_mahalanobis_distance() -> None:
    """Inside the gate: d² = rᵀ S⁻¹ r and x, P, K are the Kalman update (numpy, Joseph
    form); outside: nothing changes, and the |r|² > gate · tr S shortcut only fires when
    d² > gate."""
    rng = np.random.default_rng(4)
    h = np.zeros((3, 7))
    h[:, 0:3] = np.eye(3)
    for trial in range(200):
        state, covariance = _state_and_covariance(rng)
        b = rng.normal(size=(3, 3)) * 3e-3
        r_cov = b @ b.T + np.eye(3) * 1e-6
        z = state[0:3] + rng.normal(size=3) * (0.02 if trial % 2 else 0.3)
        s = covariance[0:3, 0:3] + r_cov
        residual = z - state[0:3]
        d2 = float(residual @ np.linalg.solve(s, residual))
        gate = 16.0
        x, p, k = state.copy(), covariance.copy(), np.zeros((7, 3))
        fused, distance2 = compiled.ekf_gated_update(x, p, z, r_cov, gate, k)
        assert fused == (d2 <= gate)
        if math.isinf(distance2):
            assert d2 > gate and residual @ residual > gate * np.trace(s)
        else:
            assert distance2 == pytest.approx(d2, rel=1e-9)
        if not fused:
            np.testing.assert_array_equal(x, state)
            np.testing.assert_array_equal(p, covariance)
            continue
        gain = covariance @ h.T @ np.linalg.inv(s)
        i_kh = np.eye(7) - gain @ h
        expected_x = state + gain @ residual
        expected_x[6] = max(expected_x[6], 0.0)
        expected_p = i_kh @ covariance @ i_kh.T + gain @ r_cov @ gain.T
        np.testing.assert_allclose(k, gain, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(x, expected_x, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(p, expected_p, rtol=1e-8, atol=1e-15)
