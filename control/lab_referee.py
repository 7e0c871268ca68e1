"""The lab's referee: a serve judged without truth, from the tracker and the arm's kinematics.

:class:`LabJudge` pairs the tracker's shuttle observations with the string-bed centre
computed by forward kinematics of the arm's joint states, sees the hit and extrapolates the
return's landing point; :class:`LabReferee` feeds it from ``birdie/tracker/ball`` and the
controller's joint states.
"""

from __future__ import annotations

import threading
from collections import deque

import numpy as np
import zenoh

from birdie.bus import keys
from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import BallObservation, Outcome
from birdie.control.approach import Approach, ApproachTracker
from birdie.control.referee import Referee, Verdict, vec3_array
from birdie.control.reward import RefereeConfig, reward
from birdie.drivers.wam.kinematics import joint_frames, racket_pose
from birdie.estimation.flight import FlightModel


class LabJudge:
    """The lab's judgement of one serve at a time from observations and forward kinematics.

    A serve starts with the first observation after ``silence_s`` without any. The closest
    approach pairs each observation with the FK string-bed centre interpolated to its stamp.
    A hit is seen when the tracked shuttle moves towards the net (+x) after the closest
    approach; the return's landing point is the drag flight (:class:`FlightModel`) from the
    last observed state (velocity by a finite difference of the last two observations),
    with the net's plane checked on the way. :meth:`decide` closes the serve once
    ``silence_s`` passed since its last observation.
    """

    def __init__(
        self, config: RefereeConfig | None = None, flight: FlightModel | None = None
    ) -> None:
        self.config = config if config is not None else RefereeConfig()
        self.flight = flight if flight is not None else FlightModel()
        self._tracker = ApproachTracker()
        self._observations: list[tuple[int, np.ndarray]] = []
        self._serve_id = -1
        self._start_ns = 0

    def observe_arm(self, stamp_ns: int, position: np.ndarray) -> None:
        """Joint positions [rad] (7,) → string-bed centre sample."""
        self._tracker.add_racket(stamp_ns, racket_pose(joint_frames(position)).centre)

    def stroke(self, start_ns: int, end_ns: int) -> None:
        """Closest-approach window of the current serve."""
        self._tracker.window(start_ns, end_ns)

    def observe_shuttle(self, stamp_ns: int, position: np.ndarray) -> Verdict | None:
        """One tracked position [m] (3,); returns the previous serve's verdict if this one
        starts a new serve."""
        verdict = None
        silence_ns = self.config.silence_s * 1e9
        if self._observations and stamp_ns - self._observations[-1][0] > silence_ns:
            verdict = self._judge(self._observations[-1][0])
        if not self._observations:
            self._serve_id += 1
            self._start_ns = int(stamp_ns)
        self._observations.append((int(stamp_ns), np.asarray(position, dtype=float)))
        self._tracker.add_shuttle(stamp_ns, position)
        return verdict

    def decide(self, now_ns: int) -> Verdict | None:
        """The current serve's verdict once ``silence_s`` passed since its last observation."""
        if self._observations and now_ns - self._observations[-1][0] > self.config.silence_s * 1e9:
            return self._judge(now_ns)
        return None

    def _judge(self, stamp_ns: int) -> Verdict:
        approach = self._tracker.closest
        landing, outcome = self._landing(approach)
        verdict = Verdict(
            serve_id=self._serve_id,
            serve_start_ns=self._start_ns,
            stamp_ns=int(stamp_ns),
            outcome=outcome,
            reward=reward(approach, outcome, landing, self.config),
            approach=approach,
            landing_point=landing,
            racket_speed_at_hit=0.0,
        )
        self._observations = []
        self._tracker = ApproachTracker()
        return verdict

    def _landing(self, approach: Approach | None) -> tuple[np.ndarray | None, int]:
        after = [
            o for o in self._observations if approach is not None and o[0] >= approach.stamp_ns
        ]
        if approach is None or len(after) < 3:
            return None, Outcome.OUTCOME_MISSED
        (t0, p0), (t1, p1) = after[-2], after[-1]
        velocity = (p1 - p0) / ((t1 - t0) * 1e-9)
        if velocity[0] <= 0.0 or after[-1][1][0] <= after[0][1][0]:
            return None, Outcome.OUTCOME_MISSED
        state = self.flight.state(p1, velocity)
        over = p1[0] > self.config.net_x
        for _ in range(5000):
            previous = state
            state = self.flight.propagate(state, 0.002, max_step=0.002).state
            if previous[0] < self.config.net_x <= state[0]:
                over = state[2] > self.config.net_height
            if state[2] <= 0.0:
                break
        landing = np.array([state[0], state[1], 0.0])
        if not over or landing[0] <= self.config.net_x:
            return landing, Outcome.OUTCOME_HIT_NOT_RETURNED
        if self.config.in_target(landing[0], landing[1]):
            return landing, Outcome.OUTCOME_IN_TARGET
        return landing, Outcome.OUTCOME_RETURNED


class LabReferee(Referee):
    """The lab's side: tracker observations and the arm's FK (see :class:`LabJudge`)."""

    def __init__(self, session: zenoh.Session, config: RefereeConfig | None = None) -> None:
        self._judge = LabJudge(config)
        self._lock = threading.Lock()
        self._verdicts: deque[Verdict] = deque()
        self._latest_ns = 0
        self._subscriber = Subscriber(session, keys.TRACKER_BALL, BallObservation, self._on_ball)

    def _on_ball(self, received: Received[BallObservation]) -> None:
        message = received.message
        with self._lock:
            verdict = self._judge.observe_shuttle(message.stamp_ns, vec3_array(message.position))
            if verdict is not None:
                self._verdicts.append(verdict)

    def observe_arm(self, stamp_ns: int, position: np.ndarray) -> None:
        """See :meth:`Referee.observe_arm`."""
        with self._lock:
            self._judge.observe_arm(stamp_ns, position)
            self._latest_ns = max(self._latest_ns, int(stamp_ns))

    def stroke(self, start_ns: int, end_ns: int) -> None:
        """See :meth:`Referee.stroke`."""
        with self._lock:
            self._judge.stroke(start_ns, end_ns)

    def poll(self) -> Verdict | None:
        """See :meth:`Referee.poll`; also closes a serve gone silent."""
        with self._lock:
            verdict = self._judge.decide(self._latest_ns)
            if verdict is not None:
                self._verdicts.append(verdict)
            return self._verdicts.popleft() if self._verdicts else None

    def close(self) -> None:
        """Undeclare the observation subscription."""
        self._subscriber.close()
