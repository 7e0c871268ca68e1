"""The rig's side of lockstep: wait for every participant's acknowledgement of a tick.

Ordering (DESIGN.md, "Time and modes"), for tick k of the rig's clock:

1. the rig has stepped the physics to the end of tick k with the command it held;
2. it publishes everything stamped <= tick k (joint state, camera frames, truth, scene),
   then ``Clock(k)``;
3. every participant consumes what was published for tick k and acknowledges k
   (``birdie/lockstep/ack/<name>``). The WAM driver's rig backend (the command
   participant, ``wam`` by default) waits for the joint state stamped ``Clock(k).stamp_ns``,
   publishes its command for tick k *stamped with that same stamp*, then acknowledges k;
4. :meth:`LockstepGate.wait` returns once all have acknowledged k; when the command
   participant is one of them, the rig also waits until the command stamped for tick k has
   arrived (a missing one is a fault like a missed acknowledgement), then steps tick k+1
   with it. Without a command participant the newest command received is held.

Why the stamp: zenoh-python runs each subscriber's callback on its own thread, so a
message on one key may be delivered after a later message on another key of the same
sender. Participants therefore match data to a tick by its stamp, never by arrival order
across keys; the command's stamp makes the rig's side exact.

So the same seed and the same command stream give the same ticks, whatever the load.

Tick 0 (the initial state) waits up to ``start_timeout_s`` for the participants to join;
every later tick waits ``ack_timeout_s``. While a tick waits, the static messages, the tick's
joint state and its Clock are re-sent every ``rejoin_s``: a participant whose subscription
was not yet known to the router when they were first sent (at the start, or after the
launcher restarted it mid-run) would otherwise never see them and never acknowledge.
Participants take a repeated Clock as what it is (the same tick again). A participant that
has not acknowledged by the timeout is a fault: reported (counted, in the status, on
stderr), and by default the run ends with exit status 3. A tick is never skipped.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import zenoh

from birdie.bus.clock import BarrierResult, LockstepBarrier

EXIT_MISSED_ACK = 3


@dataclass(frozen=True)
class MissedAck:
    """A participant that did not acknowledge ``tick`` within ``waited_s`` [s]."""

    tick: int
    missing: tuple[str, ...]
    waited_s: float

    def describe(self) -> str:
        """One line for the status and stderr."""
        return (
            f"lockstep: {', '.join(self.missing)} did not acknowledge tick {self.tick} "
            f"within {self.waited_s:.2f} s"
        )


class LockstepGate:
    """Waits on the barrier of ``participants`` and records the faults.

    session: the node's Zenoh session; ack_timeout_s: per-tick wait [s]; start_timeout_s:
    wait for tick 0 [s]; rejoin_s: re-send period while a tick waits [s];
    name: the node name written in stderr reports.
    """

    def __init__(
        self,
        session: zenoh.Session,
        participants: Iterable[str],
        *,
        ack_timeout_s: float,
        start_timeout_s: float,
        rejoin_s: float = 0.2,
        name: str = "simrig",
    ) -> None:
        self.barrier = LockstepBarrier(session, participants)
        self.ack_timeout_s = ack_timeout_s
        self.start_timeout_s = start_timeout_s
        self.rejoin_s = rejoin_s
        self.name = name
        self.missed: list[MissedAck] = []
        self.wait_s_total = 0.0
        self.waits = 0
        self.resends = 0

    @property
    def participants(self) -> tuple[str, ...]:
        """The participants' names, sorted."""
        return self.barrier.participants

    def wait(
        self, tick: int, resend: Callable[[], None], stopping: Callable[[], bool]
    ) -> BarrierResult:
        """Wait for every acknowledgement of ``tick``; ``resend`` re-publishes the tick's
        messages every ``rejoin_s`` while it waits. Returns the barrier's result; a result with
        ``missing`` was recorded as a fault (and written to stderr). Returns early (with
        ``missing``, not recorded) when ``stopping()`` turns true."""
        timeout = self.start_timeout_s if tick == 0 else self.ack_timeout_s
        start = time.monotonic()
        while True:
            elapsed = time.monotonic() - start
            remaining = timeout - elapsed
            slice_s = min(remaining, self.rejoin_s)
            result = self.barrier.wait(tick, max(slice_s, 1e-3))
            waited = time.monotonic() - start
            if result.ok:
                self.waits += 1
                self.wait_s_total += waited
                return BarrierResult(tick, (), waited)
            if stopping():
                return BarrierResult(tick, result.missing, waited)
            if waited >= timeout:
                missed = MissedAck(tick, result.missing, waited)
                self.missed.append(missed)
                sys.stderr.write(f"{self.name}: fault: {missed.describe()}\n")
                sys.stderr.flush()
                return BarrierResult(tick, result.missing, waited)
            self.resends += 1
            resend()

    def close(self) -> None:
        """Stop listening for acknowledgements."""
        self.barrier.close()
