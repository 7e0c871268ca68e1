"""The rig backend against a scripted rig in the test: the lockstep protocol, the real-time
silence check, and a clear error when there is no rig."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

from birdie.bus import keys
from birdie.bus.joint_states import to_joint_states
from birdie.bus.pubsub import Publisher, Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import Clock, JointCommand, LockstepAck
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.drivers.wam.backend import ArmSetpoint
from birdie.drivers.wam.errors import BackendError
from birdie.drivers.wam.rig_backend import RigBackend
from birdie.drivers.wam.states import DEFAULT_HOME
from tests.conftest import free_tcp_port

HOME = np.array(DEFAULT_HOME)


class ScriptedRig:
    """Publishes joint states and Clock ticks on demand; records commands and acks."""

    def __init__(self, session) -> None:
        self.state = Publisher(session, keys.SIMRIG_WAM_STATE, JointStates)
        self.clock = Publisher(session, keys.SIMRIG_CLOCK, Clock)
        self.commands: list[Received[JointCommand]] = []
        self.acks: list[int] = []
        self.arrived = threading.Condition()
        self._subs = [
            Subscriber(session, keys.SIMRIG_WAM_COMMAND, JointCommand, self._keep(self.commands)),
            Subscriber(session, keys.LOCKSTEP_ACKS, LockstepAck, self._ack),
        ]

    def _keep(self, into: list):
        def keep(received: Received) -> None:
            with self.arrived:
                into.append(received)
                self.arrived.notify_all()

        return keep

    def _ack(self, received: Received[LockstepAck]) -> None:
        with self.arrived:
            self.acks.append(int(received.message.tick))
            self.arrived.notify_all()

    def publish_state(self, stamp_ns: int, offset: float) -> None:
        q = HOME + offset
        self.state.put(to_joint_states(stamp_ns, q, np.zeros(7)), stamp_ns=stamp_ns)

    def tick(self, tick: int) -> None:
        stamp = tick * 2_000_000
        self.clock.put(Clock(tick=tick, stamp_ns=stamp, period_ns=2_000_000, lockstep=True))

    def wait(self, predicate, timeout: float = 5.0) -> bool:
        with self.arrived:
            return self.arrived.wait_for(predicate, timeout)

    def close(self) -> None:
        for sub in self._subs:
            sub.close()
        self.state.close()
        self.clock.close()


def _wait_until_matched(publisher: Publisher, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not publisher.has_subscribers and time.monotonic() < deadline:
        time.sleep(0.01)


def test_lockstep_reads_the_ticks_state_by_stamp_then_commands_and_acknowledges() -> None:
    """For Clock(k) the backend returns the joint state stamped for tick k even when a later
    state arrived first, publishes its command stamped with the tick's stamp, and only then
    acknowledges k as its participant."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        rig = ScriptedRig(session)
        backend = RigBackend(session, lockstep=True, participant="wam", open_timeout_s=5.0)
        opener = threading.Thread(target=backend.open)
        opener.start()
        try:
            _wait_until_matched(rig.state)
            while opener.is_alive():
                rig.publish_state(0, 0.0)
                opener.join(timeout=0.05)
            _wait_until_matched(rig.clock)
            rig.publish_state(4_000_000, 0.2)  # tick 2's state, before tick 1's
            rig.publish_state(2_000_000, 0.1)
            rig.tick(1)
            clock = backend.next_tick(5.0)
            reading = backend.read()
            assert clock.tick == 1 and reading.stamp_ns == 2_000_000
            np.testing.assert_allclose(reading.q, HOME + 0.1)
            assert rig.acks == [] or max(rig.acks) < 1
            backend.send(ArmSetpoint(HOME, np.zeros(7), np.zeros(7)))
            assert rig.wait(lambda: rig.acks and max(rig.acks) == 1)
            assert rig.wait(lambda: rig.commands)
            command = rig.commands[-1]
            assert command.message.stamp_ns == 2_000_000 and command.stamp_ns == 2_000_000
            np.testing.assert_allclose(command.message.position, HOME)
        finally:
            opener.join(timeout=5.0)
            backend.close()
            rig.close()


def test_real_time_read_fails_when_the_rig_goes_silent() -> None:
    """In real time read() returns the newest state, and raises BackendError once the rig has
    been silent for longer than state_timeout_s."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        rig = ScriptedRig(session)
        backend = RigBackend(session, open_timeout_s=5.0, state_timeout_s=0.1)
        opener = threading.Thread(target=backend.open)
        opener.start()
        try:
            _wait_until_matched(rig.state)
            while opener.is_alive():
                rig.publish_state(time.time_ns(), 0.05)
                opener.join(timeout=0.02)
            np.testing.assert_allclose(backend.read().q, HOME + 0.05)
            time.sleep(0.2)
            with pytest.raises(BackendError, match="no joint state from the rig"):
                backend.read()
        finally:
            opener.join(timeout=5.0)
            backend.close()
            rig.close()


def test_open_without_a_rig_says_what_is_missing() -> None:
    """With no rig on the router, open() fails after open_timeout_s naming the key and the
    command to start."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        backend = RigBackend(session, open_timeout_s=0.3)
        with pytest.raises(BackendError, match="birdie simrig"):
            backend.open()
        with pytest.raises(BackendError, match="not open"):
            backend.read()
