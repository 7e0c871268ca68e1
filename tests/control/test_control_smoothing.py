"""Ruckig smoothing for the controller: time-optimal joins (vs the closed-form jerk-limited
duration), exact end states, limits along every output, streaming a reference, fallback."""

from __future__ import annotations

import numpy as np
import pytest
from ruckig import ControlInterface, RuckigError

from birdie.control.smoothing import MotionState, Smoother, SmoothingError
from birdie.drivers.wam.limits import JointLimits
from birdie.drivers.wam.safety import JointTarget, SafetyFilter

DT = 0.002
READY = np.array([0.0, 0.6, 0.0, 1.6, 0.0, 0.4, 0.0])
LIMITS = JointLimits.wam(scale=0.95)
LIM = LIMITS.arrays()


def _rest(q: np.ndarray) -> MotionState:
    return MotionState(q.copy(), np.zeros(7), np.zeros(7))


def _assert_within_limits(p: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
    tol = 1e-6
    assert np.all(np.abs(v) <= LIM.velocity * (1 + tol))
    assert np.all(np.abs(a) <= LIM.acceleration * (1 + tol))
    assert np.all(np.abs(np.diff(p, axis=0)) / DT <= LIM.velocity * (1 + tol) + tol)
    assert np.all(np.abs(np.diff(v, axis=0)) / DT <= LIM.acceleration * (1 + tol) + tol)
    assert np.all(np.abs(np.diff(a, axis=0)) / DT <= LIM.jerk * (1 + tol) + 1e-3)


def test_rest_to_rest_join_is_time_optimal() -> None:
    """A single-joint rest-to-rest move of D takes D/v + v/a + a/j, the closed-form minimum
    for a jerk-limited move that reaches cruise speed, and ends exactly at the target."""
    smoother = Smoother(_rest(READY))
    target = READY.copy()
    distance = 2.0
    target[0] += distance
    plan = smoother.plan(target)
    v, a, j = LIM.velocity[0], LIM.acceleration[0], LIM.jerk[0]
    assert distance > v * v / a + v * a / j  # long enough to cruise
    assert plan.duration == pytest.approx(distance / v + v / a + a / j, rel=1e-9)
    end = plan.sample(np.array([plan.duration + 1.0]))
    np.testing.assert_allclose(end.position[0], target, atol=1e-12)
    np.testing.assert_allclose(end.velocity[0], 0.0, atol=1e-12)
    assert plan.calc_ns > 0


def test_join_into_a_moving_start_state_within_limits() -> None:
    """Joining into a ProMP start state that is already moving ends at its position and
    velocity, and every sample on the 2 ms grid obeys the limits."""
    smoother = Smoother(_rest(READY))
    target = READY + np.array([0.3, -0.2, 0.4, 0.3, -0.5, 0.2, 0.6])
    target_velocity = np.array([0.5, -0.3, 0.0, 0.8, 0.0, -1.0, 0.2])
    plan = smoother.plan(target, target_velocity)
    grid = plan.on_grid(DT)
    np.testing.assert_allclose(grid.position[-1], target, atol=1e-9)
    np.testing.assert_allclose(grid.velocity[-1], target_velocity, atol=1e-9)
    p = np.vstack([READY, grid.position])
    v = np.vstack([np.zeros(7), grid.velocity])
    a = np.vstack([np.zeros(7), grid.acceleration])
    _assert_within_limits(p, v, a)


def test_streaming_a_feasible_reference_tracks_it() -> None:
    """Streaming a feasible reference (position, velocity, acceleration) that starts at the
    current state follows it to within 1e-6 rad with no fallback."""
    t = DT * np.arange(1, 601)
    amp = np.array([0.2, -0.1, 0.2, -0.1, 0.2, 0.2, 0.2])
    w = 2.0
    q = READY + amp * (w * t[:, None] - np.sin(w * t[:, None]))
    qd = amp * w * (1 - np.cos(w * t[:, None]))
    qdd = amp * w * w * np.sin(w * t[:, None])
    result = Smoother(_rest(READY)).stream(q, qd, qdd)
    assert np.abs(result.position - q).max() < 1e-6
    assert not result.fallback.any()
    assert (result.calc_ns > 0).all()


def test_streaming_an_infeasible_reference_stays_within_limits() -> None:
    """A reference with jumps and velocities beyond what the limits allow is smoothed into a
    stream that still obeys every limit."""
    rng = np.random.default_rng(3)
    n = 800
    jumps = np.repeat(rng.uniform(-0.8, 0.8, size=(8, 7)), n // 8, axis=0)
    q = np.clip(READY + jumps, LIM.position_min, LIM.position_max)
    qd = np.clip(rng.normal(scale=1.0, size=(n, 7)), -LIM.velocity, LIM.velocity)
    result = Smoother(_rest(READY)).stream(q, qd)
    _assert_within_limits(
        np.vstack([READY, result.position]),
        np.vstack([np.zeros(7), result.velocity]),
        np.vstack([np.zeros(7), result.acceleration]),
    )


def test_retract_to_rest_from_motion() -> None:
    """After streaming, a retract plan from the moving state ends at the rest position with
    zero velocity and acceleration."""
    smoother = Smoother(_rest(READY))
    for _ in range(50):
        smoother.step(READY + 0.5, np.full(7, 0.4))
    assert np.abs(smoother.state.velocity).max() > 0.1
    plan = smoother.plan(READY)
    end = plan.sample(np.array([plan.duration]))
    np.testing.assert_allclose(end.position[0], READY, atol=1e-12)
    np.testing.assert_allclose(end.velocity[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(end.acceleration[0], 0.0, atol=1e-12)


def test_ruckig_error_falls_back_to_braking() -> None:
    """When Ruckig raises while streaming, the cycle brakes through the velocity interface
    (the speed drops, limits hold), is flagged, counted, and the next cycle streams again."""
    smoother = Smoother(_rest(READY))
    for _ in range(100):
        smoother.step(READY + 1.0, np.full(7, 0.5))
    before = smoother.state

    class RaiseOnce:
        def __init__(self, inner):
            self.inner, self.raised = inner, False

        def update(self, inp, out):
            if inp.control_interface == ControlInterface.Position and not self.raised:
                self.raised = True
                raise RuckigError("[ruckig] error in step 2")
            return self.inner.update(inp, out)

    smoother._otg = RaiseOnce(smoother._otg)
    braked = smoother.step(READY + 1.0, np.full(7, 0.5))
    assert braked.fallback and smoother.fallbacks == 1
    speed = np.abs(braked.state.velocity)
    moving = np.abs(before.velocity) > 1e-3
    assert np.all(
        np.abs(braked.state.acceleration - before.acceleration)[moving]
        <= LIM.jerk[moving] * DT + 1e-9
    )
    assert np.all(
        (braked.state.acceleration * np.sign(before.velocity))[moving]
        < (before.acceleration * np.sign(before.velocity))[moving] + 1e-12
    )
    assert speed.max() <= LIM.velocity.max()
    assert not smoother.step(READY + 1.0, np.full(7, 0.5)).fallback


def test_bad_input_is_refused() -> None:
    """Wrong shapes, NaN, targets outside the joint range and a bad period raise SmoothingError."""
    smoother = Smoother(_rest(READY))
    with pytest.raises(SmoothingError, match="target position"):
        smoother.plan(np.zeros(6))
    with pytest.raises(SmoothingError, match="target velocity"):
        smoother.plan(READY, np.full(7, np.nan))
    with pytest.raises(SmoothingError, match="joint range"):
        smoother.plan(READY + np.array([0, 0, 0, 10.0, 0, 0, 0]))
    with pytest.raises(SmoothingError, match="n, 7"):
        smoother.stream(np.zeros((5, 7)), np.zeros((4, 7)))
    with pytest.raises(SmoothingError, match="dt"):
        Smoother(_rest(READY), dt=0.0)


def test_the_driver_filter_accepts_and_reproduces_the_smoothed_stream() -> None:
    """A join into a moving start state, a jumpy reference and a retract, all streamed on the
    2 ms grid and sent with their acceleration as feed-forward, are accepted by the driver's
    safety filter, which sends exactly the smoothed states (within 1e-9 rad)."""
    rng = np.random.default_rng(4)
    smoother = Smoother(_rest(READY))
    start = READY + np.array([0.3, -0.2, 0.3, -0.3, 0.2, 0.3, -0.2])
    start_velocity = np.array([0.5, -0.4, 0.0, -0.6, 0.0, 0.8, 0.0])
    states = []
    for _ in range(400):
        step = smoother.step(start, start_velocity)
        states.append(step.state)
        if step.reached:
            break
    assert step.reached
    jumps = np.repeat(start + rng.uniform(-0.3, 0.3, size=(4, 7)), 100, axis=0)
    states.extend(smoother.step(target, np.zeros(7)).state for target in jumps)
    for _ in range(600):
        step = smoother.step(READY)
        states.append(step.state)
        if step.reached:
            break
    assert step.reached
    filt = SafetyFilter(READY)
    for k, state in enumerate(states):
        now = (k + 1) * 2_000_000
        sent = filt.step(
            now, JointTarget(state.position, state.velocity, now, k, state.acceleration)
        )
        assert sent.accepted, filt.last_rejection_message
        np.testing.assert_allclose(sent.setpoint.position, state.position, atol=1e-9)
