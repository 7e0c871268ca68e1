"""The WAM safety filter: limits hold whatever the command stream, the watchdog and e-stop
stop the arm in time, every rejection reason fires, keep-out targets are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from ruckig import RuckigError

from birdie.drivers.wam.errors import SafetyConfigError
from birdie.drivers.wam.keepout import KeepOut, KeepOutConfig
from birdie.drivers.wam.limits import JointLimits
from birdie.drivers.wam.safety import (
    REJECTION_REASONS,
    FilterMode,
    FilterStep,
    JointTarget,
    SafetyConfig,
    SafetyFilter,
)

DT = 0.002
DT_NS = 2_000_000
READY = np.array([0.0, 0.6, 0.0, 1.6, 0.0, 0.4, 0.0])
LIMITS = JointLimits()
LIM = LIMITS.arrays()


def _now(k: int) -> int:
    return (k + 1) * DT_NS


def _target(
    position, velocity=None, *, k: int, seq: int, acceleration=None, age_ns: int = 0
) -> JointTarget:
    velocity = np.zeros(7) if velocity is None else velocity
    return JointTarget(
        np.asarray(position), np.asarray(velocity), _now(k) - age_ns, seq, acceleration
    )


def _assert_within_limits(
    positions: np.ndarray, velocities: np.ndarray, accelerations: np.ndarray
) -> None:
    """Sent states and their 2 ms finite differences obey every limit (relative slack 1e-6)."""
    assert (
        np.isfinite(positions).all()
        and np.isfinite(velocities).all()
        and np.isfinite(accelerations).all()
    )
    tol = 1e-6
    assert np.all(positions >= LIM.position_min - tol) and np.all(
        positions <= LIM.position_max + tol
    )
    assert np.all(np.abs(velocities) <= LIM.velocity * (1 + tol) + tol)
    assert np.all(np.abs(accelerations) <= LIM.acceleration * (1 + tol) + tol)
    assert np.all(np.abs(np.diff(positions, axis=0)) / DT <= LIM.velocity * (1 + tol) + tol)
    assert np.all(np.abs(np.diff(velocities, axis=0)) / DT <= LIM.acceleration * (1 + tol) + tol)
    assert np.all(np.abs(np.diff(accelerations, axis=0)) / DT <= LIM.jerk * (1 + tol) + 1e-3)


def _stack(steps: list[FilterStep], start: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    p = np.vstack([start, *[s.setpoint.position for s in steps]])
    v = np.vstack([np.zeros(7), *[s.setpoint.velocity for s in steps]])
    a = np.vstack([np.zeros(7), *[s.setpoint.acceleration for s in steps]])
    return p, v, a


# One event per control cycle: silence, a command (possibly hostile), e-stop or its reset.
_float = st.floats(allow_nan=False, allow_infinity=False, width=64)
_command = st.tuples(
    st.just("command"),
    st.lists(st.floats(-0.8, 0.8), min_size=7, max_size=7),  # offset from READY [rad]
    st.lists(st.floats(-1.0, 1.0), min_size=7, max_size=7),  # fraction of the velocity limit
    st.one_of(st.none(), st.lists(st.floats(-0.5, 0.5), min_size=7, max_size=7)),  # of acc limit
    st.sampled_from(
        ["ok", "ok", "ok", "ok", "nan", "inf", "short", "stale", "future", "old_seq", "huge"]
    ),
)
_event = st.one_of(
    _command,
    st.tuples(st.just("silence"), st.integers(1, 60)),
    st.tuples(st.just("burst"), st.integers(2, 30), st.floats(0.05, 1.6)),
    st.tuples(
        st.just("chase"), st.integers(20, 200), st.integers(0, 6), st.sampled_from([-1.0, 1.0])
    ),
    st.just(("estop",)),
    st.just(("reset_estop",)),
)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(events=st.lists(_event, min_size=5, max_size=30), check_brake=st.booleans())
def test_no_command_stream_breaks_a_limit(events: list, check_brake: bool) -> None:
    """Through the filter, position, velocity, acceleration and jerk of the sent stream (and
    their finite differences over 2 ms) stay within the limits for adversarial streams:
    jumps, bursts of fresh targets, NaN/inf, wrong sizes, stale/future stamps, out-of-order
    sequence numbers, huge velocities, silences and e-stops."""
    filt = SafetyFilter(READY, SafetyConfig(check_brake=check_brake))
    steps: list[FilterStep] = []
    seq = 0
    k = 0
    rng = np.random.default_rng(len(events))
    for event in events:
        kind = event[0]
        if kind == "silence":
            for _ in range(event[1]):
                steps.append(filt.step(_now(k)))
                k += 1
            continue
        if kind == "estop":
            filt.estop()
            steps.append(filt.step(_now(k)))
            k += 1
            continue
        if kind == "reset_estop":
            filt.reset_estop()
            steps.append(filt.step(_now(k)))
            k += 1
            continue
        if kind == "burst":
            for _ in range(event[1]):
                seq += 1
                jump = READY + rng.uniform(-event[2], event[2], 7)
                steps.append(filt.step(_now(k), _target(jump, k=k, seq=seq)))
                k += 1
            continue
        if kind == "chase":  # one joint sent far away, re-commanded every cycle: reaches v_max
            _, cycles, joint, sign = event
            far = READY.copy()
            far[joint] = (
                LIM.position_max[joint] - 0.05 if sign > 0 else LIM.position_min[joint] + 0.05
            )
            for _ in range(cycles):
                seq += 1
                steps.append(filt.step(_now(k), _target(far, k=k, seq=seq)))
                k += 1
            continue
        _, offset, vel_frac, acc_frac, flavour = event
        seq += 1
        position = READY + np.array(offset)
        velocity = np.array(vel_frac) * LIM.velocity
        acceleration = None if acc_frac is None else np.array(acc_frac) * LIM.acceleration
        age = 0
        used_seq = seq
        if flavour == "nan":
            position[3] = math.nan
        elif flavour == "inf":
            velocity[0] = math.inf
        elif flavour == "short":
            position = position[:5]
        elif flavour == "stale":
            age = 200_000_000
        elif flavour == "future":
            age = -50_000_000
        elif flavour == "old_seq":
            used_seq = seq - 3
        elif flavour == "huge":
            velocity = velocity * 1e6
        elif flavour == "edge":  # one joint at its velocity limit, accelerating beyond it
            joint = int(np.argmax(np.abs(velocity)))
            direction = 1.0 if velocity[joint] >= 0.0 else -1.0
            position = READY.copy()
            velocity = np.zeros(7)
            acceleration = np.zeros(7)
            velocity[joint] = 0.995 * LIM.velocity[joint] * direction
            acceleration[joint] = 0.8 * LIM.acceleration[joint] * direction
        command = _target(
            position, velocity, k=k, seq=used_seq, acceleration=acceleration, age_ns=age
        )
        steps.append(filt.step(_now(k), command))
        k += 1
    steps.extend(filt.step(_now(k + i)) for i in range(5))
    _assert_within_limits(*_stack(steps, READY))
    assert sum(filt.counters[r] for r in REJECTION_REASONS) + filt.counters["accepted"] <= seq + 1


def _reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A smooth, feasible joint reference starting at rest at READY: q = READY + A (ωt − sin ωt)
    (position, velocity, acceleration)."""
    amp = np.array([0.2, -0.1, 0.2, -0.1, 0.2, 0.2, 0.2])
    w = 2.0
    return (
        READY + amp * (w * t - np.sin(w * t)),
        amp * w * (1 - np.cos(w * t)),
        amp * w * w * np.sin(w * t),
    )


def test_streams_a_feasible_reference_closely() -> None:
    """A feasible reference with feed-forward acceleration, a new target every cycle, is
    followed to within 1e-6 rad and nothing is rejected."""
    filt = SafetyFilter(READY)
    errors = []
    for k in range(750):
        p, v, a = _reference(k * DT)
        step = filt.step(_now(k), _target(p, v, k=k, seq=k, acceleration=a))
        assert step.accepted, filt.last_rejection_message
        errors.append(np.abs(step.setpoint.position - p).max())
    assert max(errors) < 1e-6
    assert step.calc_ns > 0


def _cruise(filt: SafetyFilter, cycles: int) -> list[FilterStep]:
    """Joint 1 sent towards a far target, re-commanded every cycle until cruising."""
    target = READY.copy()
    target[0] = LIM.position_max[0] - 0.05
    return [filt.step(_now(k), _target(target, k=k, seq=k)) for k in range(cycles)]


def test_watchdog_starts_the_stop_within_two_cycles() -> None:
    """Commands stop while joint 1 cruises at its velocity limit: within 2 cycles of the
    watchdog timeout the filter is stopping and joint 1 decelerates; it reaches a standstill
    within the limits and then holds still."""
    filt = SafetyFilter(
        READY.copy() - np.array([2.0, 0, 0, 0, 0, 0, 0]), SafetyConfig(watchdog_timeout=0.02)
    )
    steps = _cruise(filt, 200)
    assert steps[-1].setpoint.velocity[0] == pytest.approx(LIM.velocity[0])
    last_fresh = _now(199)
    k = 200
    after = []
    while len(after) < 400:
        after.append(filt.step(_now(k)))
        k += 1
    timeout_index = next(i for i in range(len(after)) if _now(200 + i) - last_fresh > 0.02e9)
    # The timeout elapses between cycles timeout_index − 1 and timeout_index.
    stop = next(i for i, s in enumerate(after) if s.mode is not FilterMode.TRACKING)
    assert stop - (timeout_index - 1) <= 2
    assert after[stop].mode is FilterMode.STOPPING
    assert after[stop + 1].setpoint.velocity[0] < after[stop - 1].setpoint.velocity[0]
    assert after[stop].setpoint.acceleration[0] < 0.0
    assert filt.counters["watchdog_stops"] == 1
    held = after[-50:]
    assert all(s.mode is FilterMode.HOLD for s in held)
    assert all(np.array_equal(s.setpoint.position, held[0].setpoint.position) for s in held)
    assert all(not s.setpoint.velocity.any() for s in held)
    _assert_within_limits(*_stack(steps + after, steps[0].setpoint.position))


def test_estop_brakes_holds_and_latches_until_reset() -> None:
    """An e-stop during a cruise brakes at once and holds; commands are refused with 'estop'
    until reset_estop(), after which they are accepted again."""
    start = READY.copy() - np.array([2.0, 0, 0, 0, 0, 0, 0])
    filt = SafetyFilter(start)
    steps = _cruise(filt, 150)
    filt.estop()
    assert filt.estop_latched
    steps.append(filt.step(_now(150)))
    assert steps[-1].mode is FilterMode.ESTOP
    steps.extend(filt.step(_now(151 + i)) for i in range(300))
    assert steps[-1].mode is FilterMode.ESTOP and not steps[-1].setpoint.velocity.any()
    refused = filt.step(_now(451), _target(READY, k=451, seq=1000))
    assert refused.rejection == "estop"
    np.testing.assert_array_equal(refused.setpoint.position, steps[-1].setpoint.position)
    filt.reset_estop()
    assert not filt.estop_latched and filt.mode is FilterMode.HOLD
    accepted = filt.step(_now(452), _target(READY, k=452, seq=1001))
    assert accepted.accepted and accepted.mode is FilterMode.TRACKING
    _assert_within_limits(*_stack([*steps, refused, accepted], start))


def _fresh() -> SafetyFilter:
    filt = SafetyFilter(READY)
    assert filt.step(_now(0), _target(READY, k=0, seq=1)).accepted
    return filt


def _over_limit_position() -> np.ndarray:
    q = READY.copy()
    q[3] = LIM.position_max[3] + 0.01
    return q


def _overshooting() -> tuple[np.ndarray, np.ndarray]:
    q = READY.copy()
    q[0] = LIM.position_max[0] - 0.01
    v = np.zeros(7)
    v[0] = 1.5
    return q, v


def _floor_pose() -> np.ndarray:
    q = np.array([0.0, 1.8, 0.0, 1.4, 0.0, 0.0, 0.0])
    assert KeepOut().first_violation(q[None]).zone == "floor"
    return q


@pytest.mark.parametrize(
    ("reason", "make"),
    [
        ("wrong_size", lambda: _target(READY[:6], k=1, seq=2)),
        ("wrong_size", lambda: JointTarget(READY, np.zeros(8), _now(1), 2)),
        ("non_finite", lambda: _target(np.where(np.arange(7) == 2, np.nan, READY), k=1, seq=2)),
        ("non_finite", lambda: _target(READY, np.full(7, np.inf), k=1, seq=2)),
        ("stale", lambda: _target(READY, k=1, seq=2, age_ns=60_000_000)),
        ("future_stamp", lambda: _target(READY, k=1, seq=2, age_ns=-10_000_000)),
        ("out_of_order", lambda: _target(READY, k=1, seq=1)),
        ("out_of_order", lambda: _target(READY, k=1, seq=0)),
        ("out_of_range", lambda: _target(_over_limit_position(), k=1, seq=2)),
        ("out_of_range", lambda: _target(READY, LIM.velocity * 1.01, k=1, seq=2)),
        (
            "out_of_range",
            lambda: _target(READY, LIM.velocity * 0.99, k=1, seq=2, acceleration=LIM.acceleration),
        ),
        ("overshoot", lambda: _target(*_overshooting(), k=1, seq=2)),
        ("keep_out", lambda: _target(_floor_pose(), k=1, seq=2)),
    ],
)
def test_each_rejection_reason(reason: str, make) -> None:
    """Each bad command is rejected with its reason, counted, reported, and the arm keeps
    holding where it was."""
    filt = _fresh()
    held = filt.step(_now(1)).setpoint.position
    step = filt.step(_now(1), make())
    assert step.rejection == reason and not step.accepted
    assert filt.counters[reason] == 1
    assert filt.last_rejection == reason and reason in filt.last_rejection_message
    np.testing.assert_allclose(step.setpoint.position, held, atol=1e-12)
    assert not step.setpoint.velocity.any()


def test_estop_rejection_reason() -> None:
    """With the e-stop latched a valid command is rejected with 'estop'."""
    filt = _fresh()
    filt.estop()
    assert filt.step(_now(1), _target(READY, k=1, seq=2)).rejection == "estop"


def test_infeasible_when_ruckig_raises() -> None:
    """When Ruckig raises on a state (the 'error in step 2' seen near the velocity limit), the
    command is rejected as 'infeasible' and the active plan continues."""

    class Raising:
        def __init__(self, inner):
            self.inner = inner

        def calculate(self, inp, trajectory):
            raise RuckigError("[ruckig] error in step 2")

    filt = _fresh()
    filt._otg = Raising(filt._otg)
    step = filt.step(_now(1), _target(READY + 0.1, k=1, seq=2))
    assert step.rejection == "infeasible" and filt.counters["infeasible"] == 1


def test_keep_out_refusal_leaves_the_arm_holding() -> None:
    """A target that would swing the racket into the floor is refused and the arm holds; the
    same target is also refused when approached in small steps, once a step would enter."""
    filt = _fresh()
    steps = [filt.step(_now(1 + i)) for i in range(5)]
    refused = filt.step(_now(6), _target(_floor_pose(), k=6, seq=2))
    assert refused.rejection == "keep_out"
    assert "floor" in filt.last_rejection_message
    later = [filt.step(_now(7 + i)) for i in range(20)]
    for s in [*steps, refused, *later]:
        np.testing.assert_allclose(s.setpoint.position, READY, atol=1e-12)


def test_target_reaching_into_the_net_is_refused() -> None:
    """With the net within reach (x = 1.2 m), a target that swings the arm forward and down
    into it is refused as keep-out naming the net, and the arm holds."""
    filt = SafetyFilter(READY, SafetyConfig(keepout=KeepOutConfig(net_x=1.2)))
    into_net = np.array([0.0, 1.4, 0.0, 0.0, 0.0, 0.0, 0.0])
    step = filt.step(_now(0), _target(into_net, k=0, seq=1))
    assert step.rejection == "keep_out" and "net" in filt.last_rejection_message
    np.testing.assert_allclose(step.setpoint.position, READY, atol=1e-12)


SWING_START = np.array([0.0, 1.4, 0.0, 1.2, 0.0, 0.0, 0.0])


def _swing_target() -> tuple[np.ndarray, np.ndarray]:
    """A wrist target just clear of the floor margin, moving on towards it at 2.5 rad/s."""
    target = SWING_START.copy()
    target[5] = 0.05
    velocity = np.zeros(7)
    velocity[5] = 2.5
    return target, velocity


def test_brake_check_refuses_a_target_whose_brake_enters_a_zone() -> None:
    """With check_brake, a target that is clear but whose stop after it would dip the racket
    into the floor margin is refused, and the arm holds."""
    filt = SafetyFilter(SWING_START, SafetyConfig(check_brake=True))
    step = filt.step(_now(0), _target(*_swing_target(), k=0, seq=1))
    assert step.rejection == "keep_out" and "floor" in filt.last_rejection_message
    np.testing.assert_allclose(step.setpoint.position, SWING_START, atol=1e-12)


def test_default_checks_only_the_way_to_the_target() -> None:
    """By default (no brake check) the same target is accepted: the keep-out check covers the
    trajectory to each target, and the stop after the last one can end inside a margin (here
    with the watchdog set long enough not to cut the plan short)."""
    filt = SafetyFilter(SWING_START, SafetyConfig(watchdog_timeout=5.0))
    assert filt.step(_now(0), _target(*_swing_target(), k=0, seq=1)).accepted
    final = [filt.step(_now(k)) for k in range(1, 1000)][-1]
    assert final.mode is FilterMode.HOLD
    assert KeepOut().first_violation(final.setpoint.position[None]).zone == "floor"


def test_an_arm_left_inside_a_margin_can_be_led_out_but_not_deeper() -> None:
    """When the unchecked stop after an accepted target leaves the racket inside the floor
    margin, a command back towards the start (never deeper) is accepted as an escape, one
    that would go deeper is still refused, and streaming the start pose leads the arm out."""
    filt = SafetyFilter(SWING_START, SafetyConfig(watchdog_timeout=5.0))
    assert filt.step(_now(0), _target(*_swing_target(), k=0, seq=1)).accepted
    held = [filt.step(_now(k)) for k in range(1, 1000)][-1].setpoint.position
    inside = KeepOut().clearance(held[None]).world[0]
    assert inside < 0.0
    deeper = held.copy()
    deeper[5] += 0.05
    refused = filt.step(_now(1000), _target(deeper, k=1000, seq=2))
    assert refused.rejection == "keep_out"
    out = held + 0.01 * (SWING_START - held) / np.abs(SWING_START - held).max()
    assert filt.step(_now(1001), _target(out, k=1001, seq=3)).accepted
    assert filt.guard.escapes >= 1
    steps = [
        filt.step(_now(1002 + i), _target(SWING_START, k=1002 + i, seq=4 + i)) for i in range(400)
    ]
    final = steps[-1].setpoint.position
    assert KeepOut().clearance(final[None]).world[0] > 0.0  # led out of the margin
    assert steps[-1].accepted


def test_rejected_commands_do_not_feed_the_watchdog() -> None:
    """A stream of rejected (NaN) commands after a move does not keep the arm tracking: the
    watchdog still stops it."""
    filt = SafetyFilter(READY, SafetyConfig(watchdog_timeout=0.02))
    far = READY.copy()
    far[0] += 1.0
    filt.step(_now(0), _target(far, k=0, seq=1))
    bad = np.full(7, np.nan)
    modes = [filt.step(_now(k), _target(bad, k=k, seq=k + 1)).mode for k in range(1, 30)]
    assert FilterMode.STOPPING in modes
    assert filt.counters["non_finite"] == 29


def test_reset_holds_a_new_position_and_forgets_sequence() -> None:
    """reset() holds the given position with zero velocity and accepts sequence numbers from
    the start again (a restarted driver does not resume an old trajectory)."""
    filt = _fresh()
    filt.reset(READY + 0.05, now_ns=_now(10))
    step = filt.step(_now(10))
    np.testing.assert_allclose(step.setpoint.position, READY + 0.05)
    assert step.mode is FilterMode.HOLD
    assert filt.step(_now(11), _target(READY + 0.05, k=11, seq=1)).accepted


def test_reset_catches_a_moving_arm_and_brakes_it_within_the_limits() -> None:
    """reset() with a measured velocity (an arm still coasting when a restarted driver
    starts) continues from that velocity and brakes to a standstill within the velocity,
    acceleration and jerk limits, then holds; the first setpoint moves on from the measured
    position the way the arm does instead of jumping back to rest."""
    filt = _fresh()
    qd = np.array([1.2, -0.8, 0.5, 1.0, -1.5, 0.9, 2.0])
    filt.reset(READY, now_ns=_now(0), velocity=qd)
    steps = [filt.step(_now(k)) for k in range(1, 400)]
    positions = np.array([s.setpoint.position for s in steps])
    velocities = np.array([s.setpoint.velocity for s in steps])
    accelerations = np.array([s.setpoint.acceleration for s in steps])
    _assert_within_limits(positions, velocities, accelerations)
    np.testing.assert_allclose(positions[0], READY + qd * DT, atol=1e-5)
    jerk = np.diff(accelerations, axis=0) / DT
    assert np.all(np.abs(jerk) <= np.asarray(LIMITS.jerk) * (1 + 1e-6) + 1e-6)
    assert steps[0].mode is FilterMode.STOPPING and steps[-1].mode is FilterMode.HOLD
    assert np.abs(velocities[-1]).max() == 0.0
    assert filt.counters["stop_errors"] == 0
    with pytest.raises(SafetyConfigError, match="velocity must be 7 finite"):
        filt.reset(READY, now_ns=0, velocity=np.full(7, np.nan))


def test_reset_with_an_acceleration_plans_the_next_command_from_that_exact_state() -> None:
    """reset() with a velocity and an acceleration (the state a recording says was sent) plans
    the next accepted command from exactly that state, as a filter that had sent it would;
    with no command it brakes from it within the jerk limit; a non-finite one is refused."""
    qd = np.array([0.9, -0.4, 0.3, 0.6, -0.8, 0.5, 0.7])
    qdd = np.array([2.0, -1.0, 0.5, 1.5, -2.0, 1.0, 0.5])
    target = _target(READY + qd * DT, velocity=qd, k=1, seq=1_000)
    reset = _fresh()
    reset.reset(READY, now_ns=_now(0), velocity=qd, acceleration=qdd)
    direct = _fresh()
    direct._plan.position, direct._plan.velocity, direct._plan.acceleration = (
        READY.tolist(),
        qd.tolist(),
        qdd.tolist(),
    )
    a, b = reset.step(_now(1), target), direct.step(_now(1), target)
    assert a.accepted and b.accepted
    np.testing.assert_array_equal(a.setpoint.position, b.setpoint.position)
    np.testing.assert_array_equal(a.setpoint.acceleration, b.setpoint.acceleration)
    braking = _fresh()
    braking.reset(READY, now_ns=_now(0), velocity=qd, acceleration=qdd)
    first = braking.step(_now(1))
    assert first.mode is FilterMode.STOPPING
    assert np.all(np.abs(first.setpoint.acceleration - qdd) <= np.asarray(LIMITS.jerk) * DT + 1e-9)
    with pytest.raises(SafetyConfigError, match="acceleration must be 7 finite"):
        braking.reset(READY, now_ns=0, acceleration=np.full(7, np.inf))


def test_a_plan_that_synchronisation_makes_long_is_replanned_per_joint() -> None:
    """From a state near the acceleration limits, the time-synchronised plan to a target one
    cycle ahead takes 0.62 s while no joint needs more than 0.07 s on its own; the filter
    re-plans without synchronisation and keeps the short plan, within the limits."""
    filt = SafetyFilter(READY, SafetyConfig(keepout=None))
    # A state the stream could have reached (set directly: it needs many cycles otherwise).
    filt._plan.position = READY.tolist()
    filt._plan.velocity = [
        -0.007690691325247689,
        0.4473149360944553,
        0.10344393035945754,
        0.7103068989315037,
        1.3979939863316233,
        -0.04908783731425903,
        0.45227263098194825,
    ]
    filt._plan.acceleration = [
        -3.062949893594513,
        -8.110846827564172,
        3.9823601938157203,
        6.860763336135367,
        12.147956246857404,
        10.362268136896189,
        0.35592348909881943,
    ]
    target = READY + np.array(
        [
            -2.1212445699486872e-05,
            0.0008781848308333095,
            0.00021496052916966137,
            0.0014341653670110052,
            0.0028204790805196798,
            -7.730283991454961e-05,
            0.0009050802217180865,
        ]
    )
    velocity = np.array(
        [
            -0.013374336005140416,
            0.43075822088861787,
            0.11157057284176124,
            0.723773489317365,
            1.4225826918694155,
            -0.028140853380202547,
            0.45271914712413447,
        ]
    )
    acceleration = np.array(
        [
            -2.6206947862982126,
            -8.445868378273241,
            4.144282288487974,
            6.6058270497259635,
            12.440749290934924,
            10.584715797160294,
            0.09059265308741715,
        ]
    )
    step = filt.step(_now(0), _target(target, velocity, k=0, seq=1, acceleration=acceleration))
    assert step.accepted and filt.counters["unsynchronized"] == 1
    assert filt._plan.approach.duration < 0.08
    steps = [filt.step(_now(k)) for k in range(1, 60)]
    _assert_within_limits(
        np.array([s.setpoint.position for s in steps]),
        np.array([s.setpoint.velocity for s in steps]),
        np.array([s.setpoint.acceleration for s in steps]),
    )


def test_an_unsynchronised_plan_never_coasts_a_finished_joint_past_its_limits() -> None:
    """Planned joint by joint, a joint reaches its target early; Ruckig then carries it on
    at the target's velocity and acceleration until the slowest joint arrives, beyond what
    its extrema (the range check) describe. Here joint 1 arrives after 20 ms at -1.87 rad/s
    accelerating at -5.2 rad/s²; carried on to the watchdog's stop it would pass the
    2 rad/s limit by 5 %. The filter ends such a plan where the first joint with a moving
    target arrives and brakes from there, so the stream keeps every limit."""
    filt = SafetyFilter(READY, SafetyConfig(keepout=None))
    filt._plan.position = READY.tolist()
    filt._plan.velocity = [1.6696, -1.7863, -1.2486, -1.8210, -0.1032, 0.2615, 0.2757]
    filt._plan.acceleration = [5.2513, -3.8307, -0.9051, -5.2629, -7.2459, -3.1683, -12.7799]
    target = READY + np.array([0.04303, -0.03700, 0.04994, 0.02037, 0.00755, -0.02592, 0.00106])
    velocity = np.array([-1.48022, -1.87131, 1.65898, 1.80059, -0.43983, 0.74896, 0.40831])
    acceleration = np.array([9.84818, -5.20679, 1.69376, 8.49277, 1.17306, -0.44096, -6.05158])
    step = filt.step(_now(0), _target(target, velocity, k=0, seq=1, acceleration=acceleration))
    assert step.accepted and filt.counters["unsynchronized"] == 1
    steps = [filt.step(_now(k)) for k in range(1, 300)]
    assert steps[-1].mode is FilterMode.HOLD
    sent = [step, *steps]
    _assert_within_limits(
        np.array([s.setpoint.position for s in sent]),
        np.array([s.setpoint.velocity for s in sent]),
        np.array([s.setpoint.acceleration for s in sent]),
    )


def test_config_is_validated() -> None:
    """Non-positive periods and a watchdog shorter than a cycle are refused."""
    with pytest.raises(SafetyConfigError, match="dt"):
        SafetyConfig(dt=0.0)
    with pytest.raises(SafetyConfigError, match="watchdog_timeout"):
        SafetyConfig(watchdog_timeout=0.001)
    with pytest.raises(SafetyConfigError, match="max_age"):
        SafetyConfig(max_age=-1.0)
    with pytest.raises(SafetyConfigError, match="position"):
        SafetyFilter(np.zeros(6))


@pytest.mark.parametrize("cut", [60, 140, 220, 300, 380])
def test_with_brake_check_a_stream_into_the_floor_never_ends_inside(cut: int) -> None:
    """With check_brake, a streamed wrist swing heading for the floor (commands re-checked
    every cycle, mostly through the cheap tube test) is refused in time: wherever the stream
    stops, every state the arm is then sent, up to its standstill, is clear of every zone."""
    filt = SafetyFilter(SWING_START, SafetyConfig(check_brake=True, watchdog_timeout=5.0))
    keepout = KeepOut()
    sent = []
    w = 1.5  # rad/s, reached smoothly: q6 = start + w (t − sin(ωt)/ω) with ω = w / 0.75
    omega = w / 0.75
    for k in range(cut):
        t = (k + 1) * DT
        q = SWING_START.copy()
        v = np.zeros(7)
        a = np.zeros(7)
        q[5] += w * (t - np.sin(omega * t) / omega)
        v[5] = w * (1.0 - np.cos(omega * t))
        a[5] = w * omega * np.sin(omega * t)
        sent.append(
            filt.step(_now(k), _target(q, v, k=k, seq=k + 1, acceleration=a)).setpoint.position
        )
    sent.extend(filt.step(_now(k)).setpoint.position for k in range(cut, cut + 600))
    assert filt.mode is FilterMode.HOLD
    assert keepout.first_violation(np.array(sent)) is None
    if cut >= 300:
        assert filt.counters["keep_out"] > 0
    assert filt.guard.certificate_hits > filt.guard.full_checks
