"""The WAM driver's state machine on the fake arm: homing, streaming ↔ hold, faults, reset."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from birdie.drivers.wam.backend import ArmReading, ArmSetpoint
from birdie.drivers.wam.fake_backend import FakeBackend
from birdie.drivers.wam.limits import JointLimits
from birdie.drivers.wam.safety import JointTarget, SafetyConfig
from birdie.drivers.wam.states import (
    DEFAULT_HOME,
    DriverState,
    DriverStateMachine,
    StateMachineConfig,
    StateMachineError,
)

DT_NS = 2_000_000
HOME = np.array(DEFAULT_HOME)
AWAY = HOME + np.array([0.3, 0.25, -0.2, -0.3, 0.2, -0.3, 0.4])


class Loop:
    """Read → state machine → send on a fake arm at 2 ms; records every setpoint and state."""

    def __init__(self, start: np.ndarray, config: StateMachineConfig | None = None):
        self.now_ns = 10_000_000_000
        self.arm = FakeBackend(start, lambda: self.now_ns)
        self.arm.open()
        self.machine = DriverStateMachine(SafetyConfig(), config or StateMachineConfig())
        self.machine.enable(self.arm.read(), self.now_ns)
        self.setpoints: list[ArmSetpoint] = []
        self.states: list[DriverState] = []
        self.seq = 0

    def command(self, position: np.ndarray, velocity: np.ndarray | None = None) -> JointTarget:
        self.seq += 1
        v = np.zeros(7) if velocity is None else velocity
        return JointTarget(np.asarray(position, float), v, self.now_ns, self.seq)

    def step(self, command: JointTarget | None = None, reading: ArmReading | None = None):
        self.now_ns += DT_NS
        cycle = self.machine.cycle(self.now_ns, reading or self.arm.read(), command)
        self.arm.send(cycle.setpoint)
        self.setpoints.append(cycle.setpoint)
        self.states.append(cycle.state)
        return cycle

    def home(self, limit: int = 5000) -> int:
        for k in range(limit):
            if self.step().state is DriverState.READY:
                return k + 1
        raise AssertionError(f"not homed in {limit} cycles: {self.machine.state}")


def assert_within_limits(setpoints: list[ArmSetpoint], limits: JointLimits) -> None:
    """Positions inside the range; finite-difference velocity, acceleration and jerk within
    the limits (an independent check of the filter's output, 1 % slack for discretisation)."""
    q = np.array([s.position for s in setpoints])
    dt = DT_NS * 1e-9
    assert (q >= np.array(limits.position_min) - 1e-9).all()
    assert (q <= np.array(limits.position_max) + 1e-9).all()
    for order, bound in ((1, limits.velocity), (2, limits.acceleration), (3, limits.jerk)):
        derivative = np.diff(q, n=order, axis=0) / dt**order
        assert (np.abs(derivative) <= 1.01 * np.array(bound) + 1e-6).all(), order


def test_homing_moves_to_home_within_limits_then_ready() -> None:
    """From a pose away from home the driver homes: DISABLED → HOMING → READY, the last
    setpoint is home at rest, and the whole stream obeys every joint limit."""
    loop = Loop(AWAY)
    assert loop.machine.state is DriverState.HOMING
    cycles = loop.home()
    assert 50 < cycles < 1500, cycles
    np.testing.assert_allclose(loop.setpoints[-1].position, HOME, atol=1e-6)
    np.testing.assert_allclose(loop.setpoints[-1].velocity, 0.0, atol=1e-6)
    assert set(loop.states[:-1]) == {DriverState.HOMING}
    assert_within_limits(loop.setpoints, JointLimits())


def test_commands_while_homing_and_before_start_are_ignored() -> None:
    """Commands during homing are not followed (counted), and after READY a command stamped
    before the driver's start is ignored: the arm stays at home."""
    loop = Loop(AWAY)
    target = HOME + 0.2
    for _ in range(20):
        loop.step(loop.command(target))
    assert loop.machine.counters["ignored_homing"] == 20
    loop.home()
    old = JointTarget(target, np.zeros(7), loop.machine.start_ns - 1, 10_000)
    for _ in range(10):
        cycle = loop.step(old)
    assert cycle.state is DriverState.READY
    assert loop.machine.counters["before_start"] == 10
    np.testing.assert_allclose(loop.arm.read().q, HOME, atol=1e-6)


def test_streaming_then_watchdog_hold_within_two_cycles() -> None:
    """A streamed sway is followed (STREAMING); when the commands stop, the filter starts
    braking within 2 cycles of the watchdog timeout (state HOLD), and the arm comes to rest."""
    loop = Loop(HOME)
    loop.home()
    for k in range(300):
        t = k * DT_NS * 1e-9
        p, v = HOME.copy(), np.zeros(7)
        p[0] += 0.1 * np.sin(4 * t)
        v[0] = 0.4 * np.cos(4 * t)
        cycle = loop.step(loop.command(p, v))
        assert cycle.state is DriverState.STREAMING
    last_command_ns = loop.now_ns
    while loop.step().state is DriverState.STREAMING:
        pass
    timeout_ns = SafetyConfig().watchdog_timeout * 1e9
    assert loop.now_ns - last_command_ns <= timeout_ns + 2 * DT_NS
    assert loop.machine.filter.counters["watchdog_stops"] == 1
    for _ in range(200):
        assert loop.step().state is DriverState.HOLD
    np.testing.assert_allclose(loop.setpoints[-1].velocity, 0.0, atol=1e-12)
    assert_within_limits(loop.setpoints, JointLimits())


def test_hold_returns_to_streaming_on_a_fresh_command() -> None:
    """HOLD → STREAMING when a new command is accepted, and the arm reaches it."""
    loop = Loop(HOME)
    loop.home()
    loop.step(loop.command(HOME + 0.05))
    for _ in range(100):
        cycle = loop.step()
    assert cycle.state is DriverState.HOLD
    target = loop.machine.filter.position - 0.08
    for _ in range(200):
        cycle = loop.step(loop.command(target))
    assert cycle.state is DriverState.STREAMING
    np.testing.assert_allclose(loop.arm.read().q, target, atol=1e-9)


@pytest.mark.parametrize("held", ["ready", "hold"])
def test_a_stream_that_does_not_start_at_the_held_arm_is_refused(held: str) -> None:
    """In READY and in HOLD a command further than start_tolerance from the held setpoint on
    any joint is refused (start_too_far, with the joint and the gap in the message) and never
    reaches the filter — the arm stays put; a command within the tolerance starts the stream,
    and once streaming the far target is followed within the limits."""
    loop = Loop(HOME, StateMachineConfig(start_tolerance=0.1))
    loop.home()
    if held == "hold":
        loop.step(loop.command(HOME + 0.02))
        for _ in range(100):
            loop.step()
        assert loop.machine.state is DriverState.HOLD
    start = loop.machine.filter.position
    far = start.copy()
    far[3] += 0.15
    for _ in range(20):
        cycle = loop.step(loop.command(far))
        assert cycle.forwarded is None and not cycle.step.accepted
    assert loop.machine.state is (DriverState.READY if held == "ready" else DriverState.HOLD)
    np.testing.assert_allclose(loop.setpoints[-1].position, start, atol=1e-12)
    assert loop.machine.counters["start_too_far"] == 20
    assert loop.machine.last_rejection == "start_too_far"
    assert "joint 3" in loop.machine.last_rejection_message
    assert "0.150 rad" in loop.machine.last_rejection_message
    near = start.copy()
    near[3] += 0.09
    assert loop.step(loop.command(near)).state is DriverState.STREAMING
    for _ in range(400):
        loop.step(loop.command(far))
    np.testing.assert_allclose(loop.arm.read().q, far, atol=1e-9)
    assert loop.machine.counters["start_too_far"] == 20
    assert_within_limits(loop.setpoints, JointLimits())


def test_the_filter_still_names_a_malformed_first_command() -> None:
    """The start gate leaves bad commands to the filter: a NaN or a wrong-size first command
    is rejected with the filter's own reason, not as start_too_far."""
    loop = Loop(HOME)
    loop.home()
    bad = HOME.copy()
    bad[2] = math.nan
    assert loop.step(loop.command(bad)).step.rejection == "non_finite"
    assert loop.machine.last_rejection == "non_finite"
    short = JointTarget(HOME[:6] + 1.0, np.zeros(6), loop.now_ns, loop.seq + 1)
    assert loop.step(short).step.rejection == "wrong_size"
    assert loop.machine.counters["start_too_far"] == 0


class LaggingArm(FakeBackend):
    """A fake arm whose joint 0 is stuck where it started (a blocked joint)."""

    def read(self) -> ArmReading:
        reading = super().read()
        q = reading.q.copy()
        q[0] = HOME[0]
        return reading._replace(q=q)


def test_tracking_error_faults_after_n_cycles_and_brakes() -> None:
    """With joint 0 blocked, streaming it away makes |q_measured − q_sent| exceed the bound;
    the fault comes exactly N cycles after the first excess, the setpoint brakes to a
    standstill within the limits, and later commands are rejected with reason 'estop'."""
    config = StateMachineConfig(tracking_error_bound=0.05, tracking_error_cycles=5)
    loop = Loop(HOME, config)
    loop.arm = LaggingArm(HOME, lambda: loop.now_ns)
    loop.arm.open()
    loop.home()
    loop.step(loop.command(HOME))  # the stream starts at the held arm, then jumps
    errors = []
    target = HOME.copy()
    target[0] += 0.6
    while loop.machine.state is not DriverState.FAULT:
        errors.append(loop.step(loop.command(target)).tracking_error)
        assert len(errors) < 1000
    first_excess = next(i for i, e in enumerate(errors) if e > 0.05)
    assert len(errors) - first_excess == 5
    assert "tracking_error" in loop.machine.faults
    for _ in range(300):
        cycle = loop.step(loop.command(target))
    assert cycle.step.rejection == "estop" and cycle.state is DriverState.FAULT
    np.testing.assert_allclose(loop.setpoints[-1].velocity, 0.0, atol=1e-12)
    assert_within_limits(loop.setpoints, JointLimits())


def test_estop_latches_until_reset_at_standstill() -> None:
    """An e-stop during streaming brakes and latches FAULT; reset is refused while the
    setpoint still moves, accepted at a standstill, re-homes, and ignores commands stamped
    before the reset."""
    loop = Loop(HOME)
    loop.home()
    loop.step(loop.command(HOME))  # the stream starts at the held arm, then jumps
    target = HOME + np.array([0.4, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
    for _ in range(60):
        cycle = loop.step(loop.command(target))
    assert cycle.state is DriverState.STREAMING
    loop.machine.estop()
    cycle = loop.step(loop.command(target))
    assert cycle.state is DriverState.FAULT and "estop" in loop.machine.faults
    assert not loop.machine.reset(loop.arm.read(), loop.now_ns)
    for _ in range(300):
        loop.step(loop.command(target))
    assert loop.machine.state is DriverState.FAULT
    stale = loop.command(target)
    assert loop.machine.reset(loop.arm.read(), loop.now_ns + 1)
    assert loop.machine.state is DriverState.HOMING and not loop.machine.faults
    loop.home()
    loop.step(stale)
    assert loop.machine.counters["before_start"] == 1
    assert loop.machine.state is DriverState.READY


def test_backend_failure_is_a_fault() -> None:
    """A backend error makes a fault named 'backend' with its message; cycles without a
    reading go on braking and holding."""
    loop = Loop(HOME)
    loop.home()
    loop.machine.backend_failed("CAN bus down")
    assert loop.machine.state is DriverState.FAULT
    assert loop.machine.faults == {"backend": "CAN bus down"}
    loop.now_ns += DT_NS
    cycle = loop.machine.cycle(loop.now_ns, None, None)
    assert cycle.state is DriverState.FAULT and cycle.tracking_error == 0.0


def test_refused_home_pose_is_a_homing_fault() -> None:
    """A home pose the filter refuses (here: the start is outside a joint's range, so every
    plan from it leaves the range) ends homing in a fault that gives the reason."""
    start = HOME.copy()
    start[3] = JointLimits().position_max[3] + 0.01
    loop = Loop(start)
    cycle = loop.step()
    assert cycle.state is DriverState.FAULT
    assert "home pose refused" in loop.machine.faults["homing"]


def test_cycle_before_enable_and_bad_config_raise() -> None:
    """cycle() before enable() raises; invalid configurations name the field."""
    machine = DriverStateMachine(SafetyConfig())
    with pytest.raises(StateMachineError, match="enable"):
        machine.cycle(0, None, None)
    with pytest.raises(StateMachineError, match="home_position"):
        StateMachineConfig(home_position=(0.0,) * 6)
    with pytest.raises(StateMachineError, match="tracking_error_cycles"):
        StateMachineConfig(tracking_error_cycles=0)
    with pytest.raises(StateMachineError, match="outside the joint limits"):
        DriverStateMachine(SafetyConfig(), StateMachineConfig(home_position=(3.0,) * 7))


_event = st.one_of(
    st.tuples(st.just("jump"), st.lists(st.floats(-3.0, 3.0), min_size=7, max_size=7)),
    st.tuples(st.just("nan"), st.integers(0, 6)),
    st.tuples(st.just("burst"), st.integers(1, 40)),
    st.tuples(st.just("silence"), st.integers(1, 80)),
    st.tuples(st.just("estop"), st.just(0)),
    st.tuples(st.just("reset"), st.just(0)),
    st.tuples(st.just("backend"), st.just(0)),
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(events=st.lists(_event, min_size=3, max_size=15))
def test_no_adversarial_stream_makes_the_setpoints_leave_the_limits(events: list) -> None:
    """Whatever happens — target jumps anywhere (in range or not), NaN commands, bursts of
    a drifting target, silences, e-stops, resets and backend faults — the setpoint stream
    stays inside every limit (finite differences of the positions sent), and after a final
    silence the driver is never left streaming."""
    loop = Loop(AWAY)
    loop.home()
    rng_target = HOME.copy()
    for kind, value in events:
        if kind == "jump":
            rng_target = HOME + np.array(value) * 0.3
            for _ in range(10):
                loop.step(loop.command(rng_target))
        elif kind == "nan":
            bad = rng_target.copy()
            bad[value] = math.nan
            loop.step(loop.command(bad))
        elif kind == "burst":
            for k in range(value):
                rng_target = rng_target + 0.01 * np.sin(np.arange(7) + k)
                loop.step(loop.command(rng_target))
        elif kind == "silence":
            for _ in range(value):
                loop.step()
        elif kind == "estop":
            loop.machine.estop()
            loop.step()
        elif kind == "reset":
            for _ in range(200):
                loop.step()
            loop.machine.reset(loop.arm.read(), loop.now_ns)
            loop.step()
        else:
            loop.machine.backend_failed("simulated CAN error")
            loop.step()
    for _ in range(300):
        loop.step()
    assert_within_limits(loop.setpoints, JointLimits())
    assert loop.machine.state in (
        DriverState.HOLD,
        DriverState.READY,
        DriverState.FAULT,
        DriverState.HOMING,
    )
