"""Flight model: RK4 mean vs closed forms and scipy, transition matrices vs finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from shuttle_truth import flight_rhs, plane_crossing

from birdie.estimation.errors import ConfigError, StateError
from birdie.estimation.flight import FlightModel

STATES = [
    ([7.0, 0.2, 1.5], [-15.0, 1.0, 4.0]),
    ([6.0, -0.3, 1.2], [-30.0, 0.5, 6.0]),
    ([3.0, 0.0, 2.0], [-4.0, -0.5, -3.0]),
]


def _central_difference(function, x: np.ndarray, eps: float) -> np.ndarray:
    columns = []
    for i in range(x.size):
        delta = np.zeros_like(x)
        delta[i] = eps
        columns.append((function(x + delta) - function(x - delta)) / (2.0 * eps))
    return np.stack(columns, axis=1)


@pytest.mark.parametrize(("position", "velocity"), STATES)
def test_step_stm_is_the_jacobian_of_the_discrete_step(position, velocity):
    """Φ of one RK4 step equals central finite differences of that step, all 7 columns."""
    model = FlightModel()
    state = model.state(np.array(position), np.array(velocity))
    h = 0.02
    stm = model.step_with_stm(state, h).stm
    numeric = _central_difference(lambda x: model.step_with_stm(x, h).state, state, 1e-6)
    np.testing.assert_allclose(stm, numeric, rtol=1e-6, atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(
    velocity=st.lists(st.floats(-40.0, 40.0), min_size=3, max_size=3),
    k=st.floats(0.0, 0.5),
    h=st.floats(-0.05, 0.05),
)
def test_step_stm_matches_finite_differences_anywhere(velocity, k, h):
    """For any velocity up to 40 m/s per axis, k in [0, 0.5] 1/m and step in ±50 ms, the
    step's Φ matches central finite differences (property test)."""
    model = FlightModel()
    state = np.array([1.0, -2.0, 3.0, *velocity, k])
    stm = model.step_with_stm(state, h).stm
    numeric = _central_difference(lambda x: model.step_with_stm(x, h).state, state, 1e-6)
    np.testing.assert_allclose(stm, numeric, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize(("position", "velocity"), STATES)
def test_flow_stm_matches_finite_differences_of_the_flow(position, velocity):
    """The STM of a 0.6 s flow in coarse steps matches finite differences of that flow."""
    model = FlightModel()
    state = model.state(np.array(position), np.array(velocity))
    flow = model.propagate(state, 0.6, max_step=0.04)
    numeric = _central_difference(
        lambda x: model.propagate(x, 0.6, max_step=0.04).state, state, 1e-6
    )
    np.testing.assert_allclose(flow.stm, numeric, rtol=1e-5, atol=1e-6)
    assert abs(flow.stm[0, 6]) > 0.1, "drag column must be non-trivial for this check to mean much"


@pytest.mark.parametrize(("position", "velocity"), STATES)
def test_flow_matches_scipy(position, velocity):
    """RK4 in 10 ms steps stays within 5 µm and 5 µm/s of DOP853 at 1e-12 over 0.6 s."""
    model = FlightModel()
    state = model.state(np.array(position), np.array(velocity))
    flow = model.propagate(state, 0.6, max_step=0.01)
    reference = solve_ivp(
        flight_rhs, (0.0, 0.6), state[0:6], method="DOP853", rtol=1e-12, atol=1e-12
    ).y[:, -1]
    np.testing.assert_allclose(flow.state[0:6], reference, atol=5e-6)


def test_vertical_fall_approaches_terminal_velocity_in_closed_form():
    """Dropped from rest, v_z(t) = −U tanh(g t / U) with U = √(g L) (drag closed form)."""
    model = FlightModel(gravity=9.81, drag_length=4.96)
    u = math.sqrt(9.81 * 4.96)
    state = model.state(np.array([0.0, 0.0, 10.0]), np.zeros(3))
    for t in (0.1, 0.5, 1.5):
        vz = model.propagate(state, t, max_step=0.01).state[5]
        assert vz == pytest.approx(-u * math.tanh(9.81 * t / u), abs=1e-7)
    drop = 10.0 - model.propagate(state, 1.0, max_step=0.01).state[2]
    assert drop == pytest.approx(u * u / 9.81 * math.log(math.cosh(9.81 / u)), abs=1e-7)


def test_without_drag_the_flow_is_ballistic():
    """k = 0: p(t) = p0 + v0 t − g t²/2 e_z and ∂p/∂v0 = t I, exactly."""
    model = FlightModel()
    state = model.state(np.array([1.0, 2.0, 3.0]), np.array([-5.0, 1.0, 4.0]))
    state[6] = 0.0
    t = 0.7
    flow = model.propagate(state, t, max_step=0.1)
    expected = state[0:3] + state[3:6] * t - np.array([0.0, 0.0, 0.5 * 9.81 * t * t])
    np.testing.assert_allclose(flow.state[0:3], expected, atol=1e-12)
    np.testing.assert_allclose(flow.stm[0:3, 3:6], t * np.eye(3), atol=1e-12)


def test_forward_then_backward_returns_to_the_start():
    """Propagating 0.4 s forward then 0.4 s backward recovers the state (to RK4 accuracy)."""
    model = FlightModel()
    state = model.state(np.array([7.0, 0.0, 1.5]), np.array([-15.0, 1.0, 4.0]))
    there = model.propagate(state, 0.4, max_step=0.01).state
    back = model.propagate(there, -0.4, max_step=0.01).state
    np.testing.assert_allclose(back, state, atol=1e-8)


def test_crossing_reference_is_on_the_plane():
    """The test's own reference crossing lies on x = 0.7 (guards the truth helper)."""
    t, y = plane_crossing(np.array([7.0, 0.0, 1.5, -15.0, 1.0, 4.0]))
    assert y[0] == pytest.approx(0.7, abs=1e-9) and 0.3 < t < 1.5


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"gravity": -1.0}, "gravity"),
        ({"drag_length": 0.0}, "drag_length"),
        ({"drag_length": math.nan}, "drag_length"),
    ],
)
def test_invalid_model_is_rejected_naming_the_field(kwargs, field):
    """A FlightModel outside its ranges raises ConfigError naming the field."""
    with pytest.raises(ConfigError, match=field):
        FlightModel(**kwargs)


def test_bad_states_are_rejected():
    """Wrong shapes, non-finite values and negative k are StateErrors."""
    model = FlightModel()
    with pytest.raises(StateError, match=r"\(3,\)"):
        model.state(np.zeros(2), np.zeros(3))
    with pytest.raises(StateError, match="finite"):
        model.propagate(np.full(7, np.nan), 0.1, max_step=0.01)
    bad = model.state(np.zeros(3), np.ones(3))
    bad[6] = -0.1
    with pytest.raises(StateError, match="k = 1/L"):
        model.propagate(bad, 0.1, max_step=0.01)
    with pytest.raises(ConfigError, match="max_step"):
        model.propagate(model.state(np.zeros(3), np.ones(3)), 0.1, max_step=0.0)
