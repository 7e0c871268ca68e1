"""The WAM safety filter: what reaches the arm, one 2 ms control cycle at a time.

Every accepted command (a joint position + velocity target, optionally an acceleration
feed-forward, with stamp and sequence number) becomes a *plan*: a Ruckig trajectory from the
state last sent to the target within the position, velocity, acceleration and jerk limits,
followed by a brake to a standstill (Ruckig velocity interface, target velocity 0). The
command and then its plan are checked before it is accepted
(:class:`~birdie.drivers.wam.command_check.CommandCheck`): every joint stays inside its range
over the whole plan (exact Ruckig extrema), and the racket and the links stay out of the
keep-out zones on the way to the target (:class:`~birdie.drivers.wam.plan_guard.PlanGuard`; with
``SafetyConfig.check_brake`` through the brake too, so running the active plan to its end is
always safe). A command that fails a check is rejected with a reason and the active plan
continues. Each plan starts from the exact state last sent, so position, velocity and
acceleration stay continuous and the jerk bounded across switches
(:class:`~birdie.drivers.wam.active_plan.ActivePlan` plays plans, brakes and holds).

Watchdog: no accepted command for ``watchdog_timeout`` while tracking → brake to a
standstill at once (each joint as fast as its limits allow) and hold; a plan already in its
own brake keeps it. E-stop: the same brake, then hold, latched until
:meth:`SafetyFilter.reset_estop`. The emergency brake is limit-safe by construction but not
keep-out checked: it leaves the checked plan at the current state.

Ruckig objects are created once; a cycle allocates only a few small arrays.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from ruckig import InputParameter, Ruckig, RuckigError, Synchronization, Trajectory

from birdie.drivers.wam.active_plan import ActivePlan, brake_input, limited_input
from birdie.drivers.wam.backend import ArmSetpoint
from birdie.drivers.wam.command_check import CommandCheck
from birdie.drivers.wam.errors import CommandRejected, SafetyConfigError
from birdie.drivers.wam.keepout import KeepOut, KeepOutConfig
from birdie.drivers.wam.limits import N_JOINTS, JointLimits
from birdie.drivers.wam.plan_guard import PlanGuard

#: An approach plan longer than this many cycles is re-planned without synchronisation.
LONG_PLAN_CYCLES = 5

#: A measured joint speed at or above this [rad/s] is an arm in motion (see ``reset``).
MOVING_SPEED = 0.01

#: Machine-readable rejection reasons, in the order the checks run.
REJECTION_REASONS = (
    "wrong_size",  # position or velocity is not 7 numbers
    "non_finite",  # a NaN or infinity in position or velocity
    "stale",  # stamp older than max_age
    "future_stamp",  # stamp later than now + future_tolerance
    "out_of_order",  # seq not greater than the last seq seen
    "estop",  # the e-stop is latched
    "out_of_range",  # target position outside the joint range or |velocity| above the limit
    "infeasible",  # Ruckig found no trajectory from the current state
    "overshoot",  # the trajectory or its brake would leave the joint range
    "keep_out",  # the trajectory or its brake would enter a keep-out zone
)


class FilterMode(enum.Enum):
    """What the filter is doing: holding still, tracking commands, stopping after a watchdog
    timeout, or stopped/holding under a latched e-stop."""

    HOLD = "hold"
    TRACKING = "tracking"
    STOPPING = "stopping"
    ESTOP = "estop"


# Looked up every cycle: a module name is cheaper than an enum member looked up on its class.
_HOLD, _TRACKING, _STOPPING, _ESTOP = (
    FilterMode.HOLD,
    FilterMode.TRACKING,
    FilterMode.STOPPING,
    FilterMode.ESTOP,
)
_array = np.array


class JointTarget(NamedTuple):
    """A command for the filter.

    position: target joint positions [rad], (7,). velocity: target joint velocities [rad/s], (7,).
    stamp_ns: when the command was made, on the filter's clock [ns]. seq: increasing number.
    acceleration: optional feed-forward target acceleration [rad/s²], (7,); None means zero.
        A streamed reference should carry it: with a zero target acceleration every cycle's
        trajectory has to come to a=0 at the target, which makes it long and costly to check.
    """

    position: np.ndarray
    velocity: np.ndarray
    stamp_ns: int
    seq: int
    acceleration: np.ndarray | None = None


class FilterStep(NamedTuple):
    """One control cycle's result.

    setpoint: what to send to the arm (position [rad], velocity [rad/s], acceleration [rad/s²]).
    mode: the filter's mode after the cycle.
    accepted: the cycle's command was accepted (False when there was none).
    rejection: the cycle's command's rejection reason (:data:`REJECTION_REASONS`) or None.
    calc_ns: time the cycle took to compute [ns].
    """

    setpoint: ArmSetpoint
    mode: FilterMode
    accepted: bool
    rejection: str | None
    calc_ns: int


@dataclass(frozen=True, kw_only=True)
class SafetyConfig:
    """Safety filter configuration.

    dt: control period [s], > 0.
    max_age: oldest command stamp accepted, relative to now [s], > 0.
    future_tolerance: how far a stamp may lie in the future (clock skew) [s], >= 0.
    watchdog_timeout: longest time without an accepted command while tracking [s], > dt.
    limits: joint limits the sent stream obeys.
    keepout: keep-out zones; None disables the Cartesian check (joint limits still apply).
    check_interval: longest keep-out sampling interval along a plan [s], > 0.
    check_brake: also keep-out-check the brake that ends each plan, not only the trajectory
        to the target. Then, whatever the controller does next, the arm stops clear of every
        zone. Off by default for its cost while streaming fast: each cycle samples the new
        brake against the last checked one (the guard's tube test), and the brake's extent at
        speed (up to ≈ 0.25 rad per joint) forces a full forward-kinematics check every few
        tens of cycles — ≈ 2.5× the default's median cycle and a p99 set by those full checks
        (``birdie bench safety_filter``). Turn it on for the real arm. Joint limits are always
        checked over the brake.
    """

    dt: float = 0.002
    max_age: float = 0.05
    future_tolerance: float = 0.005
    watchdog_timeout: float = 0.05
    limits: JointLimits = field(default_factory=JointLimits)
    keepout: KeepOutConfig | None = field(default_factory=KeepOutConfig)
    check_interval: float = 0.01
    check_brake: bool = False

    def __post_init__(self) -> None:
        for name in ("dt", "max_age", "check_interval"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise SafetyConfigError(f"`{name}` must be finite and > 0, got {value}")
        if not (math.isfinite(self.future_tolerance) and self.future_tolerance >= 0.0):
            raise SafetyConfigError(
                f"`future_tolerance` must be >= 0 [s], got {self.future_tolerance}"
            )
        if not (math.isfinite(self.watchdog_timeout) and self.watchdog_timeout > self.dt):
            raise SafetyConfigError(
                f"`watchdog_timeout` must be > dt ({self.dt} s), got {self.watchdog_timeout}"
            )


class SafetyFilter:
    """Turns a stream of joint commands into a limit-respecting, keep-out-checked setpoint
    stream; call :meth:`step` once per control cycle with the newest command received.

    After a watchdog stop the next accepted command resumes tracking (the driver's state
    machine decides whether to pass commands on); after an e-stop only :meth:`reset_estop`
    does. ``counters`` counts cycles (``steps``), ``accepted`` commands, every rejection
    reason of :data:`REJECTION_REASONS`, ``watchdog_stops``, ``estops`` and ``stop_errors``
    (Ruckig found no emergency brake; the plan's own checked brake was kept).
    ``last_rejection`` / ``last_rejection_message`` say why the last refused command was
    refused; ``last_calc_ns`` is the last cycle's computation time.

    initial_position: where the arm is (measured) [rad], (7,); the filter starts holding it.
    config: see :class:`SafetyConfig`.
    """

    def __init__(self, initial_position: np.ndarray, config: SafetyConfig = SafetyConfig()) -> None:
        self.config = config
        self._watchdog_ns = round(config.watchdog_timeout * 1e9)
        self._otg = Ruckig(N_JOINTS, config.dt)
        self._approach_input = limited_input(config.limits)
        # A streamed target one cycle ahead is reached exactly at the next cycle, not earlier
        # (which would start its brake and drift from the reference).
        self._approach_input.minimum_duration = config.dt
        self._brake_input = brake_input(config.limits)
        self._candidate, self._candidate_brake = Trajectory(N_JOINTS), Trajectory(N_JOINTS)
        self._retry = Trajectory(N_JOINTS)
        self._long_plan_s = LONG_PLAN_CYCLES * config.dt
        self._guard = (
            None
            if config.keepout is None
            else PlanGuard(
                KeepOut(config.keepout),
                acceleration_bound=config.limits.arrays().acceleration,
                check_interval=config.check_interval,
            )
        )
        self._check = CommandCheck(
            config.limits,
            max_age=config.max_age,
            future_tolerance=config.future_tolerance,
            guard=self._guard,
            check_brake=config.check_brake,
        )
        self._plan = ActivePlan(self._otg, config.limits, config.dt)
        self.counters: dict[str, int] = dict.fromkeys(
            (
                "steps",
                "accepted",
                *REJECTION_REASONS,
                "watchdog_stops",
                "estops",
                "stop_errors",
                "unsynchronized",
            ),
            0,
        )
        self.last_rejection: str | None = None
        self.last_rejection_message = ""
        self.last_calc_ns = 0
        self._estop_latched = False
        self.reset(initial_position, now_ns=0)

    def reset(
        self,
        position: np.ndarray,
        *,
        now_ns: int,
        velocity: np.ndarray | None = None,
        acceleration: np.ndarray | None = None,
    ) -> None:
        """Start from a measured state (start-up, re-homing); forgets sequence numbers.

        An arm at rest is held where it is. An arm still moving (a driver restarted while
        the arm coasts on its last setpoint) is caught: braked from its measured velocity
        to a standstill within the limits, then held — starting it at rest instead would
        leave the arm running past the setpoint into a tracking-error fault. Either way the
        next accepted command is planned from exactly this state.

        position: joint positions [rad], (7,), finite.
        now_ns: current time [ns].
        velocity: measured joint velocities [rad/s], (7,), finite; None: at rest.
        acceleration: joint accelerations [rad/s²], (7,), finite; None: zero. A measured
            arm gives none; an offline replay gives the state a recording says was sent.
        """
        q = np.asarray(position, dtype=float)
        if q.shape != (N_JOINTS,) or not np.isfinite(q).all():
            raise SafetyConfigError(f"position must be 7 finite numbers [rad], got {position!r}")
        qd = np.zeros(N_JOINTS) if velocity is None else np.asarray(velocity, dtype=float)
        if qd.shape != (N_JOINTS,) or not np.isfinite(qd).all():
            raise SafetyConfigError(f"velocity must be 7 finite numbers [rad/s], got {velocity!r}")
        qdd = np.zeros(N_JOINTS) if acceleration is None else np.asarray(acceleration, dtype=float)
        if qdd.shape != (N_JOINTS,) or not np.isfinite(qdd).all():
            raise SafetyConfigError(
                f"acceleration must be 7 finite numbers [rad/s²], got {acceleration!r}"
            )
        self._plan.hold(q.tolist())
        self._check.forget_sequence()
        self._last_fresh_ns = now_ns
        self._mode = _ESTOP if self._estop_latched else _HOLD
        if float(np.max(np.abs(qd))) < MOVING_SPEED and not qdd.any():
            return
        self._plan.acceleration = qdd.tolist()
        try:
            self._plan.brake_from(qd.tolist())
        except RuckigError:
            self.counters["stop_errors"] += 1  # no brake from this state: hold it
            self._plan.hold(q.tolist())
            return
        if not self._estop_latched:
            self._mode = _STOPPING

    @property
    def position(self) -> np.ndarray:
        """The position last sent (where the filter's plans start) [rad], (7,)."""
        return np.array(self._plan.position)

    @property
    def mode(self) -> FilterMode:
        """The filter's current mode."""
        return self._mode

    @property
    def estop_latched(self) -> bool:
        """True from :meth:`estop` until :meth:`reset_estop`."""
        return self._estop_latched

    @property
    def guard(self) -> PlanGuard | None:
        """The keep-out guard (None when keep-out checks are disabled)."""
        return self._guard

    def estop(self) -> None:
        """Latch the e-stop: the next :meth:`step` starts braking; commands are rejected."""
        self._estop_latched = True

    def reset_estop(self) -> None:
        """Clear the e-stop latch; the brake in progress (if any) finishes, then commands
        are accepted again."""
        self._estop_latched = False
        if self._mode is _ESTOP:
            self._mode = _STOPPING if self._plan.braking else _HOLD

    def step(self, now_ns: int, command: JointTarget | None = None) -> FilterStep:
        """Advance one control cycle.

        now_ns: current time on the commands' clock [ns].
        command: the newest command received since the last cycle, if any.
        Returns the setpoint to send (the state one ``dt`` later) and what happened.
        """
        start = time.perf_counter_ns()
        rejection = None
        if command is not None:
            try:
                self._accept(command, now_ns)
            except CommandRejected as rejected:
                rejection = rejected.reason
                self.counters[rejection] += 1
                self.last_rejection = rejection
                self.last_rejection_message = str(rejected)
        mode = self._mode
        if self._estop_latched and mode is not _ESTOP:
            self.counters["estops"] += 1
            self._begin_stop(_ESTOP)
        elif mode is _TRACKING and now_ns - self._last_fresh_ns > self._watchdog_ns:
            self.counters["watchdog_stops"] += 1
            self._begin_stop(_STOPPING)
        plan = self._plan
        if plan.advance() and (self._mode is _TRACKING or self._mode is _STOPPING):
            self._mode = _HOLD
        self.counters["steps"] += 1
        setpoint = ArmSetpoint(
            _array(plan.position), _array(plan.velocity), _array(plan.acceleration)
        )
        self.last_calc_ns = time.perf_counter_ns() - start
        accepted = command is not None and rejection is None
        return FilterStep(setpoint, self._mode, accepted, rejection, self.last_calc_ns)

    def _accept(self, command: JointTarget, now_ns: int) -> None:
        p, v, a = self._check.validated(command, now_ns, self._estop_latched)
        plan = self._plan
        inp = self._approach_input
        inp.current_position, inp.current_velocity, inp.current_acceleration = (
            plan.position,
            plan.velocity,
            plan.acceleration,
        )
        inp.target_position, inp.target_velocity, inp.target_acceleration = p, v, a
        brake = self._brake_input
        brake.current_position, brake.current_velocity, brake.current_acceleration = p, v, a
        end = None
        try:
            self._otg.calculate(inp, self._candidate)
            if self._candidate.duration > self._long_plan_s:
                end = self._unsynchronized_retry(inp, v, a)
                if end is not None:
                    p, brake.current_velocity, brake.current_acceleration = self._candidate.at_time(
                        end
                    )
                    brake.current_position = p
            self._otg.calculate(brake, self._candidate_brake)
        except RuckigError as err:
            raise CommandRejected("infeasible", f"Ruckig: {str(err).strip()}") from err
        approach, brake_after = self._candidate, self._candidate_brake
        self._check.check_plan(approach, brake_after, p)
        self._candidate, self._candidate_brake = plan.approach, plan.brake
        plan.follow(approach, brake_after, end)
        self._mode = _TRACKING
        self._last_fresh_ns = now_ns
        self.counters["accepted"] += 1

    def _unsynchronized_retry(
        self, inp: InputParameter, velocity: list[float], acceleration: list[float]
    ) -> float | None:
        """A streamed target a cycle ahead can make the time-synchronised plan far longer
        than the slowest joint needs (near the acceleration limits, synchronising the
        joints' profiles can take half a second), so the arm drifts from the stream: plan
        each joint on its own instead and keep whichever plan ends sooner.

        Planned on its own, a joint that arrives early is carried on by Ruckig at its
        target velocity and acceleration until the last joint arrives: past its extrema
        (so past the range check) and possibly past its velocity limit. A kept
        unsynchronised plan therefore ends where the first joint with a moving target
        (velocity or acceleration ≠ 0) arrives, and its brake starts there; joints still
        on their way are inside their extrema, joints that arrived at rest stay put.
        Returns that end [s], or None when the synchronised plan is kept."""
        self.counters["unsynchronized"] += 1
        inp.synchronization = Synchronization.No
        try:
            self._otg.calculate(inp, self._retry)
        finally:
            inp.synchronization = Synchronization.Time
        if self._retry.duration >= self._candidate.duration:
            return None
        self._candidate, self._retry = self._retry, self._candidate
        arrivals = self._candidate.independent_min_durations
        moving = [t for t, v, a in zip(arrivals, velocity, acceleration, strict=True) if v or a]
        return min(moving, default=self._candidate.duration)

    def _begin_stop(self, mode: FilterMode) -> None:
        self._mode = mode
        try:
            self._plan.stop()
        except RuckigError:
            # No emergency brake from this state: the active plan itself ends in a checked brake.
            self.counters["stop_errors"] += 1
