"""``birdie wam`` as a real process against the real ``birdie simrig`` process.

Real time: the driver homes and holds; a streamed sway is followed within the limits; each
rejection reason shows in the status with the arm holding; a SIGKILLed commander leaves the
arm braked and held by the watchdog; the e-stop latches; a SIGKILLed and restarted driver
comes back in hold and does not follow the old trajectory. Lockstep: the rig never misses
the driver's command or acknowledgement, and with ``wait_for_command`` the arm is sent the
commander's command of the same tick. The Barrett backend fails at start, saying why.

Run as ``python -m tests.integration.test_wam_node ENDPOINT`` this module is the commander
process of the watchdog test: it streams a sway at 500 Hz until it is killed.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

from birdie.bus import keys
from birdie.bus.clock import LockstepParticipant, SimClock
from birdie.bus.pubsub import Publisher, Received, Subscriber
from birdie.bus.rate import Rate
from birdie.bus.schemas.birdie_pb2 import (
    DriverState,
    DriverStatus,
    Heartbeat,
    JointCommand,
    WamReset,
)
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.drivers.wam.backend import ArmReading
from birdie.drivers.wam.command_intake import command_target
from birdie.drivers.wam.limits import JointLimits
from birdie.drivers.wam.node_config import WamNodeConfig
from birdie.drivers.wam.states import DEFAULT_HOME, DriverStateMachine
from birdie.drivers.wam.states import DriverState as DriverStateKind
from tests.conftest import free_tcp_port, kill_group

ROOT = Path(__file__).resolve().parents[2]
HOME = np.array(DEFAULT_HOME)
LIM = JointLimits()
WATCHDOG_S = 0.05
PERIOD_S = 0.002
WALL = {"clock": "wall"}  # for the commands a test stamps with time.time_ns()
QUIET_RIG = {"first_serve_s": 1000.0, "scene_hz": 0, "truth_hz": 10.0}


def sway(t: float) -> tuple[list[float], list[float], list[float]]:
    """Joint 0 sways about home: 0.15 rad amplitude, 2 s period (position, velocity, accel)."""
    w = math.pi
    p, v, a = HOME.tolist(), [0.0] * 7, [0.0] * 7
    p[0] += 0.15 * math.sin(w * t)
    v[0] = 0.15 * w * math.cos(w * t)
    a[0] = -0.15 * w * w * math.sin(w * t)
    return p, v, a


def start(endpoint: str, *args: str, params: dict | None = None) -> subprocess.Popen:
    """``birdie ARGS`` in its own process group, connected to the test's router."""
    extra = ["--params-json", json.dumps(params)] if params else []
    return subprocess.Popen(
        [sys.executable, "-m", "birdie.launch.cli", *args, *extra],
        env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint},
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


class Watch:
    """Records the driver's status, sent setpoints and state, and the commands on the bus."""

    def __init__(self, session: zenoh.Session) -> None:
        self.lock = threading.Lock()
        self.status: list[DriverStatus] = []
        self.sent: list[Received[JointCommand]] = []
        self.state: list[Received[JointStates]] = []
        self.commands: list[Received[JointCommand]] = []
        self._subs = [
            Subscriber(session, keys.WAM_STATUS, DriverStatus, self._keep(self.status, True)),
            Subscriber(session, keys.WAM_SENT, JointCommand, self._keep(self.sent)),
            Subscriber(session, keys.WAM_STATE, JointStates, self._keep(self.state)),
            Subscriber(session, keys.WAM_COMMAND, JointCommand, self._keep(self.commands)),
        ]

    def _keep(self, into: list, message_only: bool = False):
        def keep(received: Received) -> None:
            with self.lock:
                into.append(received.message if message_only else received)

        return keep

    def wait_state(self, state: int, timeout: float, after: int = 0) -> DriverStatus:
        """The first status (from index ``after``) in ``state``; fails after ``timeout`` [s]."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                for status in self.status[after:]:
                    if status.state == state:
                        return status
            time.sleep(0.01)
        raise AssertionError(f"no status in {DriverState.Name(state)}: {self.last_status()}")

    def wait_for(self, predicate, timeout: float) -> DriverStatus:
        """The first status for which ``predicate(status)`` holds, waiting up to ``timeout``."""
        deadline = time.monotonic() + timeout
        seen = 0
        while time.monotonic() < deadline:
            with self.lock:
                batch, seen = self.status[seen:], len(self.status)
            for status in batch:
                if predicate(status):
                    return status
            time.sleep(0.01)
        raise AssertionError(f"no matching status; last: {self.last_status()}")

    def last_status(self) -> DriverStatus | None:
        with self.lock:
            return self.status[-1] if self.status else None

    def close(self) -> None:
        for sub in self._subs:
            sub.close()


def counters(status: DriverStatus) -> dict[str, int]:
    return {c.name: c.value for c in status.counters}


def sent_arrays(sent: list[Received[JointCommand]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    q = np.array([r.message.position for r in sent])
    v = np.array([r.message.velocity for r in sent])
    a = np.array([r.message.acceleration for r in sent])
    return q, v, a


def assert_within_limits(sent: list[Received[JointCommand]]) -> None:
    """Every sent setpoint inside the joint range, its velocity and acceleration within the
    limits (the filter's own values; the unit tests check them by finite differences)."""
    q, v, a = sent_arrays(sent)
    assert (q >= np.array(LIM.position_min) - 1e-9).all()
    assert (q <= np.array(LIM.position_max) + 1e-9).all()
    assert (np.abs(v) <= np.array(LIM.velocity) * (1 + 1e-9)).all()
    assert (np.abs(a) <= np.array(LIM.acceleration) * (1 + 1e-9)).all()


@pytest.mark.integration
def test_homes_follows_a_stream_and_a_killed_commander_leaves_it_held() -> None:
    """The driver homes (home 0.2 rad from the rig's start) within the limits and is READY;
    a commander process's sway, stamped with the rig's clock (the driver's default clock),
    is followed (STREAMING, sent and measured amplitude match);
    SIGKILL of the commander: the driver is in HOLD within the watchdog timeout + 2 cycles
    of the last command's arrival here, + 20 ms for two processes' wake-up and delivery on
    a shared machine (the 2-cycle bound itself is checked exactly, in simulated time, in
    tests/drivers/test_wam_states.py), and the arm stays still; when
    the rig is killed, the driver faults naming the backend."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    home = HOME.copy()
    home[0] += 0.2
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        watch = Watch(session)
        rig = start(endpoint, "simrig", "--no-cameras", params=QUIET_RIG)
        wam = start(endpoint, "wam", params={"home_position": home.tolist()})
        commander = None
        try:
            watch.wait_state(DriverState.DRIVER_READY, 30.0)
            with watch.lock:
                homing = list(watch.sent)
            commander = subprocess.Popen(
                [sys.executable, "-m", "tests.integration.test_wam_node", endpoint, "0.2"],
                cwd=ROOT,
                start_new_session=True,
            )
            streaming = watch.wait_state(DriverState.DRIVER_STREAMING, 15.0)
            time.sleep(2.2)
            with watch.lock:
                mark = len(watch.sent)
                state_mark = len(watch.state)
            kill_group(commander)
            time.sleep(0.6)
            with watch.lock:
                last_command_ns = max(r.recv_ns for r in watch.commands)
                held_status = [s for s in watch.status if s.state == DriverState.DRIVER_HOLD]
                streamed, after = list(watch.sent[mark - 1000 : mark]), list(watch.sent[mark:])
                measured = [
                    r.message.joints[0].position
                    for r in watch.state[state_mark - 1000 : state_mark]
                ]
                final_state = watch.state[-1].message
                status_mark = len(watch.status)
            kill_group(rig)
            lost = watch.wait_state(DriverState.DRIVER_FAULT, 5.0, after=status_mark)
        finally:
            for proc in (commander, wam, rig):
                if proc is not None:
                    kill_group(proc)
            watch.close()
    assert streaming is not None
    np.testing.assert_allclose(homing[-1].message.position, home, atol=1e-6)
    assert abs(homing[0].message.position[0] - HOME[0]) < 0.01
    assert_within_limits(homing + streamed + after)
    q, _, _ = sent_arrays(streamed)
    assert (
        abs(q[:, 0].max() - (home[0] + 0.15)) < 0.01
        and abs(q[:, 0].min() - (home[0] - 0.15)) < 0.01
    )
    assert abs(max(measured) - q[:, 0].max()) < 0.02 and abs(min(measured) - q[:, 0].min()) < 0.02
    assert held_status, "no HOLD after the commander was killed"
    delay_s = (held_status[0].stamp_ns - last_command_ns) * 1e-9
    assert delay_s <= WATCHDOG_S + 2 * PERIOD_S + 0.02, delay_s
    q_after, v_after, _ = sent_arrays(after[-200:])
    assert not v_after.any() and np.ptp(q_after, axis=0).max() == 0.0
    assert max(abs(j.velocity) for j in final_state.joints) < 0.01
    assert any(f.startswith("backend: no joint state from the rig") for f in lost.faults)


@pytest.mark.integration
def test_every_rejection_shows_in_the_status_with_the_arm_holding_and_estop_latches() -> None:
    """Against the rig: a first command too far from the held arm, then wrong-size,
    non-finite, stale, future, out-of-order, out-of-range, overshooting and keep-out
    commands are each rejected with their reason in the status
    (counter and last reason) while every sent setpoint stays at home at rest; a put on the
    e-stop key makes a latched FAULT in which a valid command is rejected ('estop'); an empty
    put and a WamReset without a reason on the reset key are dropped and counted, and a
    valid WamReset clears it: the driver homes again and is READY."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        watch = Watch(session)
        commands = Publisher(session, keys.WAM_COMMAND, JointCommand)
        rig = start(endpoint, "simrig", "--no-cameras", params=QUIET_RIG)
        # A start tolerance wide enough that the far targets below reach the filter's own
        # checks from the held arm (only `far` lies beyond it).
        wam = start(endpoint, "wam", params={**WALL, "start_tolerance": 3.0})
        seq = iter(range(1000, 10_000))

        def put(position, velocity=None, *, stamp_shift_s: float = 0.0, seq_: int | None = None):
            commands.put(
                JointCommand(
                    stamp_ns=time.time_ns() + round(stamp_shift_s * 1e9),
                    seq=next(seq) if seq_ is None else seq_,
                    position=list(position),
                    velocity=list(np.zeros(7) if velocity is None else velocity),
                )
            )

        over = HOME.copy()
        over[3] = LIM.position_max[3] + 0.01
        edge, toward = HOME.copy(), np.zeros(7)
        edge[0], toward[0] = LIM.position_max[0] - 0.01, 1.5
        floor = np.array([0.0, 1.8, 0.0, 1.4, 0.0, 0.0, 0.0])
        far = HOME.copy()
        far[4] = -4.0  # 4 rad from the held arm, inside the range
        cases = [
            ("wrong_size", lambda: put(HOME[:6])),
            ("non_finite", lambda: put(np.where(np.arange(7) == 2, np.nan, HOME))),
            ("stale", lambda: put(HOME, stamp_shift_s=-0.3)),
            ("future_stamp", lambda: put(HOME, stamp_shift_s=0.3)),
            ("out_of_order", lambda: put(HOME, seq_=5)),
            ("out_of_range", lambda: put(over)),
            ("overshoot", lambda: put(edge, toward)),
            ("keep_out", lambda: put(floor)),
        ]
        seen: dict[str, DriverStatus] = {}
        try:
            watch.wait_state(DriverState.DRIVER_READY, 30.0)
            time.sleep(0.5)  # so that "stale" stamps are after the driver's start
            put(far)  # READY: a stream must start at the held arm
            seen["start_too_far"] = watch.wait_for(
                lambda s: s.last_rejection_reason == "start_too_far", 5.0
            )
            put(HOME)
            moved_on = (DriverState.DRIVER_STREAMING, DriverState.DRIVER_HOLD)
            watch.wait_for(lambda s: s.state in moved_on, 5.0)  # accepted: READY → ...
            for reason, send in cases:
                send()
                seen[reason] = watch.wait_for(lambda s, r=reason: s.last_rejection_reason == r, 5.0)
            session.put(keys.WAM_ESTOP, b"")
            fault = watch.wait_state(DriverState.DRIVER_FAULT, 5.0)
            put(HOME)
            rejected = watch.wait_for(lambda s: s.last_rejection_reason == "estop", 5.0)
            time.sleep(0.5)
            final = watch.last_status()
            with watch.lock:
                sent = list(watch.sent)
            resets = Publisher(session, keys.WAM_RESET, WamReset)
            beats = Subscriber(session, keys.node_heartbeat("wam"), Heartbeat, queue_size=4)
            session.put(keys.WAM_RESET, b"")  # not a reset request: dropped and counted
            resets.put(WamReset(stamp_ns=time.time_ns(), requester="test"))  # no reason
            time.sleep(1.0)
            still = watch.last_status()
            beats.drain()
            beat = beats.recv(timeout=2.0)
            beats.close()
            with watch.lock:
                before_reset = len(watch.status)
            resets.put(WamReset(stamp_ns=time.time_ns(), requester="test", reason="e-stop test"))
            after_reset = watch.wait_state(DriverState.DRIVER_READY, 15.0, after=before_reset)
        finally:
            kill_group(wam)
            kill_group(rig)
            watch.close()
            commands.close()
    for reason, status in seen.items():
        assert counters(status)[reason] >= 1, reason
        assert reason in status.message
    q, v, _ = sent_arrays(sent)
    assert np.abs(q - HOME).max() < 1e-6 and np.abs(v).max() < 1e-6
    assert any(f.startswith("estop") for f in fault.faults)
    assert counters(rejected)["estop"] >= 1
    assert final.state == DriverState.DRIVER_FAULT and counters(final)["estop_requests"] == 1
    assert still.state == DriverState.DRIVER_FAULT and counters(still)["reset_requests"] == 0
    assert beat is not None, "no heartbeat from the driver"
    dropped = {c.name: c.value for c in beat.message.counters}
    assert dropped["birdie/wam/reset:invalid"] == 1, dropped
    assert dropped["birdie/wam/reset:wrong_type"] == 1, dropped  # the empty put
    assert counters(after_reset)["resets"] == 1 and not after_reset.faults
    hygiene = " ".join([*final.realtime_granted, *final.realtime_denied])
    assert "gc_frozen" in final.realtime_granted
    assert "mlockall" in hygiene and "SCHED_FIFO" in hygiene


@pytest.mark.integration
def test_a_killed_and_restarted_driver_comes_back_in_hold_and_ignores_the_old_trajectory() -> None:
    """A ramp of joint 0 is streamed; the driver is SIGKILLed half-way. While a new driver
    starts, the rest of the ramp is replayed with its original stamps (all before the new
    start). The new driver starts holding where the arm stopped, homes, is READY and never
    STREAMING, counts the old commands as before its start, and never moves towards the
    ramp's end."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        watch = Watch(session)
        commands = Publisher(session, keys.WAM_COMMAND, JointCommand)
        rig = start(endpoint, "simrig", "--no-cameras", params=QUIET_RIG)
        first = start(endpoint, "wam", params=WALL)
        second = None
        try:
            watch.wait_state(DriverState.DRIVER_READY, 30.0)
            rate, t0 = Rate(500.0), time.time_ns()
            ramp = []
            for k in range(1500):
                p = HOME.copy()
                p[0] += 0.5 * min(1.0, k / 1000)
                v = np.zeros(7)
                v[0] = 0.25 if k < 1000 else 0.0
                ramp.append(
                    JointCommand(
                        stamp_ns=t0 + k * 2_000_000, seq=k, position=p.tolist(), velocity=v.tolist()
                    )
                )
            for message in ramp[:500]:
                message.stamp_ns = time.time_ns()
                commands.put(message)
                rate.sleep()
            first.kill()
            first.wait(timeout=5)
            time.sleep(0.1)
            with watch.lock:
                killed_at = watch.state[-1].message.joints[0].position
                status_mark = len(watch.status)
                sent_mark = len(watch.sent)
            second = start(endpoint, "wam", params=WALL)
            for message in ramp[500:]:
                commands.put(message)
                time.sleep(0.002)
            watch.wait_state(DriverState.DRIVER_READY, 30.0, after=status_mark)
            for message in ramp[500:]:
                commands.put(message)
                rate.sleep()
            time.sleep(0.2)
            with watch.lock:
                restarted = [s for s in watch.status[status_mark:]]
                sent = list(watch.sent[sent_mark:])
        finally:
            for proc in (first, second, rig):
                if proc is not None:
                    kill_group(proc)
            watch.close()
            commands.close()
    assert 0.15 < killed_at - HOME[0] < 0.35, killed_at
    states = {s.state for s in restarted}
    assert DriverState.DRIVER_STREAMING not in states and DriverState.DRIVER_READY in states
    assert counters(restarted[-1])["before_start"] > 100
    q, _, _ = sent_arrays(sent)
    assert abs(q[0, 0] - killed_at) < 0.01, "the new driver did not start where the arm was"
    assert q[:, 0].max() <= killed_at + 0.01
    np.testing.assert_allclose(q[-1], HOME, atol=1e-6)
    assert_within_limits(sent)


def lockstep_command(t: float) -> tuple[list[float], list[float], list[float]]:
    """Home until 0.2 s, then joint 0 leaves it smoothly: 0.1 (1 − cos(π (t − 0.2))) rad."""
    p, v, a = HOME.tolist(), [0.0] * 7, [0.0] * 7
    if t > 0.2:
        w, s = math.pi, t - 0.2
        p[0] += 0.1 * (1.0 - math.cos(w * s))
        v[0] = 0.1 * w * math.sin(w * s)
        a[0] = 0.1 * w * w * math.cos(w * s)
    return p, v, a


class TickCommander:
    """A lockstep participant ("cmd") that publishes :func:`lockstep_command` stamped for each
    tick, then acknowledges it."""

    def __init__(self, session: zenoh.Session) -> None:
        self.clock = SimClock(session)
        self.participant = LockstepParticipant(session, "cmd")
        self.publisher = Publisher(session, keys.WAM_COMMAND, JointCommand, express=True)
        self.sent: dict[int, JointCommand] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        last = -1
        while not self._stop.is_set():
            clock = self.clock.wait_for_tick(last, 0.1)
            if clock is None:
                continue
            p, v, a = lockstep_command(clock.stamp_ns * 1e-9)
            command = JointCommand(
                stamp_ns=clock.stamp_ns, seq=clock.tick, position=p, velocity=v, acceleration=a
            )
            self.publisher.put(command, stamp_ns=clock.stamp_ns)
            self.sent[clock.stamp_ns] = command
            self.participant.ack(clock.tick)
            last = clock.tick

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        for item in (self.clock, self.participant, self.publisher):
            item.close()


def replay(
    commands: dict[int, JointCommand], states: list[Received[JointStates]], from_ns: int
) -> dict[int, np.ndarray]:
    """The setpoints a driver state machine sends when it gets, at every tick from
    ``from_ns``, the command stamped for that tick (and the rig's joint state of the tick);
    before ``from_ns`` (the commander still holds home) it is brought to the same rest."""
    config = WamNodeConfig()
    machine = DriverStateMachine(config.safety(), config.machine())
    out = {}
    for received in states:
        stamp = received.message.timestamp.ToNanoseconds()
        joints = received.message.joints
        reading = ArmReading(
            np.array([j.position for j in joints]),
            np.array([j.velocity for j in joints]),
            np.array([j.effort for j in joints]),
            stamp,
        )
        if machine.state is DriverStateKind.DISABLED:
            machine.enable(reading, stamp)
        command = commands.get(stamp)
        target = None if command is None else command_target(command)
        out[stamp] = machine.cycle(stamp, reading, target).setpoint.position
    return {stamp: q for stamp, q in out.items() if stamp >= from_ns}


@pytest.mark.integration
def test_lockstep_every_tick_is_commanded_and_the_commanders_tick_is_sent() -> None:
    """In lockstep with the driver and a commander as participants, the rig runs one serve
    and exits 0 (no missed acknowledgement or command); the driver's joint states and sent
    setpoints cover every tick in order; and once the commander moves, every setpoint sent
    equals (1e-12) a replay through the state machine given the command stamped for the
    same tick (a replay one tick late differs by 2e-7 rad in the first ticks
    of the motion, and by up to v·dt ≈ 6e-4 rad later)."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        watch = Watch(session)
        commander = TickCommander(session)
        wam = start(endpoint, "wam", "--lockstep", params={"wait_for_command": True})
        rig = start(
            endpoint,
            "simrig",
            "--lockstep",
            "--participants",
            "wam,cmd",
            "--serves",
            "1",
            "--no-cameras",
            "--ack-timeout",
            "5",
            params={"first_serve_s": 0.02, "scene_hz": 0, "serve_mode": "fixed"},
        )
        try:
            _, rig_err = rig.communicate(timeout=90)
            time.sleep(0.2)
            with watch.lock:
                sent = list(watch.sent)
                states = list(watch.state)
                statuses = list(watch.status)
        finally:
            kill_group(rig)
            kill_group(wam)
            commander.close()
            watch.close()
    assert rig.returncode == 0, rig_err
    state_stamps = [r.message.timestamp.ToNanoseconds() for r in states]
    sent_stamps = [r.message.stamp_ns for r in sent]
    assert state_stamps == [2_000_000 * k for k in range(len(state_stamps))]
    assert sent_stamps == state_stamps and len(sent_stamps) > 300
    assert any(s.state == DriverState.DRIVER_STREAMING for s in statuses)
    expected = replay(commander.sent, states, from_ns=200_000_000)
    moved = 0.0
    for received in sent:
        stamp = received.message.stamp_ns
        if stamp in expected:
            position = np.array(received.message.position)
            np.testing.assert_allclose(position, expected[stamp], rtol=0, atol=1e-12)
            moved = max(moved, position[0] - HOME[0])
    assert moved > 0.05, "the commander's motion was not sent"


@pytest.mark.integration
def test_barrett_backend_fails_at_start_with_the_missing_library_message() -> None:
    """``birdie wam --backend barrett`` without libbarrett exits 1 at start, saying that it
    needs libbarrett's Python bindings and pointing to the rig backend."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint):
        proc = start(endpoint, "wam", "--backend", "barrett")
        try:
            _, err = proc.communicate(timeout=30)
        finally:
            kill_group(proc)
    assert proc.returncode == 1, err
    assert "libbarrett" in err and "rig backend" in err


def _commander(endpoint: str, home_offset: float) -> None:
    """Stream the sway (about home + ``home_offset`` on joint 0) at 500 Hz until killed,
    stamped with the rig's clock as the controller stamps its commands."""
    with open_session(SessionOptions(connect=(endpoint,))) as session:
        publisher = Publisher(
            session, keys.WAM_COMMAND, JointCommand, express=True, priority=zenoh.Priority.REAL_TIME
        )
        clock = SimClock(session)
        rate, t0, seq = Rate(500.0), time.monotonic(), 0
        while True:
            p, v, a = sway(time.monotonic() - t0)
            p[0] += home_offset
            stamp = clock.now_ns()
            publisher.put(
                JointCommand(stamp_ns=stamp, seq=seq, position=p, velocity=v, acceleration=a),
                stamp_ns=stamp,
            )
            seq += 1
            rate.sleep()


if __name__ == "__main__":
    _commander(sys.argv[1], float(sys.argv[2]))
