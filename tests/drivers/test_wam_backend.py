"""The ArmBackend seam: the fake arm closes the loop with the safety filter; the Barrett
backend refuses to open without libbarrett and says what it needs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from birdie.drivers.wam.backend import ArmSetpoint
from birdie.drivers.wam.barrett_backend import BarrettBackend
from birdie.drivers.wam.barrett_binding import MODULE_NAMES
from birdie.drivers.wam.errors import BackendError, BackendUnavailable
from birdie.drivers.wam.fake_backend import FakeBackend
from birdie.drivers.wam.safety import JointTarget, SafetyFilter

READY = np.array([0.0, 0.6, 0.0, 1.6, 0.0, 0.4, 0.0])


def test_filter_drives_the_fake_arm_to_a_target() -> None:
    """Read → filter → send at 2 ms: the fake arm ends at the commanded target, and every
    setpoint it received is what send() returned."""
    clock = itertools.count(0, 2_000_000)
    target = READY + np.array([0.3, -0.2, 0.1, 0.2, 0.0, 0.3, -0.4])
    with FakeBackend(READY, lambda: next(clock)) as arm:
        filt = SafetyFilter(arm.read().q)
        returned = []
        for seq in range(600):
            now = arm.read().stamp_ns
            step = filt.step(now, JointTarget(target, np.zeros(7), now, seq))
            returned.append(arm.send(step.setpoint))
        np.testing.assert_allclose(arm.read().q, target, atol=1e-12)
        np.testing.assert_allclose(arm.read().qd, 0.0, atol=1e-12)
    assert returned == arm.sent


def test_fake_arm_refuses_use_when_closed() -> None:
    """A closed fake arm raises BackendError on read and send; a wrong-size start is refused."""
    arm = FakeBackend(READY, lambda: 0)
    with pytest.raises(BackendError, match="not open"):
        arm.read()
    with pytest.raises(BackendError, match="not open"):
        arm.send(ArmSetpoint(READY, np.zeros(7), np.zeros(7)))
    with pytest.raises(BackendError, match=r"\(7,\)"):
        FakeBackend(np.zeros(6), lambda: 0)


def test_barrett_backend_fails_clearly_without_libbarrett() -> None:
    """Without the libbarrett shim, open() raises BackendUnavailable naming the modules it
    tried and what to install; nothing is faked."""
    backend = BarrettBackend()
    with pytest.raises(BackendUnavailable) as raised:
        backend.open()
    message = str(raised.value)
    assert all(name in message for name in MODULE_NAMES)
    assert "libbarrett" in message and "CAN" in message
    with pytest.raises(BackendError, match="not open"):
        backend.read()
