"""The sim rig's WAM behind the ArmBackend seam, over the rig's own bus keys.

Reads ``birdie/simrig/wam/state`` (foxglove.JointStates, one per rig tick) and commands
``birdie/simrig/wam/command`` (birdie.JointCommand). Two modes, as the rig runs:

- **Real time**: :meth:`RigBackend.read` returns the newest joint state received, and
  raises :class:`~birdie.drivers.wam.errors.BackendError` when none arrived for
  ``state_timeout_s`` (the rig stopped); :meth:`RigBackend.send` publishes the setpoint
  stamped with the wall clock, dropping it under congestion (the newest one matters).
- **Lockstep**: the backend is the rig's command participant (``wam`` by default) and
  follows the protocol of :mod:`birdie.simrig.lockstep` for each tick k:
  :meth:`RigBackend.next_tick` waits for ``Clock(k)``; :meth:`RigBackend.read` waits for
  the joint state stamped ``Clock(k).stamp_ns`` (matched by stamp, never by arrival order,
  since each key is delivered on its own thread); :meth:`RigBackend.send` publishes the
  command *stamped with that same stamp*, then acknowledges k. Every put is reliable and
  blocking. The rig steps tick k+1 with that command once every participant has
  acknowledged k.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict

import zenoh
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

from birdie.bus import keys
from birdie.bus.clock import LockstepParticipant, SimClock
from birdie.bus.errors import BusError
from birdie.bus.joint_states import from_joint_states
from birdie.bus.pubsub import Publisher, Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import Clock, JointCommand
from birdie.drivers.wam.backend import ArmBackend, ArmReading, ArmSetpoint
from birdie.drivers.wam.errors import BackendError

#: Joint states kept by stamp in lockstep, for a tick's state that arrived early.
_KEPT_STATES = 64


class RigBackend(ArmBackend):
    """The rig's simulated WAM on the bus (see the module docstring).

    session: an open Zenoh session (the driver node's).
    lockstep: follow the rig's Clock and acknowledge each tick as ``participant``.
    participant: lockstep participant name (the rig's ``command_participant``).
    open_timeout_s: how long :meth:`open` waits for the rig's first joint state [s], > 0.
    state_timeout_s: real time: the longest silence of the rig before :meth:`read` fails;
        lockstep: the longest wait for a tick's joint state [s], > 0.
    """

    def __init__(
        self,
        session: zenoh.Session,
        *,
        lockstep: bool = False,
        participant: str = "wam",
        open_timeout_s: float = 30.0,
        state_timeout_s: float = 0.25,
    ) -> None:
        for name, value in (
            ("open_timeout_s", open_timeout_s),
            ("state_timeout_s", state_timeout_s),
        ):
            if not value > 0:
                raise BackendError(f"`{name}` must be > 0 [s], got {value}")
        keys.lockstep_ack(participant)
        self.session = session
        self.lockstep = lockstep
        self.participant_name = participant
        self.open_timeout_s = open_timeout_s
        self.state_timeout_s = state_timeout_s
        self._cond = threading.Condition()
        self._latest: ArmReading | None = None
        self._latest_arrival = 0.0
        self._by_stamp: OrderedDict[int, ArmReading] = OrderedDict()
        self._tick: Clock | None = None
        self._seq = 0
        self._state_sub: Subscriber[JointStates] | None = None
        self._command_pub: Publisher[JointCommand] | None = None
        self._clock: SimClock | None = None
        self._participant: LockstepParticipant | None = None
        self.counts = dict.fromkeys(
            ("states", "bad_states", "commands_sent", "ticks", "ticks_skipped"), 0
        )

    # --- seam ---
    def open(self) -> None:
        """Subscribe and declare; wait up to ``open_timeout_s`` for the rig's first state."""
        session = self.session
        self._state_sub = Subscriber(
            session, keys.SIMRIG_WAM_STATE, JointStates, self._on_state, direct=True
        )
        self._command_pub = Publisher(
            session,
            keys.SIMRIG_WAM_COMMAND,
            JointCommand,
            express=True,
            priority=zenoh.Priority.REAL_TIME,
            drop=not self.lockstep,
        )
        if self.lockstep:
            self._clock = SimClock(session, direct=True)
            self._participant = LockstepParticipant(session, self.participant_name)
        with self._cond:
            if not self._cond.wait_for(lambda: self._latest is not None, self.open_timeout_s):
                self.close()
                raise BackendError(
                    f"no joint state from the rig on {keys.SIMRIG_WAM_STATE} within "
                    f"{self.open_timeout_s} s (open_timeout_s): is `birdie simrig` running "
                    "on the same router?"
                )

    def close(self) -> None:
        """Undeclare everything; safe to call more than once."""
        for item in (self._participant, self._clock, self._command_pub, self._state_sub):
            if item is not None:
                item.close()
        self._participant = self._clock = self._command_pub = self._state_sub = None

    def read(self) -> ArmReading:
        """Real time: the newest joint state. Lockstep: the current tick's joint state."""
        if self._state_sub is None:
            raise BackendError("RigBackend is not open; call open() first")
        if self.lockstep:
            return self._tick_state()
        with self._cond:
            latest, arrival = self._latest, self._latest_arrival
        silence = time.monotonic() - arrival
        if latest is None or silence > self.state_timeout_s:
            raise BackendError(
                f"no joint state from the rig for {silence * 1e3:.0f} ms "
                f"(state_timeout_s {self.state_timeout_s} s): the rig stopped or the bus is down"
            )
        return latest

    def send(self, setpoint: ArmSetpoint) -> ArmSetpoint:
        """Publish the setpoint (stamped with the tick in lockstep, then acknowledge it)."""
        if self._command_pub is None:
            raise BackendError("RigBackend is not open; call open() first")
        if self.lockstep:
            if self._tick is None:
                raise BackendError("lockstep send() before next_tick(): no tick to command")
            stamp = self._tick.stamp_ns
        else:
            stamp = time.time_ns()
        self._command_pub.put(
            JointCommand(
                stamp_ns=stamp,
                seq=self._seq,
                position=setpoint.position.tolist(),
                velocity=setpoint.velocity.tolist(),
                acceleration=setpoint.acceleration.tolist(),
            ),
            stamp_ns=stamp,
        )
        self._seq += 1
        self.counts["commands_sent"] += 1
        if self.lockstep:
            self._participant.ack(self._tick.tick)
        return setpoint

    # --- lockstep ---
    def next_tick(self, timeout: float) -> Clock | None:
        """Lockstep: wait up to ``timeout`` [s] for the tick after the last one; None on timeout.

        The rig publishes Clock(k+1) only after this participant acknowledged k, so ticks
        come one at a time; a jump (an acknowledgement of a later tick covers the earlier
        ones) is counted in ``ticks_skipped``.
        """
        if self._clock is None:
            raise BackendError("next_tick() needs an open RigBackend in lockstep mode")
        after = -1 if self._tick is None else self._tick.tick
        clock = self._clock.wait_for_tick(after, timeout)
        if clock is None:
            return None
        self.counts["ticks"] += 1
        self.counts["ticks_skipped"] += max(0, clock.tick - after - 1)
        self._tick = clock
        return clock

    def _tick_state(self) -> ArmReading:
        if self._tick is None:
            raise BackendError("lockstep read() before next_tick(): no tick to read")
        stamp = self._tick.stamp_ns
        with self._cond:
            if not self._cond.wait_for(lambda: stamp in self._by_stamp, self.state_timeout_s):
                raise BackendError(
                    f"the rig's joint state for tick {self._tick.tick} (stamp {stamp} ns) did "
                    f"not arrive within {self.state_timeout_s} s (state_timeout_s)"
                )
            return self._by_stamp[stamp]

    def _on_state(self, received: Received[JointStates]) -> None:
        try:
            arrays = from_joint_states(received.message, self.n_joints)
        except BusError:
            self.counts["bad_states"] += 1
            return
        reading = ArmReading(arrays.position, arrays.velocity, arrays.effort, arrays.stamp_ns)
        with self._cond:
            self.counts["states"] += 1
            if self._latest is None or reading.stamp_ns >= self._latest.stamp_ns:
                self._latest = reading
                self._latest_arrival = time.monotonic()
            if self.lockstep:
                self._by_stamp[reading.stamp_ns] = reading
                while len(self._by_stamp) > _KEPT_STATES:
                    self._by_stamp.popitem(last=False)
            self._cond.notify_all()
