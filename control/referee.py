"""The referee seam: the reward of a serve, from the rig's truth or from the lab's sensors.

R = −Σ_{x,y,z} |x_ball − x_racket| at the closest approach (Euclidean) of the shuttle to the
string-bed centre during the stroke, plus ``target_bonus`` when the shuttle lands in the
target area (DESIGN.md, "the referee"). Both sides compute it with :class:`ApproachTracker`
and :func:`reward`, and so does the in-process rollout.

- :class:`RigReferee` reads ``birdie/simrig/truth/...`` (the only production consumer of
  the rig's ground truth): shuttle and racket truth, the serve's start and its outcome.
- :class:`LabReferee` has no truth: the tracker's observations (``birdie/tracker/ball``),
  the string-bed centre by forward kinematics of the arm's joint states, and the landing
  point extrapolated from the tracked return (:class:`LabJudge` holds that logic).

A referee yields one :class:`Verdict` per serve; :meth:`Referee.stroke` tells it the
stroke's time window so the closest approach is looked for there.
"""

from __future__ import annotations

import bisect
import math
import threading
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass

import numpy as np
import zenoh

from birdie.bus import frames, keys
from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import (
    BallObservation,
    Outcome,
    RacketTruth,
    ServeOutcome,
    ServeStart,
    ShuttleTruth,
)
from birdie.control.errors import ControlError
from birdie.drivers.wam.kinematics import joint_frames, racket_pose
from birdie.estimation.flight import FlightModel


class RefereeConfigError(ControlError):
    """The referee was configured with invalid values."""


@dataclass(frozen=True, kw_only=True)
class RefereeConfig:
    """Reward and court geometry.

    target_bonus: b ≥ 0 added to R when the shuttle lands in the target area.
    target_centre, target_size: (x, y) centre and (length, width) of the target [m].
    net_x, net_height: the net's plane and the height of its tape [m] (the lab judge's
        crossing test). court_far_x: far baseline [m].
    silence_s: the lab judge decides a serve this long after its last observation [s].
    """

    target_bonus: float = 1.0
    target_centre: tuple[float, float] = (6.5, 0.0)
    target_size: tuple[float, float] = (2.0, 2.0)
    net_x: float = frames.NET_X
    net_height: float = frames.NET_HEIGHT_POSTS
    court_far_x: float = frames.NET_X + frames.COURT_HALF_LENGTH
    silence_s: float = 0.3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.target_bonus) and self.target_bonus >= 0.0):
            raise RefereeConfigError(
                f"`target_bonus` must be finite and ≥ 0, got {self.target_bonus!r}"
            )
        if any(not (math.isfinite(v) and v > 0.0) for v in self.target_size):
            raise RefereeConfigError(
                f"`target_size` must be two lengths > 0 [m], got {self.target_size!r}"
            )
        if not (math.isfinite(self.silence_s) and self.silence_s > 0.0):
            raise RefereeConfigError(f"`silence_s` must be > 0 [s], got {self.silence_s!r}")

    def in_target(self, x: float, y: float) -> bool:
        """Whether a landing point (x, y) [m] lies in the target rectangle."""
        (cx, cy), (lx, ly) = self.target_centre, self.target_size
        return abs(x - cx) <= lx / 2 and abs(y - cy) <= ly / 2


@dataclass(frozen=True)
class Approach:
    """Closest approach: time [ns], shuttle and string-bed centre positions [m] (3,) then."""

    stamp_ns: int
    shuttle: np.ndarray
    racket: np.ndarray

    @property
    def distance(self) -> float:
        """Euclidean distance [m]."""
        return float(np.linalg.norm(self.shuttle - self.racket))

    @property
    def l1(self) -> float:
        """Σ_{x,y,z} |x_ball − x_racket| [m]."""
        return float(np.abs(self.shuttle - self.racket).sum())


def reward(approach: Approach | None, in_target: bool, config: RefereeConfig) -> float:
    """R = −Σ|x_ball − x_racket| at the closest approach + b if in the target.

    A serve with no sample near the stroke (approach None) gets −inf: it is never a good one.
    """
    if approach is None:
        return -math.inf
    return -approach.l1 + (config.target_bonus if in_target else 0.0)


class ApproachTracker:
    """Closest approach of shuttle positions to the string-bed centre at matching times.

    Racket samples are interpolated linearly to each shuttle sample's time. A shuttle sample
    newer than the newest racket sample waits for it (the two arrive on separate keys);
    samples older than the racket samples' span, or outside the window set by
    :meth:`window`, are not used.
    """

    def __init__(self, capacity: int = 4096) -> None:
        self.closest: Approach | None = None
        self._capacity = capacity
        self._stamps: list[int] = []
        self._centres: list[np.ndarray] = []
        self._window: tuple[int, int] | None = None
        self._pending: list[tuple[int, np.ndarray]] = []

    def window(self, start_ns: int, end_ns: int) -> None:
        """Only look at shuttle samples stamped in [start_ns, end_ns]."""
        self._window = (int(start_ns), int(end_ns))

    def add_racket(self, stamp_ns: int, centre: np.ndarray) -> None:
        """A string-bed centre sample [m] (3,); samples older than the last one are dropped."""
        if self._stamps and stamp_ns <= self._stamps[-1]:
            return
        self._stamps.append(int(stamp_ns))
        self._centres.append(np.asarray(centre, dtype=float))
        if len(self._stamps) > 2 * self._capacity:
            del self._stamps[: self._capacity], self._centres[: self._capacity]
        if self._pending:
            waiting, self._pending = self._pending, []
            for stamp, position in waiting:
                self.add_shuttle(stamp, position)

    def add_shuttle(self, stamp_ns: int, position: np.ndarray) -> None:
        """A shuttle position sample [m] (3,); updates :attr:`closest`."""
        if self._window is not None and not self._window[0] <= stamp_ns <= self._window[1]:
            return
        shuttle = np.asarray(position, dtype=float)
        if not self._stamps or stamp_ns > self._stamps[-1]:
            if len(self._pending) < self._capacity:
                self._pending.append((int(stamp_ns), shuttle.copy()))
            return
        racket = self._racket_at(int(stamp_ns))
        if racket is None:
            return
        candidate = Approach(int(stamp_ns), shuttle.copy(), racket)
        if self.closest is None or candidate.distance < self.closest.distance:
            self.closest = candidate

    def _racket_at(self, stamp_ns: int) -> np.ndarray | None:
        stamps = self._stamps
        if not stamps or stamp_ns < stamps[0] or stamp_ns > stamps[-1]:
            return None
        k = bisect.bisect_left(stamps, stamp_ns)
        if stamps[k] == stamp_ns:
            return self._centres[k].copy()
        t0, t1 = stamps[k - 1], stamps[k]
        f = (stamp_ns - t0) / (t1 - t0)
        return self._centres[k - 1] + f * (self._centres[k] - self._centres[k - 1])

    def clear(self) -> None:
        """Forget samples, window and the closest approach (a new serve)."""
        self.closest = None
        self._stamps.clear()
        self._centres.clear()
        self._pending.clear()
        self._window = None


@dataclass(frozen=True)
class Verdict:
    """A serve judged: its reward and what became of it.

    serve_start_ns: when the serve began [ns]; stamp_ns: when it was decided [ns];
    outcome: ``birdie.Outcome`` value; reward: R; approach: the closest approach (None if
    no sample); landing_point [m] (3,) or None; racket_speed_at_hit [m/s] (0 if no hit).
    """

    serve_id: int
    serve_start_ns: int
    stamp_ns: int
    outcome: int
    reward: float
    approach: Approach | None
    landing_point: np.ndarray | None
    racket_speed_at_hit: float

    @property
    def returned(self) -> bool:
        """Crossed the net and landed in (or beyond) the far half."""
        return self.outcome in (Outcome.OUTCOME_RETURNED, Outcome.OUTCOME_IN_TARGET)


class Referee(ABC):
    """Judges serves; the controller tells it each stroke's window and polls verdicts."""

    @abstractmethod
    def stroke(self, start_ns: int, end_ns: int) -> None:
        """The current serve's stroke runs over [start_ns, end_ns] (the closest-approach window)."""

    @abstractmethod
    def poll(self) -> Verdict | None:
        """The next decided serve's verdict, or None."""

    def observe_arm(self, stamp_ns: int, position: np.ndarray) -> None:  # noqa: B027
        """The arm's measured joint positions [rad] (7,) at ``stamp_ns`` (used in the lab)."""

    @abstractmethod
    def close(self) -> None:
        """Undeclare subscriptions."""


def _vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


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
            self._tracker.add_racket(received.message.stamp_ns, _vec(received.message.position))

    def _on_shuttle(self, received: Received[ShuttleTruth]) -> None:
        message = received.message
        with self._lock:
            if message.serve_id == self._serve_id and message.in_flight:
                self._tracker.add_shuttle(message.stamp_ns, _vec(message.position))

    def _on_serve(self, received: Received[ServeStart]) -> None:
        with self._lock:
            self._tracker.clear()
            self._serve_id = received.message.serve_id
            self._serve_start_ns = received.message.stamp_ns

    def _on_outcome(self, received: Received[ServeOutcome]) -> None:
        message = received.message
        landing = _vec(message.landing_point)
        with self._lock:
            approach = self._tracker.closest if message.serve_id == self._serve_id else None
            in_target = message.outcome == Outcome.OUTCOME_IN_TARGET
            self._verdicts.append(
                Verdict(
                    serve_id=message.serve_id,
                    serve_start_ns=self._serve_start_ns,
                    stamp_ns=message.stamp_ns,
                    outcome=message.outcome,
                    reward=reward(approach, in_target, self.config),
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
        in_target = outcome == Outcome.OUTCOME_IN_TARGET
        verdict = Verdict(
            serve_id=self._serve_id,
            serve_start_ns=self._start_ns,
            stamp_ns=int(stamp_ns),
            outcome=outcome,
            reward=reward(approach, in_target, self.config),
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
            verdict = self._judge.observe_shuttle(message.stamp_ns, _vec(message.position))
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
