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
from collections.abc import Callable, Iterable, Mapping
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
    """One participant's side of the barrier: ``ack(tick)`` after consuming up to ``tick``.

    outputs: the publishers of the participant's data for the tick; every acknowledgement
        carries how many messages each had published (``LockstepAck.published``), so that
        a downstream participant can wait for exactly those, whatever order Zenoh delivers
        the acknowledgement and the data in (each subscription has its own thread).
    """

    def __init__(
        self, session: zenoh.Session, name: str, *, outputs: Iterable[Publisher] = ()
    ) -> None:
        self.name = name
        self.outputs = tuple(outputs)
        self._publisher = Publisher(
            session,
            keys.lockstep_ack(name),
            LockstepAck,
            express=True,
            priority=zenoh.Priority.REAL_TIME,
        )
        self.last_acked = -1

    def upstream_check(
        self, clock: SimClock | None = None
    ) -> Callable[[Received[LockstepAck]], str | None]:
        """The ``validate`` of a subscription to an upstream participant's acknowledgements.

        The rig sends tick k + 1 only once this participant has acknowledged k, so an
        upstream acknowledgement past the next tick after the later of this participant's
        last acknowledgement and the last Clock seen (``clock``) is not one the rig's clock
        can have led to. A participant that has neither acknowledged nor seen a Clock (it
        has just joined, or restarted mid-run) cannot bound it and takes it."""

        def check(received: Received[LockstepAck]) -> str | None:
            latest = max(self.last_acked, clock.tick if clock is not None else -1)
            if latest >= 0 and received.message.tick > latest + 1:
                return "`tick` is past the rig's next tick"
            return None

        return check

    def ack(self, tick: int) -> None:
        """Acknowledge every tick up to and including ``tick``."""
        if tick > self.last_acked:
            published = {p.key: p.next_seq for p in self.outputs}
            self._publisher.put(LockstepAck(participant=self.name, tick=tick, published=published))
            self.last_acked = tick

    def close(self) -> None:
        """Undeclare the acknowledgement publisher."""
        self._publisher.close()


class SeqWatermark:
    """Per key, the next sequence number after the highest one consumed (thread-safe).

    The downstream half of ``LockstepAck.published`` / ``Clock.published``: a tick's data
    is all consumed once :meth:`covers` its published counts. Sequence numbers restart at
    0 when a publisher restarts; the watermark keeps the highest, so a restarted upstream
    never holds a tick back (its first ticks are then matched by arrival only). A consumer
    that joins late seeds it (:meth:`seed`) from the first counts it sees.

    consumed: the keys this consumer subscribes; counts for other keys in an
        acknowledgement (an upstream's outputs that go elsewhere) are ignored.
    """

    def __init__(self, consumed: Iterable[str]) -> None:
        self.consumed = frozenset(consumed)
        self._lock = threading.Lock()
        self._next: dict[str, int] = {}

    def relevant(self, published: Mapping[str, int]) -> dict[str, int]:
        """The counts of ``published`` for the consumed keys."""
        return {k: n for k, n in published.items() if k in self.consumed}

    def note(self, key: str, seq: int) -> None:
        """Record that the message ``seq`` on ``key`` was consumed (processed or dropped)."""
        with self._lock:
            if seq + 1 > self._next.get(key, 0):
                self._next[key] = seq + 1

    def seed(self, published: Mapping[str, int]) -> None:
        """Take ``published`` as consumed for the keys never seen: a participant that joins
        (or restarts) mid-run cannot receive what was published before it subscribed."""
        with self._lock:
            for key, n in self.relevant(published).items():
                self._next.setdefault(key, n)

    def covers(self, published: Mapping[str, int]) -> bool:
        """Whether every message counted in ``published`` has been consumed."""
        with self._lock:
            return all(self._next.get(k, 0) >= n for k, n in self.relevant(published).items())

    def missing(self, published: Mapping[str, int]) -> dict[str, int]:
        """Per key, how many of ``published`` are not consumed yet (for reports)."""
        with self._lock:
            gaps = {k: n - self._next.get(k, 0) for k, n in self.relevant(published).items()}
        return {k: gap for k, gap in gaps.items() if gap > 0}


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
        self._subscriber = Subscriber(
            session,
            keys.LOCKSTEP_ACKS,
            LockstepAck,
            self._receive,
            direct=True,
            validate=self._check,
        )

    @property
    def unknown_acks(self) -> int:
        """Acknowledgements refused: from an unknown participant, or of a tick not yet sent."""
        return self._subscriber.total("invalid")

    def _check(self, received: Received[LockstepAck]) -> str | None:
        """An acknowledgement counts only from a declared participant, and only for a tick
        the rig can have sent: it sends tick k + 1 once every participant acknowledged k."""
        ack = received.message
        with self._cond:
            if ack.participant not in self._acked:
                return "`participant` is not one of the barrier's participants"
            if ack.tick > min(self._acked.values()) + 1:
                return "`tick` is past the rig's next tick"
        return None

    def _receive(self, received: Received[LockstepAck]) -> None:
        ack = received.message
        with self._cond:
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
