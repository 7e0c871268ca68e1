"""Shuttle track life cycle: tentative → confirmed → lost → dropped, with Mahalanobis gating.

One served shuttle at a time is tracked. Observations that the track's χ² gate (3 dof)
rejects never touch its estimate. New tracks grow in three stages: two observations close
enough in time whose difference is a plausible serve (speed in range, flying towards the
robot, vx < 0) form a pair (seeds.py); a third observation on the pair's extrapolation
turns it into a tentative EKF candidate; the candidate must absorb `confirm_updates`
observations in its χ² gate (counting the third) and still look like a serve before it
becomes the track. A burst of unrelated blobs does not line up into a flight, so it
creates no track.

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
from birdie.estimation.flight import DRAG, FlightModel
from birdie.estimation.observation import Observation
from birdie.estimation.seeds import SeedPool, plausible_velocities
from birdie.estimation.track_config import TrackConfig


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
    PAIRED = "paired"  #: started pairs with earlier unpaired observations (seeds)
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
    pair_dt_s: float = 0.0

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
    pairs_started: int = 0
    candidates_started: int = 0
    tracks_confirmed: int = 0
    dropped_hit: int = 0
    dropped_lost: int = 0
    dropped_replaced: int = 0

    def as_dict(self) -> dict[str, int]:
        """Counter name → value."""
        return dict(vars(self))


class TrackManager:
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
        self._seeds = SeedPool(model=model, config=config, gate=self._gate)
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
            return max(self._candidates, key=_quality).snapshot()
        return None

    def current_key(self) -> tuple[int, TrackState]:
        """(track_id, state) of what current() would return ((0, NONE) for nothing), without
        its snapshot's copies."""
        if self._track is not None:
            return self._track.track_id, self._track.state
        if self._candidates:
            return 0, TrackState.TENTATIVE
        return 0, TrackState.NONE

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
        self._seeds.expire(stamp_ns)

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
        association = self._offer_to_candidates(observation) or self._offer_to_seeds(observation)
        if association is None:
            started = self._seeds.add(observation)
            self.counters.pairs_started += started
            association = Association.PAIRED if started else Association.PENDING
            if track is not None:
                association = Association.TRACK_REJECTED
        return association

    def _try_update(self, track: _Track, observation: Observation) -> bool:
        if not track.ekf.gated_update(observation, self._gate):
            return False
        track.n_updates += 1
        track.last_update_ns = observation.stamp_ns
        track.source_stamp_ns = observation.source_stamp_ns
        track.rejection_streak = 0
        return True

    def _count_hit_evidence(self, track: _Track, observation: Observation) -> None:
        """Rejected but close to the track at a new stamp: the shuttle may have been hit."""
        distance = np.linalg.norm(observation.position - track.ekf.position)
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
            distance = candidate.ekf.distance2(observation, bound=best_distance)
            if distance <= best_distance:
                best, best_distance = candidate, distance
        if best is None:
            return None
        self._try_update(best, observation)
        return self._review(best)

    def _offer_to_seeds(self, observation: Observation) -> Association | None:
        pair = self._seeds.match(observation)
        if pair is None:
            return None
        ekf = ShuttleEkf.from_observations(*pair, model=self.model, config=self.ekf_config)
        candidate = _Track(ekf=ekf, pair_dt_s=(pair[1].stamp_ns - pair[0].stamp_ns) * 1e-9)
        candidate.ekf.predict_to(observation.stamp_ns)
        if not self._try_update(candidate, observation):
            return None
        self.counters.candidates_started += 1
        self._candidates.append(candidate)
        self._candidates.sort(key=_quality, reverse=True)
        del self._candidates[self.config.max_candidates :]
        return self._review(candidate)

    def _review(self, candidate: _Track) -> Association:
        """Drop an implausible candidate; promote one with enough updates if the slot is free."""
        if not plausible_velocities(candidate.ekf.velocity[None, :], self.config)[0]:
            if candidate in self._candidates:
                self._candidates.remove(candidate)
            return Association.CANDIDATE_UPDATED
        if candidate.n_updates - 2 >= self.config.confirm_updates and (
            self._track is None or self._track.state is TrackState.LOST
        ):
            self._promote(candidate)
            return Association.TRACK_CONFIRMED
        return Association.CANDIDATE_UPDATED

    def _promote(self, candidate: _Track) -> None:
        if self._track is not None:
            self._drop("replaced by a new serve", "replaced")
        candidate.track_id = self._next_id
        candidate.state = TrackState.CONFIRMED
        self._next_id += 1
        self._track = candidate
        self._candidates.clear()
        self._seeds.clear()
        self.counters.tracks_confirmed += 1

    def _drop(self, reason: str, kind: str) -> None:
        assert self._track is not None
        self.last_drop_reason = f"track {self._track.track_id} dropped: {reason}"
        counter = f"dropped_{kind}"
        setattr(self.counters, counter, getattr(self.counters, counter) + 1)
        self._track = None


def _quality(candidate: _Track) -> tuple[int, float, int]:
    """Candidates rank by updates, then by a tighter start (shorter pair gap), then recency."""
    return (candidate.n_updates, -candidate.pair_dt_s, candidate.last_update_ns)
