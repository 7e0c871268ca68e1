"""The closed-form brake reach against Ruckig's own time-optimal brakes."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Synchronization, Trajectory

from birdie.drivers.wam.brake_reach import brake_reach
from birdie.drivers.wam.limits import N_JOINTS, JointLimits

LIMITS = JointLimits().arrays()


def _ruckig_reach(velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """max |q(t) - q(0)| over Ruckig's unsynchronised velocity-interface brake, per joint."""
    inp = InputParameter(N_JOINTS)
    inp.control_interface = ControlInterface.Velocity
    inp.synchronization = Synchronization.No
    inp.max_velocity = LIMITS.velocity.tolist()
    inp.max_acceleration = LIMITS.acceleration.tolist()
    inp.max_jerk = LIMITS.jerk.tolist()
    inp.current_position = [0.0] * N_JOINTS
    inp.current_velocity = velocity.tolist()
    inp.current_acceleration = acceleration.tolist()
    inp.target_velocity = [0.0] * N_JOINTS
    inp.target_acceleration = [0.0] * N_JOINTS
    trajectory = Trajectory(N_JOINTS)
    assert Ruckig(N_JOINTS).calculate(inp, trajectory) == Result.Working
    extrema = trajectory.position_extrema
    return np.array([max(-e.min, e.max) for e in extrema])


def _valid_state(fractions: list[float]) -> tuple[np.ndarray, np.ndarray]:
    """A state a command may have: |a| <= A and |v| + a²/(2J) <= V (the filter's own test)."""
    f = np.asarray(fractions).reshape(2, N_JOINTS)
    acceleration = f[1] * LIMITS.acceleration
    room = LIMITS.velocity - acceleration**2 / (2.0 * LIMITS.jerk)
    return f[0] * np.maximum(room, 0.0), acceleration


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=2 * N_JOINTS, max_size=2 * N_JOINTS))
def test_the_bound_is_never_below_ruckigs_brake(fractions: list[float]) -> None:
    """For any state a command may carry, no joint of Ruckig's brake travels farther than
    the closed-form reach."""
    velocity, acceleration = _valid_state(fractions)
    exact = _ruckig_reach(velocity, acceleration)
    bound = np.array(
        brake_reach(velocity, acceleration, LIMITS.acceleration, LIMITS.jerk), dtype=float
    )
    assert np.all(exact <= bound + 1e-12), (velocity, acceleration, exact, bound)


def test_the_bound_is_tight_enough_to_be_useful() -> None:
    """Over random states at speed the bound is at most ~3× the true reach, and exact at
    rest (0 for a joint at rest)."""
    rng = np.random.default_rng(0)
    ratios = []
    for _ in range(200):
        velocity, acceleration = _valid_state(rng.uniform(-1.0, 1.0, 2 * N_JOINTS).tolist())
        exact = _ruckig_reach(velocity, acceleration)
        bound = np.array(brake_reach(velocity, acceleration, LIMITS.acceleration, LIMITS.jerk))
        moving = exact > 1e-3
        ratios.extend(bound[moving] / exact[moving])
    assert min(ratios) >= 1.0 and np.median(ratios) < 3.0, (min(ratios), np.median(ratios))
    zero = [0.0] * N_JOINTS
    assert brake_reach(zero, zero, LIMITS.acceleration, LIMITS.jerk) == zero
