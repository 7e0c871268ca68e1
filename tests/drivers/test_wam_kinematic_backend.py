"""The kinematic arm of log-driven HIL: the sent setpoint is the next cycle's measured state."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from birdie.drivers.wam.backend import ArmSetpoint
from birdie.drivers.wam.errors import BackendError
from birdie.drivers.wam.kinematic_backend import KinematicBackend
from birdie.drivers.wam.node_config import WamConfigError, WamNodeConfig
from birdie.drivers.wam.safety import JointTarget, SafetyFilter
from birdie.drivers.wam.states import DEFAULT_HOME


def test_each_read_measures_the_previous_cycles_setpoint() -> None:
    """Read → filter → send at 2 ms towards a target: every read returns exactly the
    position and velocity sent one cycle before (the initial pose at rest before any send),
    stamped by the backend's clock, and the arm ends at the target."""
    clock = itertools.count(0, 2_000_000)
    start = np.array(DEFAULT_HOME)
    target = start + np.array([0.3, -0.2, 0.1, 0.2, 0.0, 0.3, -0.4])
    with KinematicBackend(start, clock_ns=lambda: next(clock)) as arm:
        first = arm.read()
        np.testing.assert_array_equal(first.q, start)
        np.testing.assert_array_equal(first.qd, np.zeros(7))
        filt = SafetyFilter(first.q)
        previous = None
        for seq in range(600):
            reading = arm.read()
            if previous is not None:
                np.testing.assert_array_equal(reading.q, previous.position)
                np.testing.assert_array_equal(reading.qd, previous.velocity)
            step = filt.step(
                reading.stamp_ns, JointTarget(target, np.zeros(7), reading.stamp_ns, seq)
            )
            previous = arm.send(step.setpoint)
            np.testing.assert_array_equal(previous.position, step.setpoint.position)
        assert reading.stamp_ns == 2_000_000 * 600
        np.testing.assert_allclose(arm.read().q, target, atol=1e-12)
        assert arm.counts == {"kinematic_reads": 602, "kinematic_sends": 600}


def test_kinematic_arm_refuses_bad_use() -> None:
    """Closed: read and send raise BackendError; a start pose or setpoint that is not (7,)
    finite values is refused with the shape named."""
    arm = KinematicBackend(np.zeros(7))
    with pytest.raises(BackendError, match="not open"):
        arm.read()
    with pytest.raises(BackendError, match=r"\(7,\)"):
        KinematicBackend(np.zeros(6))
    with arm:
        with pytest.raises(BackendError, match="position"):
            arm.send(ArmSetpoint(np.full(7, np.nan), np.zeros(7), np.zeros(7)))
        with pytest.raises(BackendError, match="velocity"):
            arm.send(ArmSetpoint(np.zeros(7), np.zeros(6), np.zeros(7)))
        np.testing.assert_array_equal(arm.read().q, np.zeros(7))
    with pytest.raises(BackendError, match="not open"):
        arm.send(ArmSetpoint(np.zeros(7), np.zeros(7), np.zeros(7)))


def test_kinematic_backend_runs_on_the_wall_clock() -> None:
    """The driver's config takes the kinematic backend with the wall clock (its readings are
    wall-stamped) and refuses lockstep or the sim clock with it."""
    assert WamNodeConfig(backend="kinematic").clock == "wall"
    with pytest.raises(WamConfigError, match="lockstep"):
        WamNodeConfig(backend="kinematic", lockstep=True)
    with pytest.raises(WamConfigError, match="sim"):
        WamNodeConfig(backend="kinematic", clock="sim")
