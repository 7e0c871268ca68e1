"""The Barrett backend against a fake of the libbarrett shim's contract: what ``send``
returns is what reached the library, the arm holds where it is at open, the driver homes it
within the limits and clear of the keep-out zones, and safety-module faults are reported."""

from __future__ import annotations

import numpy as np
import pytest

from birdie.drivers.wam.backend import ArmSetpoint
from birdie.drivers.wam.barrett_backend import BarrettBackend
from birdie.drivers.wam.errors import BackendError
from birdie.drivers.wam.fake_barrett import FakeBarrett
from birdie.drivers.wam.keepout import KeepOut
from birdie.drivers.wam.safety import SafetyConfig
from birdie.drivers.wam.states import DEFAULT_HOME, DriverState, DriverStateMachine
from tests.drivers.test_wam_homing import MID_STROKE
from tests.drivers.test_wam_states import DT_NS, assert_within_limits

HOME = np.array(DEFAULT_HOME)
AWAY = HOME + np.array([0.3, 0.25, -0.2, -0.3, 0.2, -0.3, 0.4])


def _home(backend: BarrettBackend, limit: int = 5000) -> tuple[DriverStateMachine, list]:
    """The driver's cycle (read → state machine → send) until READY or FAULT; returns the
    machine and what every send returned."""
    machine = DriverStateMachine(SafetyConfig())
    now = 10_000_000_000
    machine.enable(backend.read(), now)
    returned = []
    for _ in range(limit):
        now += DT_NS
        try:
            reading = backend.read()
        except BackendError as exc:
            machine.backend_failed(str(exc))
            reading = None
        cycle = machine.cycle(now, reading, None)
        if reading is not None:
            returned.append(backend.send(cycle.setpoint))
        if machine.state in (DriverState.READY, DriverState.FAULT):
            break
    return machine, returned


def test_send_returns_exactly_what_reached_the_library() -> None:
    """Every setpoint send() returns equals, field for field, the reference the library got:
    position and velocity as passed on, and no acceleration (the shim takes none), even
    when the setpoint carried one."""
    library = FakeBarrett(AWAY)
    with BarrettBackend(binding=library) as arm:
        rng = np.random.default_rng(3)
        for _ in range(20):
            setpoint = ArmSetpoint(
                AWAY + rng.normal(0, 0.01, 7), rng.normal(0, 0.1, 7), rng.normal(0, 1.0, 7)
            )
            sent = arm.send(setpoint)
            position, velocity = library.wam.references[-1]
            np.testing.assert_array_equal(sent.position, position)
            np.testing.assert_array_equal(sent.velocity, velocity)
            assert sent.acceleration.shape == (0,)
            np.testing.assert_array_equal(sent.position, setpoint.position)
    assert len(library.wam.references) == 20


def test_open_holds_the_measured_position_and_close_idles() -> None:
    """open() connects with the configured file and starts tracking the measured position
    (the arm does not jump); close() idles the arm once, however often it is called."""
    library = FakeBarrett(AWAY)
    arm = BarrettBackend("/etc/barrett/wam7.conf", wait_for_shift_activate=False, binding=library)
    arm.open()
    assert library.connects == [("/etc/barrett/wam7.conf", False)]
    np.testing.assert_array_equal(library.wam.tracking, AWAY)
    np.testing.assert_array_equal(arm.read().q, AWAY)
    arm.close()
    arm.close()
    assert library.wam.idled == 1
    with pytest.raises(BackendError, match="not open"):
        arm.send(ArmSetpoint(AWAY, np.zeros(7), np.zeros(7)))


@pytest.mark.parametrize("start", [AWAY, MID_STROKE], ids=["away", "mid-stroke"])
def test_the_driver_homes_the_barrett_arm_within_limits(start: np.ndarray) -> None:
    """Homing on the Barrett backend is the driver's filtered route: from away and from
    mid-stroke (where the straight way home crosses the base column's margin) the arm
    reaches home, every reference the library got obeys the joint limits, and each is clear
    of every keep-out zone (forward kinematics, independent of the filter's check)."""
    library = FakeBarrett(start)
    with BarrettBackend(binding=library) as arm:
        machine, returned = _home(arm)
    assert machine.state is DriverState.READY, machine.faults
    references = [ArmSetpoint(q, qd, np.zeros(0)) for q, qd in library.wam.references]
    assert len(references) == len(returned) > 100
    np.testing.assert_allclose(references[-1].position, HOME, atol=1e-9)
    np.testing.assert_allclose(library.wam.q, HOME, atol=1e-9)
    assert_within_limits(references, SafetyConfig().limits)
    keepout = KeepOut()
    for reference in references[::5]:
        clearance = keepout.clearance(reference.position)
        assert min(clearance.world.min(), clearance.self.min()) > 0.0


def test_a_safety_module_fault_during_homing_is_a_driver_fault() -> None:
    """When Barrett's safety module trips mid-homing, read() raises BackendError naming the
    mode, the driver faults with that message, and the driver's braking setpoint of that
    cycle is refused by send(): nothing more reaches the library."""
    library = FakeBarrett(AWAY)
    with BarrettBackend(binding=library) as arm:
        machine = DriverStateMachine(SafetyConfig())
        now = 10_000_000_000
        machine.enable(arm.read(), now)
        for _ in range(50):
            now += DT_NS
            arm.send(machine.cycle(now, arm.read(), None).setpoint)
        library.wam.trip("estop")
        sent_before = len(library.wam.references)
        with pytest.raises(BackendError, match="'estop'") as raised:
            arm.read()
        machine.backend_failed(str(raised.value))
        cycle = machine.cycle(now + DT_NS, None, None)
        with pytest.raises(BackendError, match="'estop'"):
            arm.send(cycle.setpoint)
    assert machine.state is DriverState.FAULT
    assert "estop" in machine.faults["backend"]
    assert len(library.wam.references) == sent_before


def test_open_refuses_an_arm_that_is_not_active_or_cannot_connect() -> None:
    """An idle arm at open, a failing connect and a binding returning the wrong number of
    joints are each a BackendError saying what to do; nothing is tracked."""
    idle = FakeBarrett(AWAY)
    idle.wam.trip("idle")
    with pytest.raises(BackendError, match="Shift-Activate"):
        BarrettBackend(binding=idle).open()
    assert idle.wam.tracking is None
    down = FakeBarrett(AWAY, connect_error=RuntimeError("no WAM on the CAN bus"))
    with pytest.raises(BackendError, match="no WAM on the CAN bus"):
        BarrettBackend(binding=down).open()
    short = FakeBarrett(AWAY)
    short.wam.q = np.zeros(6)
    with pytest.raises(BackendError, match="7 finite numbers"):
        BarrettBackend(binding=short).open()


def test_send_refuses_a_malformed_setpoint_before_the_library() -> None:
    """A setpoint with a non-finite or wrong-sized field never reaches the library."""
    library = FakeBarrett(AWAY)
    with BarrettBackend(binding=library) as arm:
        with pytest.raises(BackendError, match="setpoint velocity"):
            arm.send(ArmSetpoint(AWAY, np.full(7, np.nan), np.zeros(7)))
        with pytest.raises(BackendError, match="setpoint position"):
            arm.send(ArmSetpoint(AWAY[:6], np.zeros(7), np.zeros(7)))
    assert library.wam.references == []
