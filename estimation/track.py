"""Shuttle track life cycle: tentative → confirmed → lost → dropped, with Mahalanobis gating.

One served shuttle at a time is tracked. Observations that the track's χ² gate (3 dof)
rejects never touch its estimate. New tracks grow from candidates: two observations close
enough in time whose difference is a plausible serve (speed in range, flying towards the
robot, vx < 0) start a tentative EKF, which must then absorb `confirm_updates` further
observations inside its gate before it becomes a track — a burst of unrelated blobs does
not line up into a flight, so it creates no track.

A track is dropped when
- it was hit: observations keep arriving close to it but outside its gate, at
  `hit_rejections` distinct stamps in a row, or its vx turns non-negative;
- it was lost: no accepted observation for `drop_after_s` (it is LOST after `lost_after_s`);
- a new serve's candidate confirms while it is lost.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from birdie.bus.schemas import birdie_pb2
from birdie.estimation.ekf import EkfConfig, ShuttleEkf
from birdie.estimation.errors import ConfigError
from birdie.estimation.flight import DRAG, FlightModel
from birdie.estimation.observation import Observation


@dataclass(frozen=True, kw_only=True)
class TrackConfig:
    """Gating and life-cycle rules of the tracker.

    gate_probability: probability mass of the χ²(3) gate, in (0.5, 1).
    confirm_updates: in-gate observations a candidate needs after its first two, in [1, 100].
    pair_window_s: longest gap between two observations that start (or feed) a candidate [s],
        in (0, 1].
    min_speed, max_speed: plausible shuttle speeds [m/s], 0 <= min < max <= 200.
    min_approach_speed: a serve has vx <= −this [m/s], >= 0 (the robot is at −x).
    lost_after_s: a track with no observation in its gate this long is LOST [s], > 0.
    drop_after_s: ... and dropped after this long [s], >= lost_after_s.
    hit_rejections: observations near the track but outside its gate, at distinct stamps in
        a row, that mean it was hit, in [1, 100].
    hit_radius_m: how near a rejected observation must be to count as hit evidence [m], > 0.
    max_candidates, max_pending: bounds on candidates and unpaired observations, >= 1.
    """

    gate_probability: float = 0.9973
    confirm_updates: int = 5
    pair_window_s: float = 0.04
    min_speed: float = 2.0
    max_speed: float = 80.0
    min_approach_speed: float = 0.5
    lost_after_s: float = 0.05
    drop_after_s: float = 0.3
    hit_rejections: int = 3
    hit_radius_m: float = 0.5
    max_candidates: int = 16
    max_pending: int = 64

    def __post_init__(self) -> None:
        if not 0.5 < self.gate_probability < 1.0:
            raise ConfigError(
                f"TrackConfig.gate_probability must be in (0.5, 1), got {self.gate_probability}"
            )
        for name, low, high in (("confirm_updates", 1, 100), ("hit_rejections", 1, 100)):
            value = getattr(self, name)
            if not (isinstance(value, int) and low <= value <= high):
                raise ConfigError(
                    f"TrackConfig.{name} must be an integer in [{low}, {high}], got {value!r}"
                )
        for name in ("max_candidates", "max_pending"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"TrackConfig.{name} must be an integer >= 1, got {value!r}")
        if not (math.isfinite(self.pair_window_s) and 0.0 < self.pair_window_s <= 1.0):
            raise ConfigError(
                f"TrackConfig.pair_window_s must be in (0, 1] s, got {self.pair_window_s}"
            )
        if not (0.0 <= self.min_speed < self.max_speed <= 200.0):
            raise ConfigError(
                "TrackConfig.min_speed and max_speed must satisfy 0 <= min_speed < max_speed <= 200 m/s, "
                f"got {self.min_speed}, {self.max_speed}"
            )
        if not (math.isfinite(self.min_approach_speed) and self.min_approach_speed >= 0.0):
            raise ConfigError(
                f"TrackConfig.min_approach_speed must be >= 0 m/s, got {self.min_approach_speed}"
            )
        if not (math.isfinite(self.lost_after_s) and self.lost_after_s > 0.0):
            raise ConfigError(f"TrackConfig.lost_after_s must be > 0 s, got {self.lost_after_s}")
        if not (math.isfinite(self.drop_after_s) and self.drop_after_s >= self.lost_after_s):
            raise ConfigError(
                f"TrackConfig.drop_after_s must be >= lost_after_s ({self.lost_after_s} s), got {self.drop_after_s}"
            )
        if not (math.isfinite(self.hit_radius_m) and self.hit_radius_m > 0.0):
            raise ConfigError(f"TrackConfig.hit_radius_m must be > 0 m, got {self.hit_radius_m}")


class TrackState(enum.IntEnum):
    """Life-cycle state of the tracked shuttle (values of birdie.TrackState)."""

    NONE = birdie_pb2.TRACK_NONE
    TENTATIVE = birdie_pb2.TRACK_TENTATIVE
    CONFIRMED = birdie_pb2.TRACK_CONFIRMED
    LOST = birdie_pb2.TRACK_LOST


class Association(enum.Enum):
    """What the tracker did with one observation."""

    TRACK_UPDATED = "track_updated"
    TRACK_REJECTED = "track_rejected"  #: outside the track's gate (and no candidate took it)
    CANDIDATE_UPDATED = "candidate_updated"
    CANDIDATE_STARTED = "candidate_started"
    TRACK_CONFIRMED = "track_confirmed"  #: a candidate became the new track
    PENDING = "pending"  #: kept to pair with a later observation
    OUT_OF_ORDER = "out_of_order"  #: older than the track's estimate: ignored


@dataclass(frozen=True, kw_only=True)
class TrackEstimate:
    """A snapshot of a track (or of the leading candidate, state TENTATIVE, track_id 0).

    mean (7,) [p, v, k] and covariance (7, 7) at stamp_ns [ns]; n_updates observations fused,
    n_rejected rejected by the gate; source_stamp_ns of the last fused observation.
    """

    track_id: int
    state: TrackState
    stamp_ns: int
    mean: np.ndarray
    covariance: np.ndarray
    n_updates: int
    n_rejected: int
    source_stamp_ns: int = 0

    @property
    def position(self) -> np.ndarray:
        """(3,) [m]."""
        return self.mean[0:3]

    @property
    def velocity(self) -> np.ndarray:
        """(3,) [m/s]."""
        return self.mean[3:6]

    @property
    def drag_length(self) -> float:
        """Estimated aerodynamic length L = 1/k [m]."""
        k = self.mean[DRAG]
        return 1.0 / k if k > 0.0 else math.inf

    def to_msg(self) -> birdie_pb2.BallEstimate:
        """As a birdie.BallEstimate ([p, v] mean and 6×6 covariance)."""
        return birdie_pb2.BallEstimate(
            stamp_ns=self.stamp_ns,
            track_id=self.track_id,
            state=int(self.state),
            mean=self.mean[0:6].tolist(),
            covariance=self.covariance[0:6, 0:6].ravel().tolist(),
            n_updates=self.n_updates,
            n_rejected=self.n_rejected,
        )


@dataclass(kw_only=True)
class _Track:
    ekf: ShuttleEkf
    track_id: int = 0
    state: TrackState = TrackState.TENTATIVE
    n_updates: int = 2
    n_rejected: int = 0
    last_update_ns: int = 0
    source_stamp_ns: int = 0
    rejection_streak: int = 0
    last_rejection_ns: int = -1

    def snapshot(self) -> TrackEstimate:
        return TrackEstimate(
            track_id=self.track_id,
            state=self.state,
            stamp_ns=self.ekf.stamp_ns,
            mean=self.ekf.mean,
            covariance=self.ekf.covariance,
            n_updates=self.n_updates,
            n_rejected=self.n_rejected,
            source_stamp_ns=self.source_stamp_ns,
        )


@dataclass
class TrackerCounters:
    """What the tracker has done since it started (for status messages)."""

    observations: int = 0
    accepted: int = 0
    rejected: int = 0
    out_of_order: int = 0
    candidates_started: int = 0
    tracks_confirmed: int = 0
    dropped_hit: int = 0
    dropped_lost: int = 0
    dropped_replaced: int = 0

    def as_dict(self) -> dict[str, int]:
        """Counter name → value."""
        return dict(vars(self))


class Tracker:
    """Associates observations with the served shuttle's track and runs its life cycle.

    model: flight model of the EKFs; ekf: EKF tuning; config: gating and life-cycle rules.
    """

    def __init__(self, *, model: FlightModel, ekf: EkfConfig, config: TrackConfig) -> None:
        self.model = model
        self.ekf_config = ekf
        self.config = config
        self.counters = TrackerCounters()
        self.last_drop_reason = ""
        self._gate = float(chi2.ppf(config.gate_probability, df=3))
        self._track: _Track | None = None
        self._candidates: list[_Track] = []
        self._pending: list[Observation] = []
        self._next_id = 1

    @property
    def gate(self) -> float:
        """Squared Mahalanobis distance of the χ²(3) gate."""
        return self._gate

    def current(self) -> TrackEstimate | None:
        """The track (confirmed or lost), else the leading candidate (tentative), else None."""
        if self._track is not None:
            return self._track.snapshot()
        if self._candidates:
            return max(self._candidates, key=lambda c: c.n_updates).snapshot()
        return None

    def advance(self, stamp_ns: int) -> None:
        """Apply the time-based rules at stamp_ns [ns]: lost, dropped, expired candidates."""
        cfg = self.config
        track = self._track
        if track is not None:
            silent = (stamp_ns - track.last_update_ns) * 1e-9
            if silent > cfg.drop_after_s:
                self._drop(f"lost: no observation in its gate for {silent * 1e3:.0f} ms", "lost")
            elif silent > cfg.lost_after_s:
                track.state = TrackState.LOST
        horizon = stamp_ns - round(cfg.pair_window_s * 1e9)
        self._candidates = [c for c in self._candidates if c.last_update_ns >= horizon]
        self._pending = [p for p in self._pending if p.stamp_ns >= horizon]

    def observe(self, observation: Observation) -> Association:
        """Fuse, reject or keep one observation; returns what was done with it."""
        self.counters.observations += 1
        self.advance(observation.stamp_ns)
        track = self._track
        if track is not None:
            if observation.stamp_ns < track.ekf.stamp_ns:
                self.counters.out_of_order += 1
                return Association.OUT_OF_ORDER
            if self._try_update(track, observation):
                track.state = TrackState.CONFIRMED
                self.counters.accepted += 1
                if track.ekf.mean[3] >= 0.0:
                    self._drop("hit: x velocity turned non-negative", "hit")
                return Association.TRACK_UPDATED
            track.n_rejected += 1
            self.counters.rejected += 1
            self._count_hit_evidence(track, observation)
        association = self._offer_to_candidates(observation)
        if association is None:
            association = self._pair(observation)
        if association is Association.PENDING and track is not None:
            return Association.TRACK_REJECTED
        return association

    def _try_update(self, track: _Track, observation: Observation) -> bool:
        track.ekf.predict_to(observation.stamp_ns)
        if track.ekf.innovation(observation).distance2 > self._gate:
            return False
        track.ekf.update(observation)
        track.n_updates += 1
        track.last_update_ns = observation.stamp_ns
        track.source_stamp_ns = observation.source_stamp_ns
        track.rejection_streak = 0
        return True

    def _count_hit_evidence(self, track: _Track, observation: Observation) -> None:
        """Rejected but close to the track at a new stamp: the shuttle may have been hit."""
        distance = np.linalg.norm(observation.position - track.ekf.mean[0:3])
        if distance > self.config.hit_radius_m or observation.stamp_ns == track.last_rejection_ns:
            return
        track.last_rejection_ns = observation.stamp_ns
        track.rejection_streak += 1
        if track.rejection_streak >= self.config.hit_rejections:
            self._drop(
                f"hit: {track.rejection_streak} observations near the track outside its gate", "hit"
            )

    def _offer_to_candidates(self, observation: Observation) -> Association | None:
        best: _Track | None = None
        best_distance = self._gate
        for candidate in self._candidates:
            if observation.stamp_ns < candidate.ekf.stamp_ns:
                continue
            candidate.ekf.predict_to(observation.stamp_ns)
            distance = candidate.ekf.innovation(observation).distance2
            if distance <= best_distance:
                best, best_distance = candidate, distance
        if best is None:
            return None
        self._try_update(best, observation)
        if not self._plausible(best.ekf.mean):
            self._candidates.remove(best)
            return Association.CANDIDATE_UPDATED
        if best.n_updates - 2 >= self.config.confirm_updates and (
            self._track is None or self._track.state is TrackState.LOST
        ):
            self._promote(best)
            return Association.TRACK_CONFIRMED
        return Association.CANDIDATE_UPDATED

    def _pair(self, observation: Observation) -> Association:
        started = False
        for first in self._pending:
            dt = (observation.stamp_ns - first.stamp_ns) * 1e-9
            if dt <= 0.0:
                continue
            velocity = (observation.position - first.position) / dt
            if not self._plausible(np.concatenate((observation.position, velocity))):
                continue
            ekf = ShuttleEkf.from_observations(
                first, observation, model=self.model, config=self.ekf_config
            )
            self._candidates.append(
                _Track(
                    ekf=ekf,
                    last_update_ns=observation.stamp_ns,
                    source_stamp_ns=observation.source_stamp_ns,
                )
            )
            self.counters.candidates_started += 1
            started = True
        del self._candidates[: max(0, len(self._candidates) - self.config.max_candidates)]
        self._pending.append(observation)
        del self._pending[: max(0, len(self._pending) - self.config.max_pending)]
        return Association.CANDIDATE_STARTED if started else Association.PENDING

    def _plausible(self, state: np.ndarray) -> bool:
        """A serve towards the robot: speed in range and vx <= −min_approach_speed."""
        cfg = self.config
        speed = float(np.linalg.norm(state[3:6]))
        return cfg.min_speed <= speed <= cfg.max_speed and state[3] <= -cfg.min_approach_speed

    def _promote(self, candidate: _Track) -> None:
        if self._track is not None:
            self._drop("replaced by a new serve", "replaced")
        candidate.track_id = self._next_id
        candidate.state = TrackState.CONFIRMED
        self._next_id += 1
        self._track = candidate
        self._candidates.clear()
        self._pending.clear()
        self.counters.tracks_confirmed += 1

    def _drop(self, reason: str, kind: str) -> None:
        assert self._track is not None
        self.last_drop_reason = f"track {self._track.track_id} dropped: {reason}"
        counter = f"dropped_{kind}"
        setattr(self.counters, counter, getattr(self.counters, counter) + 1)
        self._track = None
