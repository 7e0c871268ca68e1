"""The stroke planner: when to commit to a hit, the conditioned ProMP, setpoints at 500 Hz.

One serve, one stroke. The planner is offered every hitting-plane prediction
(:class:`InterceptView`, from the estimator's ``birdie.Intercept`` or from the rig's truth in
the in-process mode) and commits when the prediction is valid (the estimator only predicts
from a confirmed track), its time to the plane lies in ``[t_min_s, t_max_s]`` and its
position uncertainty is small enough. It then asks the policy for θ = [q_hit, q̇_hit] at the
context s = [p, v] (the predicted shuttle position and velocity at the plane), conditions the
ProMP on that via-point at the hit phase, and schedules the stroke so that the hit phase
lands on the predicted hit stamp. While the prediction refines it re-plans (new θ, new hit
stamp), until ``lock_s`` before the hit.

Every control cycle :meth:`StrokePlanner.step` gives one setpoint: the Ruckig smoother
(:mod:`birdie.control.smoothing`) streams towards the conditioned mean one cycle ahead, so
the join from the current state into the stroke, every re-plan and the retract to rest after
the follow-through are jerk-limited and inside the joint limits by construction. Before the
stroke's start the reference is its first state (the join); after its end, the rest posture.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from birdie.bus import frames
from birdie.control.errors import ControlError
from birdie.control.promp import ProMP
from birdie.control.smoothing import MotionState, Smoother
from birdie.drivers.wam.limits import N_JOINTS, JointLimits

_NS = 1_000_000_000


class StrokeConfigError(ControlError):
    """The stroke planner was configured with invalid values."""


@dataclass(frozen=True, kw_only=True)
class StrokeConfig:
    """When to commit and how to time the stroke.

    x_hit: hitting plane x = x_hit, world frame [m].
    t_min_s, t_max_s: commit only when the predicted time to the plane is in this window [s],
        0 ≤ t_min_s < t_max_s.
    max_position_std_m: commit only when the largest standard deviation of the predicted
        position at the plane (√ of the largest eigenvalue of its 3×3 covariance) is at most
        this [m], > 0.
    lock_s: no re-plan closer than this to the predicted hit [s], ≥ 0.
    replan_position_m, replan_time_s: re-plan only when the prediction moved by more than
        this [m] or its hit stamp by more than this [s] (each > 0).
    duration_s: stroke duration T [s], > 0. hit_phase: phase of the hit, in (0, 1).
    rest_position: posture to retract to after a stroke, (7,) [rad]; None: the ProMP's
        mean start (the ready posture the strokes were demonstrated from).
    resync_rad: while idle, a measured position further than this [rad] from the last
        setpoint (the arm was held or moved by someone else) restarts the smoother from the
        measurement, > 0.
    """

    x_hit: float = frames.DEFAULT_X_HIT
    t_min_s: float = 0.25
    t_max_s: float = 1.3
    max_position_std_m: float = 0.05
    lock_s: float = 0.08
    replan_position_m: float = 0.002
    replan_time_s: float = 0.001
    duration_s: float = 1.2
    hit_phase: float = 0.7
    rest_position: tuple[float, ...] | None = None
    resync_rad: float = 0.05

    def __post_init__(self) -> None:
        for name in (
            "max_position_std_m", "replan_position_m", "replan_time_s", "duration_s",
            "resync_rad",
        ):  # fmt: skip
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise StrokeConfigError(f"`{name}` must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.x_hit)):
            raise StrokeConfigError(f"`x_hit` must be finite [m], got {self.x_hit!r}")
        if not (0.0 <= self.t_min_s < self.t_max_s and math.isfinite(self.t_max_s)):
            raise StrokeConfigError(
                f"need 0 ≤ `t_min_s` < `t_max_s` [s], got {self.t_min_s!r}, {self.t_max_s!r}"
            )
        if not (math.isfinite(self.lock_s) and self.lock_s >= 0.0):
            raise StrokeConfigError(f"`lock_s` must be finite and ≥ 0 [s], got {self.lock_s!r}")
        if not 0.0 < self.hit_phase < 1.0:
            raise StrokeConfigError(f"`hit_phase` must be in (0, 1), got {self.hit_phase!r}")
        if self.rest_position is not None and (
            len(self.rest_position) != N_JOINTS
            or not all(math.isfinite(v) for v in self.rest_position)
        ):
            raise StrokeConfigError(
                f"`rest_position` must be {N_JOINTS} finite angles [rad], got {self.rest_position!r}"
            )

    @property
    def hit_offset_ns(self) -> int:
        """Time from the stroke's start to the hit [ns]."""
        return round(self.hit_phase * self.duration_s * _NS)


class InterceptView(NamedTuple):
    """A hitting-plane prediction as the planner needs it.

    track_id: the shuttle track it belongs to; valid: the estimator had a confirmed track and
    the shuttle will reach the plane; stamp_ns: time of the estimate [ns]; hit_stamp_ns:
    predicted crossing of the plane [ns]; position [m] (3,), velocity [m/s] (3,) at the plane;
    covariance: (6, 6) of [p, v] there; source_stamp_ns: camera stamp behind it (latency).
    """

    track_id: int
    valid: bool
    stamp_ns: int
    hit_stamp_ns: int
    position: np.ndarray
    velocity: np.ndarray
    covariance: np.ndarray
    source_stamp_ns: int = 0

    @property
    def context(self) -> np.ndarray:
        """The policy's context s = [p, v] (6,)."""
        return np.concatenate([self.position, self.velocity])

    @property
    def position_std(self) -> float:
        """Largest standard deviation of the predicted position [m]."""
        block = 0.5 * (self.covariance[:3, :3] + self.covariance[:3, :3].T)
        return math.sqrt(max(0.0, float(np.linalg.eigvalsh(block)[-1])))


class Decision(enum.Enum):
    """What the planner did with one prediction."""

    IGNORED = "ignored"  # a stroke for this track already ran, or it is locked
    INVALID = "invalid"  # no confirmed track or no crossing
    TOO_EARLY = "too_early"  # time to the plane above t_max_s
    TOO_LATE = "too_late"  # below t_min_s
    UNCERTAIN = "uncertain"  # position std above max_position_std_m
    COMMITTED = "committed"
    REPLANNED = "replanned"
    UNCHANGED = "unchanged"  # committed, prediction within the re-plan thresholds


class Phase(enum.Enum):
    """Where the planner is: resting, in a stroke (join, swing, follow-through), retracting."""

    IDLE = "idle"
    STROKE = "stroke"
    RETRACT = "retract"


@dataclass
class StrokeRecord:
    """The committed stroke of one serve (what an Episode reports).

    track_id; context (6,) and theta (14,) last used; hit_stamp_ns, start_ns: the planned
    hit and stroke start [ns]; committed_ns: when it committed [ns]; replans: how many times
    it was re-planned; source_stamp_ns: camera stamp behind the last plan; peak_velocity_ratio:
    the plan's largest |q̇_ref| / velocity limit (> 1: the smoother could not follow it).
    """

    track_id: int
    context: np.ndarray
    theta: np.ndarray
    hit_stamp_ns: int
    start_ns: int
    committed_ns: int
    replans: int
    source_stamp_ns: int
    peak_velocity_ratio: float


class Setpoint(NamedTuple):
    """One cycle's command: position [rad], velocity [rad/s], acceleration [rad/s²] (7,)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def split_theta(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """θ (14,) → (q_hit (7,) [rad], q̇_hit (7,) [rad/s]); raises ControlError otherwise."""
    values = np.asarray(theta, dtype=float)
    if values.shape != (2 * N_JOINTS,) or not np.isfinite(values).all():
        raise ControlError(f"θ must be {2 * N_JOINTS} finite numbers [q_hit, q̇_hit], got {values}")
    return values[:N_JOINTS], values[N_JOINTS:]


class StrokePlanner:
    """Commit decision, conditioned ProMP and streamed setpoints (see the module docstring).

    promp: the stroke ProMP (any duration: it is rescaled to ``config.duration_s``).
    initial: the arm's measured state to start from.
    config: timing and commit rules. limits: joint limits of the smoother (default its own,
    5 % inside the driver's). dt: control period [s].
    """

    def __init__(
        self,
        promp: ProMP,
        initial: MotionState,
        *,
        config: StrokeConfig | None = None,
        limits: JointLimits | None = None,
        dt: float = 0.002,
    ) -> None:
        self.config = config if config is not None else StrokeConfig()
        self.promp = promp.with_duration(self.config.duration_s)
        self.smoother = Smoother(initial, limits=limits, dt=dt)
        self.dt = dt
        self._dt_ns = round(dt * _NS)
        self._limits = self.smoother.limits.arrays()
        start = self.promp.trajectory(np.array([0.0])).q[0]
        rest = start if self.config.rest_position is None else self.config.rest_position
        self.rest_position = np.clip(
            np.asarray(rest, dtype=float), self._limits.position_min, self._limits.position_max
        )
        self.phase = Phase.IDLE
        self.record: StrokeRecord | None = None
        self._done_tracks: set[int] = set()
        self._reference: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_view: InterceptView | None = None
        self._reported: StrokeRecord | None = None
        self.clipped_cycles = 0

    # --- decisions ---
    def offer(
        self, view: InterceptView, theta_of: Callable[[np.ndarray], np.ndarray], now_ns: int
    ) -> Decision:
        """Consider one prediction at ``now_ns``; commit or re-plan with θ = theta_of(s)."""
        record = self.record
        if view.track_id in self._done_tracks or (
            record is not None and view.track_id != record.track_id and self.phase is Phase.STROKE
        ):
            return Decision.IGNORED
        if not view.valid:
            return Decision.INVALID
        if record is not None and self.phase is Phase.STROKE:
            if record.hit_stamp_ns - now_ns < self.config.lock_s * _NS:
                return Decision.IGNORED
            last = self._last_view
            moved = float(np.max(np.abs(view.position - last.position)))
            shifted = abs(view.hit_stamp_ns - last.hit_stamp_ns) / _NS
            if moved <= self.config.replan_position_m and shifted <= self.config.replan_time_s:
                return Decision.UNCHANGED
            self._plan(view, theta_of, now_ns)
            return Decision.REPLANNED
        to_plane = (view.hit_stamp_ns - now_ns) / _NS
        if to_plane > self.config.t_max_s:
            return Decision.TOO_EARLY
        if to_plane < self.config.t_min_s:
            return Decision.TOO_LATE
        if view.position_std > self.config.max_position_std_m:
            return Decision.UNCERTAIN
        self._plan(view, theta_of, now_ns)
        return Decision.COMMITTED

    def _plan(
        self, view: InterceptView, theta_of: Callable[[np.ndarray], np.ndarray], now_ns: int
    ) -> None:
        context = view.context
        theta = np.asarray(theta_of(context), dtype=float)
        q_hit, qd_hit = split_theta(theta)
        config = self.config
        stroke = self.promp.condition_hit(q_hit, qd_hit, config.hit_phase, config.duration_s)
        n = round(config.duration_s / self.dt)
        times = np.minimum(self.dt * np.arange(n + 1), config.duration_s)
        mean = stroke.trajectory(times)
        acceleration = np.gradient(mean.qd, self.dt, axis=0)
        self._reference = (mean.q, mean.qd, acceleration)
        start_ns = view.hit_stamp_ns - config.hit_offset_ns
        peak = float(np.max(np.abs(mean.qd) / self._limits.velocity))
        replans = (
            0 if self.record is None or self.phase is not Phase.STROKE else self.record.replans + 1
        )
        committed = now_ns if replans == 0 else self.record.committed_ns
        self.record = StrokeRecord(
            track_id=view.track_id,
            context=context,
            theta=theta,
            hit_stamp_ns=view.hit_stamp_ns,
            start_ns=start_ns,
            committed_ns=committed,
            replans=replans,
            source_stamp_ns=view.source_stamp_ns,
            peak_velocity_ratio=peak,
        )
        self._last_view = view
        self.phase = Phase.STROKE

    # --- streaming ---
    def step(self, now_ns: int, measured: MotionState | None = None) -> Setpoint:
        """The setpoint for the cycle starting at ``now_ns`` (the state one cycle ahead).

        measured: the arm's state now; while idle it restarts the smoother when the arm is
        more than ``resync_rad`` away from the last setpoint.
        """
        if self.phase is Phase.IDLE and measured is not None:
            gap = float(np.max(np.abs(measured.position - self.smoother.state.position)))
            if gap > self.config.resync_rad:
                self.smoother.reset(
                    MotionState(measured.position, measured.velocity, np.zeros(N_JOINTS))
                )
        target = self._target(now_ns + self._dt_ns)
        position = np.clip(target[0], self._limits.position_min, self._limits.position_max)
        velocity, acceleration = target[1], target[2]
        clipped = position != target[0]
        if clipped.any():
            # Arrive at the range's end at rest rather than run through it.
            self.clipped_cycles += 1
            velocity = np.where(clipped, 0.0, velocity)
            acceleration = np.where(clipped, 0.0, acceleration)
        step = self.smoother.step(position, velocity, acceleration)
        if self.phase is Phase.RETRACT and step.reached:
            self.phase = Phase.IDLE
        state = step.state
        return Setpoint(state.position, state.velocity, state.acceleration)

    def _target(self, at_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        record = self.record
        if self.phase is Phase.STROKE and record is not None and self._reference is not None:
            q, qd, qdd = self._reference
            index = (at_ns - record.start_ns) / self._dt_ns
            if index <= 0.0:
                return q[0], np.zeros(N_JOINTS), np.zeros(N_JOINTS)
            if index < len(q) - 1:
                k = int(index)
                f = index - k
                return (
                    (1 - f) * q[k] + f * q[k + 1],
                    (1 - f) * qd[k] + f * qd[k + 1],
                    (1 - f) * qdd[k] + f * qdd[k + 1],
                )
            self._done_tracks.add(record.track_id)
            self.phase = Phase.RETRACT
        zero = np.zeros(N_JOINTS)
        return self.rest_position, zero, zero

    @property
    def busy(self) -> bool:
        """True while a stroke or its retract runs."""
        return self.phase is not Phase.IDLE

    def hit_state(self) -> Setpoint | None:
        """The committed plan's reference at the hit (None before a commit)."""
        if self.record is None or self._reference is None:
            return None
        k = round(self.config.hit_offset_ns / self._dt_ns)
        q, qd, qdd = self._reference
        return Setpoint(q[k], qd[k], qdd[k])

    def finish_serve(self) -> StrokeRecord | None:
        """Close the serve: its stroke record, once (None if none was committed since the
        last call). A stroke still running keeps streaming."""
        record = self.record
        if record is None or record is self._reported:
            return None
        self._reported = record
        if self.phase is not Phase.STROKE:
            self.record = None
        return record
