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

Every control cycle :meth:`StrokePlanner.step` gives one setpoint, always from Ruckig, so
every setpoint is jerk-limited and inside the velocity and acceleration limits:

- during a stroke, a receding-horizon follower: each cycle Ruckig plans from the last
  setpoint to the conditioned mean's state ``lookahead_s`` ahead, arriving exactly then,
  and the plan's first cycle is sent. Targeting the reference one cycle ahead instead
  (as :meth:`Smoother.step` does) asks Ruckig to match position, velocity and acceleration
  within 2 ms, which the jerk limit rarely allows: the arm then falls behind a fast stroke.
  Before the stroke's start the reference is its first state, so this is also the join
  from the current state; a re-plan is followed the same way;
- after the follow-through and while idle, the smoother (:mod:`birdie.control.smoothing`)
  retracts to the rest posture and holds it.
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
from birdie.control.follow import HorizonFollower
from birdie.control.prediction import InterceptView, hit_target
from birdie.control.promp import ProMP
from birdie.control.smoothing import MotionState, Smoother
from birdie.drivers.wam.limits import N_JOINTS, JointLimits

_NS = 1_000_000_000
#: The stroke reference is kept this far inside the joint range [rad]: Ruckig has no
#: position limits, and a target at the range's end is overshot while braking into it.
RANGE_GUARD_RAD = 0.05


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
    duration_s: stroke duration T [s], > 0. hit_phase: phase of the hit, in (0, 1). The
        defaults (1.4 s, 0.5) are the shipped default stroke's (``control/default_policy``).
    max_hit_height_m: a shuttle predicted to cross the plane higher than this is hit later,
        where its predicted path (drag model: gravity [m/s²], drag_length_m L [m]) has come
        down to this height (None: always at the plane). Why: the WAM's shoulder is at 1 m
        and its wrist reaches ≈ 0.86 m from it, so at x = 0.7 m a string bed tilted ≈ 45° up
        towards the net — what a return over the net needs against a shuttle falling at
        ≈ 6 m/s — is out of reach above ≈ 1.2–1.3 m.
    rest_position: posture to retract to after a stroke, (7,) [rad]; None: the ProMP's
        mean posture at the hit (a ready posture with the racket in the hitting area, clear
        of the keep-out zones that a backswing at rest can come near).
    resync_rad: while idle, a measured position further than this [rad] from the last
        setpoint (the arm was held or moved by someone else) restarts the smoother from the
        measurement, > 0.
    abort_rad, abort_cycles: during a stroke or its retract, a measured position further
        than ``abort_rad`` [rad] (> 0) from the last setpoint for ``abort_cycles`` (>= 1)
        cycles in a row — the arm is not following: the driver restarted and homed, holds,
        refused the stream or faulted — abandons the stroke and retracts from the
        measurement instead of streaming a plan made for an arm that is elsewhere. An arm
        that follows lags by a few hundredths of a radian, but the driver's filter can fall
        further behind a stream held near the velocity limit (serve 98 of ``birdie rally
        --seed 0``: more than 0.2 rad for 16 cycles in a row; see docs/decisions/abort-cycles.md).
    lookahead_s: horizon of the stroke follower [s], > 0 (see the module docstring).
    """

    x_hit: float = frames.DEFAULT_X_HIT
    t_min_s: float = 0.25
    t_max_s: float = 1.3
    max_position_std_m: float = 0.05
    lock_s: float = 0.08
    replan_position_m: float = 0.002
    replan_time_s: float = 0.001
    duration_s: float = 1.4
    hit_phase: float = 0.5
    max_hit_height_m: float | None = 1.25
    gravity: float = 9.81
    drag_length_m: float = 4.96
    rest_position: tuple[float, ...] | None = None
    resync_rad: float = 0.05
    abort_rad: float = 0.2
    abort_cycles: int = 5
    lookahead_s: float = 0.06

    def __post_init__(self) -> None:
        for name in (
            "max_position_std_m", "replan_position_m", "replan_time_s", "duration_s",
            "resync_rad", "abort_rad", "lookahead_s",
        ):  # fmt: skip
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise StrokeConfigError(f"`{name}` must be finite and > 0, got {value!r}")
        if self.max_hit_height_m is not None and not (
            math.isfinite(self.max_hit_height_m) and self.max_hit_height_m > 0.0
        ):
            raise StrokeConfigError(
                f"`max_hit_height_m` must be None or > 0 [m], got {self.max_hit_height_m!r}"
            )
        cycles = self.abort_cycles
        if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
            raise StrokeConfigError(f"`abort_cycles` must be an integer >= 1, got {cycles!r}")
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
    hit (the plane crossing plus the :func:`hit_target` delay) and stroke start [ns]; committed_ns: when it committed [ns]; replans: how many times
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
        self.follower = HorizonFollower(self.smoother.limits, dt)
        self.dt = dt
        self._dt_ns = round(dt * _NS)
        self._limits = self.smoother.limits.arrays()
        ready = self.promp.trajectory(np.array([self.config.hit_phase * self.config.duration_s]))
        rest = ready.q[0] if self.config.rest_position is None else self.config.rest_position
        self.rest_position = np.clip(
            np.asarray(rest, dtype=float), self._limits.position_min, self._limits.position_max
        )
        self.phase = Phase.IDLE
        self.record: StrokeRecord | None = None
        self._done_tracks: set[int] = set()
        self._reference: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_view: InterceptView | None = None
        self._reported: StrokeRecord | None = None
        self._last_state = self.smoother.state
        self._last_setpoint = self.smoother.state.position
        self.clipped_cycles = 0
        self.aborted_strokes = 0
        self.resyncs = 0
        self._lost_cycles = 0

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
        delay_ns = round(hit_target(context, config).delay_s * _NS)
        start_ns = view.hit_stamp_ns + delay_ns - config.hit_offset_ns
        peak = float(np.max(np.abs(mean.qd) / self._limits.velocity))
        replans = (
            0 if self.record is None or self.phase is not Phase.STROKE else self.record.replans + 1
        )
        committed = now_ns if replans == 0 else self.record.committed_ns
        self.record = StrokeRecord(
            track_id=view.track_id,
            context=context,
            theta=theta,
            hit_stamp_ns=view.hit_stamp_ns + delay_ns,
            start_ns=start_ns,
            committed_ns=committed,
            replans=replans,
            source_stamp_ns=view.source_stamp_ns,
            peak_velocity_ratio=peak,
        )
        self._last_view = view
        if self.phase is not Phase.STROKE:
            self.follower.reset(self.smoother.state)
        self.phase = Phase.STROKE

    # --- streaming ---
    def step(self, now_ns: int, measured: MotionState | None = None) -> Setpoint:
        """The setpoint for the cycle starting at ``now_ns`` (the state one cycle ahead).

        measured: the arm's state now. Further than ``resync_rad`` (idle) or ``abort_rad``
        (stroke, retract) from the last setpoint, the smoother restarts at rest at its
        position and a stroke is abandoned for a retract (see :class:`StrokeConfig`).
        """
        if measured is not None:
            self._resync(measured)
        if self.phase is Phase.STROKE:
            state = self._follow(now_ns)
            if state is not None:
                self._last_setpoint = state.position
                return Setpoint(state.position, state.velocity, state.acceleration)
        zero = np.zeros(N_JOINTS)
        step = self.smoother.step(self.rest_position, zero, zero)
        if self.phase is Phase.RETRACT and step.reached:
            self.phase = Phase.IDLE
        state = step.state
        self._last_setpoint = state.position
        return Setpoint(state.position, state.velocity, state.acceleration)

    def _resync(self, measured: MotionState) -> None:
        """Restart from ``measured`` when the arm is not where the last setpoint put it."""
        gap = float(np.max(np.abs(measured.position - self._last_setpoint)))
        idle = self.phase is Phase.IDLE
        if not gap > (self.config.resync_rad if idle else self.config.abort_rad):
            self._lost_cycles = 0
            return
        if not idle:
            self._lost_cycles += 1
            if self._lost_cycles < self.config.abort_cycles:
                return
        self._lost_cycles = 0
        if self.phase is Phase.STROKE:
            self._done_tracks.add(self.record.track_id)
            self.aborted_strokes += 1
        if not idle:
            self.phase = Phase.RETRACT
        self.resyncs += 1
        # At rest: the driver's filter holds a stopped arm still, so a stream that starts at
        # the measured position at rest continues the filter's own state (a measured velocity
        # would be a jump against it that the filter then chases).
        zero = np.zeros(N_JOINTS)
        self.smoother.reset(MotionState(measured.position, zero, zero))
        self._last_state = self.smoother.state
        self._last_setpoint = measured.position

    def _follow(self, now_ns: int) -> MotionState | None:
        """The follower's next setpoint, or None once the stroke is over (retract begins)."""
        record = self.record
        end_ns = record.start_ns + round(self.config.duration_s * _NS)
        arrive_ns = min(now_ns + self._dt_ns + round(self.config.lookahead_s * _NS), end_ns)
        if arrive_ns <= now_ns + self._dt_ns // 2:
            self._done_tracks.add(record.track_id)
            self.phase = Phase.RETRACT
            self.smoother.reset(self._last_state)
            return None
        target = self._target(arrive_ns)
        position = np.clip(
            target[0],
            self._limits.position_min + RANGE_GUARD_RAD,
            self._limits.position_max - RANGE_GUARD_RAD,
        )
        velocity, acceleration = target[1], target[2]
        clipped = position != target[0]
        if clipped.any():
            # Arrive at the range's end at rest rather than run through it.
            self.clipped_cycles += 1
            velocity = np.where(clipped, 0.0, velocity)
            acceleration = np.where(clipped, 0.0, acceleration)
        self._last_state = self.follower.step(
            (position, velocity, acceleration), (arrive_ns - now_ns) / _NS
        )
        return self._last_state

    def _target(self, at_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The conditioned mean's state at ``at_ns`` (its first state, at rest, before it)."""
        q, qd, qdd = self._reference
        index = (at_ns - self.record.start_ns) / self._dt_ns
        if index <= 0.0:
            return q[0], np.zeros(N_JOINTS), np.zeros(N_JOINTS)
        k = min(int(index), len(q) - 2)
        f = min(index - k, 1.0)
        return (
            (1 - f) * q[k] + f * q[k + 1],
            (1 - f) * qd[k] + f * qd[k + 1],
            (1 - f) * qdd[k] + f * qdd[k + 1],
        )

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
