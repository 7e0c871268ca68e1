"""The rig's referee: a serve judged from the rig's ground truth on the bus.

It reads ``birdie/simrig/truth/...`` — the only production consumer of the rig's truth:
racket and shuttle truth feed the closest approach, the serve's start opens a serve and the
rig's outcome closes it with a :class:`~birdie.control.referee.Verdict`.
"""

from __future__ import annotations

import threading
from collections import deque

import zenoh

from birdie.bus import keys
from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import (
    RacketTruth,
    ServeOutcome,
    ServeStart,
    ShuttleTruth,
)
from birdie.control.approach import ApproachTracker
from birdie.control.referee import Referee, Verdict, vec3_array
from birdie.control.reward import RefereeConfig, reward


class RigReferee(Referee):
    """The rig's side: ground truth from ``birdie/simrig/truth/...``."""

    def __init__(self, session: zenoh.Session, config: RefereeConfig | None = None) -> None:
        self.config = config if config is not None else RefereeConfig()
        self._lock = threading.Lock()
        self._tracker = ApproachTracker()
        self._serve_id = -1
        self._serve_start_ns = 0
        self._verdicts: deque[Verdict] = deque()
        self._subscribers = [
            Subscriber(session, keys.SIMRIG_TRUTH_RACKET, RacketTruth, self._on_racket),
            Subscriber(session, keys.SIMRIG_TRUTH_SHUTTLE, ShuttleTruth, self._on_shuttle),
            Subscriber(session, keys.SIMRIG_TRUTH_SERVE, ServeStart, self._on_serve),
            Subscriber(session, keys.SIMRIG_TRUTH_OUTCOME, ServeOutcome, self._on_outcome),
        ]

    def _on_racket(self, received: Received[RacketTruth]) -> None:
        with self._lock:
            self._tracker.add_racket(
                received.message.stamp_ns, vec3_array(received.message.position)
            )

    def _on_shuttle(self, received: Received[ShuttleTruth]) -> None:
        message = received.message
        with self._lock:
            if message.serve_id == self._serve_id and message.in_flight:
                self._tracker.add_shuttle(message.stamp_ns, vec3_array(message.position))

    def _on_serve(self, received: Received[ServeStart]) -> None:
        with self._lock:
            self._tracker.clear()
            self._serve_id = received.message.serve_id
            self._serve_start_ns = received.message.stamp_ns

    def _on_outcome(self, received: Received[ServeOutcome]) -> None:
        message = received.message
        landing = vec3_array(message.landing_point)
        with self._lock:
            approach = self._tracker.closest if message.serve_id == self._serve_id else None
            self._verdicts.append(
                Verdict(
                    serve_id=message.serve_id,
                    serve_start_ns=self._serve_start_ns,
                    stamp_ns=message.stamp_ns,
                    outcome=message.outcome,
                    reward=reward(approach, message.outcome, landing, self.config),
                    approach=approach,
                    landing_point=landing,
                    racket_speed_at_hit=message.racket_speed_at_hit,
                )
            )

    def stroke(self, start_ns: int, end_ns: int) -> None:
        """See :meth:`Referee.stroke`."""
        with self._lock:
            self._tracker.window(start_ns, end_ns)

    def poll(self) -> Verdict | None:
        """See :meth:`Referee.poll`."""
        with self._lock:
            return self._verdicts.popleft() if self._verdicts else None

    def close(self) -> None:
        """Undeclare the truth subscriptions."""
        for subscriber in self._subscribers:
            subscriber.close()
