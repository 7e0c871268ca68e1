"""The WAM driver's command intake: which ``birdie.JointCommand`` a cycle takes.

Commands arrive on ``birdie/wam/command`` into a bounded queue (:class:`~birdie.bus.pubsub.
Subscriber`). Each cycle :class:`CommandIntake` takes the newest and counts the older ones
it skips as superseded; in lockstep with ``wait_for_command`` it first waits, up to a
timeout, for one stamped for the tick (counted late when none comes).
:func:`command_target` is the safety filter's view of a command.
"""

from __future__ import annotations

import time

import numpy as np

from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import JointCommand
from birdie.drivers.wam.safety import JointTarget


def command_target(message: JointCommand) -> JointTarget:
    """The filter's view of a JointCommand (acceleration None when the command has none)."""
    acceleration = np.asarray(message.acceleration, dtype=float) if message.acceleration else None
    return JointTarget(
        np.asarray(message.position, dtype=float),
        np.asarray(message.velocity, dtype=float),
        int(message.stamp_ns),
        int(message.seq),
        acceleration,
    )


class CommandIntake:
    """Takes each cycle's command from the command queue.

    subscriber: the ``birdie/wam/command`` subscriber (queued, no callback).
    counts: the node's counters; ``commands_received``, ``commands_superseded`` and
        ``commands_late`` are incremented in place.
    wait_s: in lockstep with ``wait_for_command``, the longest wait for a command stamped
        for the tick [s]; None: never wait.
    """

    def __init__(
        self, subscriber: Subscriber[JointCommand], counts: dict[str, int], wait_s: float | None
    ) -> None:
        self.subscriber = subscriber
        self.counts = counts
        self.wait_s = wait_s

    def newest(self, now_ns: int) -> Received[JointCommand] | None:
        """The newest queued command (older ones in the queue are counted as superseded);
        when waiting, first wait for one stamped ``now_ns`` [ns] or later."""
        subscriber = self.subscriber
        newest: Received[JointCommand] | None = None
        while (received := subscriber.poll()) is not None:
            newest = self._take(newest, received)
        if self.wait_s is not None:
            deadline = time.monotonic() + self.wait_s
            while newest is None or newest.message.stamp_ns < now_ns:
                received = subscriber.recv(max(0.0, deadline - time.monotonic()))
                if received is None:
                    self.counts["commands_late"] += 1
                    break
                newest = self._take(newest, received)
        return newest

    def _take(
        self, newest: Received[JointCommand] | None, received: Received[JointCommand]
    ) -> Received[JointCommand]:
        self.counts["commands_received"] += 1
        if newest is not None:
            self.counts["commands_superseded"] += 1
        return received
