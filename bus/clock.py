"""Clocks: the wall clock, the rig's sim clock, and the lockstep barrier of DESIGN.md.

In lockstep mode the rig publishes a :class:`~birdie.bus.schemas.birdie_pb2.Clock` per
tick and advances only when every declared participant has acknowledged that it consumed
everything stamped up to that tick (a stage with nothing to say still acknowledges). A
participant that misses its acknowledgement within the timeout is reported as a fault by
the barrier, never skipped.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import zenoh

from birdie.bus import keys
from birdie.bus.errors import BusError
from birdie.bus.pubsub import Publisher, Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import Clock, LockstepAck


class WallClock:
    """System wall clock; stamps in ns since the epoch (comparable across processes)."""

    def now_ns(self) -> int:
        """Current time [ns]."""
        return time.time_ns()


class SimClock:
    """Follows the rig's clock on ``birdie/simrig/clock``; ``now_ns`` is the latest tick's stamp.

    on_tick: optional callback with each Clock message, on Zenoh's thread.
    direct: handle Clock messages on Zenoh's network thread (see :class:`Subscriber`), so
        they keep their order relative to other direct subscriptions from the same source.
    """

    def __init__(
        self,
        session: zenoh.Session,
        on_tick: Callable[[Clock], None] | None = None,
        *,
        direct: bool = False,
    ) -> None:
        self._cond = threading.Condition()
        self._latest: Clock | None = None
        self._on_tick = on_tick
        self._subscriber = Subscriber(
            session, keys.SIMRIG_CLOCK, Clock, self._receive, direct=direct
        )

    def _receive(self, received: Received[Clock]) -> None:
        with self._cond:
            if self._latest is None or received.message.tick > self._latest.tick:
                self._latest = received.message
            self._cond.notify_all()
        if self._on_tick is not None:
            self._on_tick(received.message)

    @property
    def tick(self) -> int:
        """The latest tick seen (-1 before the first)."""
        with self._cond:
            return -1 if self._latest is None else self._latest.tick

    def now_ns(self) -> int:
        """Sim time of the latest tick [ns] (0 before the first)."""
        with self._cond:
            return 0 if self._latest is None else self._latest.stamp_ns

    def wait_for_tick(self, after: int, timeout: float) -> Clock | None:
        """Block until a tick newer than ``after`` arrives; None on timeout [s]."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._latest is None or self._latest.tick <= after:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)
            return self._latest

    def close(self) -> None:
        """Stop following the clock."""
        self._subscriber.close()


class LockstepParticipant:
    """One participant's side of the barrier: ``ack(tick)`` after consuming up to ``tick``."""

    def __init__(self, session: zenoh.Session, name: str) -> None:
        self.name = name
        self._publisher = Publisher(
            session,
            keys.lockstep_ack(name),
            LockstepAck,
            express=True,
            priority=zenoh.Priority.REAL_TIME,
        )
        self.last_acked = -1

    def ack(self, tick: int) -> None:
        """Acknowledge every tick up to and including ``tick``."""
        if tick > self.last_acked:
            self._publisher.put(LockstepAck(participant=self.name, tick=tick))
            self.last_acked = tick

    def close(self) -> None:
        """Undeclare the acknowledgement publisher."""
        self._publisher.close()


@dataclass(frozen=True)
class BarrierResult:
    """Outcome of waiting for one tick: who had not acknowledged it in time."""

    tick: int
    missing: tuple[str, ...]
    waited_s: float

    @property
    def ok(self) -> bool:
        """True when every participant acknowledged."""
        return not self.missing


class LockstepBarrier:
    """The rig's side: waits until every declared participant has acknowledged a tick."""

    def __init__(self, session: zenoh.Session, participants: Iterable[str]) -> None:
        self.participants = tuple(sorted(set(participants)))
        for name in self.participants:
            keys.lockstep_ack(name)  # validates the name
        self._acked = {name: -1 for name in self.participants}
        self._cond = threading.Condition()
        self.unknown_acks = 0
        self._subscriber = Subscriber(session, keys.LOCKSTEP_ACKS, LockstepAck, self._receive)

    def _receive(self, received: Received[LockstepAck]) -> None:
        ack = received.message
        with self._cond:
            if ack.participant not in self._acked:
                self.unknown_acks += 1
                return
            if ack.tick > self._acked[ack.participant]:
                self._acked[ack.participant] = ack.tick
                self._cond.notify_all()

    def acked(self) -> dict[str, int]:
        """The latest tick each participant acknowledged."""
        with self._cond:
            return dict(self._acked)

    def wait(self, tick: int, timeout: float) -> BarrierResult:
        """Wait until all participants acknowledged ``tick`` or ``timeout`` [s] passes."""
        if timeout <= 0:
            raise BusError(f"barrier `timeout` must be > 0 s, got {timeout}")
        start = time.monotonic()
        deadline = start + timeout
        with self._cond:
            while True:
                missing = tuple(n for n, t in self._acked.items() if t < tick)
                remaining = deadline - time.monotonic()
                if not missing or remaining <= 0:
                    return BarrierResult(tick, missing, time.monotonic() - start)
                self._cond.wait(remaining)

    def close(self) -> None:
        """Stop listening for acknowledgements."""
        self._subscriber.close()
