"""The WAM safety filter: what reaches the arm, one 2 ms control cycle at a time.

Every accepted command (a joint position + velocity target, optionally an acceleration
feed-forward, with stamp and sequence number) becomes a *plan*: a Ruckig trajectory from the
state last sent to the target within the position, velocity, acceleration and jerk limits,
followed by a brake to a standstill (Ruckig velocity interface, target velocity 0). The plan
is checked before it is accepted: every joint stays inside its range over the whole plan
(exact Ruckig extrema), and the racket and the links stay out of the keep-out zones on the
way to the target (:class:`~birdie.drivers.wam.keepout.PlanGuard`; with
``SafetyConfig.check_brake`` through the brake too, so running the active plan to its end is
always safe). A command that fails a check is rejected with a reason and the active plan
continues. Each plan starts from the exact state last sent, so position, velocity and
acceleration stay continuous and the jerk bounded across switches.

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
import operator
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from ruckig import (
    ControlInterface,
    InputParameter,
    Ruckig,
    RuckigError,
    Synchronization,
    Trajectory,
)

from birdie.drivers.wam.backend import ArmSetpoint
from birdie.drivers.wam.errors import CommandRejected, SafetyConfigError
from birdie.drivers.wam.keepout import KeepOut, KeepOutConfig, PlanGuard
from birdie.drivers.wam.limits import N_JOINTS, JointLimits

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


class _Segment(enum.Enum):
    HOLD = 0
    PLAN = 1
    STOP = 2


def _seven_floats(name: str, values: object) -> list[float]:
    """A command field as 7 Python floats, or CommandRejected("wrong_size")."""
    if type(values) is np.ndarray and values.shape == _SEVEN and values.dtype == _FLOAT:
        return values.tolist()  # the common case, without the checks' calls
    try:
        if isinstance(values, np.ndarray):
            if values.shape != (N_JOINTS,):
                raise CommandRejected(
                    "wrong_size", f"{name} has shape {values.shape}; it must be (7,)"
                )
            return values.astype(float, copy=False).tolist()
        out = [float(x) for x in values]
    except (TypeError, ValueError) as err:
        raise CommandRejected("wrong_size", f"{name} is not 7 numbers: {err}") from err
    if len(out) != N_JOINTS:
        raise CommandRejected("wrong_size", f"{name} has {len(out)} values; it must have 7")
    return out


_SEVEN, _FLOAT = (N_JOINTS,), np.dtype(np.float64)


def _set_limits(inp: InputParameter, limits: JointLimits) -> None:
    inp.max_velocity = list(limits.velocity)
    inp.max_acceleration = list(limits.acceleration)
    inp.max_jerk = list(limits.jerk)


def _extrema(trajectory: Trajectory, end: list[float]) -> tuple[list[float], list[float]]:
    """Per-joint minimum and maximum position of a trajectory ending at ``end``, 7 each.

    Ruckig 0.19's bounds of a zero-duration trajectory include 0 whatever the position, so
    that case is the end point itself.
    """
    if trajectory.duration <= 0.0:
        return end, end
    bounds = trajectory.position_extrema
    return list(map(_BOUND_MIN, bounds)), list(map(_BOUND_MAX, bounds))


_BOUND_MIN, _BOUND_MAX = operator.attrgetter("min"), operator.attrgetter("max")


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
        self._limits = config.limits.arrays()
        self._half_inverse_jerk = [0.5 / j for j in config.limits.jerk]
        self._dt = config.dt
        self._max_age_ns = round(config.max_age * 1e9)
        self._future_ns = round(config.future_tolerance * 1e9)
        self._watchdog_ns = round(config.watchdog_timeout * 1e9)
        self._otg = Ruckig(N_JOINTS, config.dt)
        self._approach_input = InputParameter(N_JOINTS)
        _set_limits(self._approach_input, config.limits)
        # A streamed target one cycle ahead is reached exactly at the next cycle, not earlier
        # (which would start its brake and drift from the reference).
        self._approach_input.minimum_duration = config.dt
        self._stop_input = InputParameter(N_JOINTS)
        _set_limits(self._stop_input, config.limits)
        self._stop_input.control_interface = ControlInterface.Velocity
        self._stop_input.synchronization = Synchronization.No
        self._stop_input.target_velocity = [0.0] * N_JOINTS
        self._stop_input.target_acceleration = [0.0] * N_JOINTS
        self._approach, self._candidate = Trajectory(N_JOINTS), Trajectory(N_JOINTS)
        self._brake, self._candidate_brake = Trajectory(N_JOINTS), Trajectory(N_JOINTS)
        self._stop = Trajectory(N_JOINTS)
        self._retry = Trajectory(N_JOINTS)
        self._long_plan_s = LONG_PLAN_CYCLES * config.dt
        self._guard = (
            None
            if config.keepout is None
            else PlanGuard(
                KeepOut(config.keepout),
                acceleration_bound=self._limits.acceleration,
                check_interval=config.check_interval,
            )
        )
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
        self, position: np.ndarray, *, now_ns: int, velocity: np.ndarray | None = None
    ) -> None:
        """Start from a measured state (start-up, re-homing); forgets sequence numbers.

        An arm at rest is held where it is. An arm still moving (a driver restarted while
        the arm coasts on its last setpoint) is caught: braked from its measured velocity
        to a standstill within the limits, then held — starting it at rest instead would
        leave the arm running past the setpoint into a tracking-error fault.

        position: joint positions [rad], (7,), finite.
        now_ns: current time [ns].
        velocity: measured joint velocities [rad/s], (7,), finite; None: at rest.
        """
        q = np.asarray(position, dtype=float)
        if q.shape != (N_JOINTS,) or not np.isfinite(q).all():
            raise SafetyConfigError(f"position must be 7 finite numbers [rad], got {position!r}")
        qd = np.zeros(N_JOINTS) if velocity is None else np.asarray(velocity, dtype=float)
        if qd.shape != (N_JOINTS,) or not np.isfinite(qd).all():
            raise SafetyConfigError(f"velocity must be 7 finite numbers [rad/s], got {velocity!r}")
        self._p = q.tolist()
        self._v = [0.0] * N_JOINTS
        self._a = [0.0] * N_JOINTS
        self._hold = self._p
        self._segment = _Segment.HOLD
        self._t = 0.0
        self._approach_duration = 0.0
        self._brake_duration = 0.0
        self._last_seq = -1
        self._last_fresh_ns = now_ns
        self._mode = FilterMode.ESTOP if self._estop_latched else FilterMode.HOLD
        if float(np.max(np.abs(qd))) < MOVING_SPEED:
            return
        brake = self._stop_input
        brake.current_position, brake.current_velocity = self._p, qd.tolist()
        brake.current_acceleration = self._a
        try:
            self._otg.calculate(brake, self._stop)
        except RuckigError:
            self.counters["stop_errors"] += 1  # no brake from this state: hold it
            return
        self._v = qd.tolist()
        self._segment = _Segment.STOP
        if not self._estop_latched:
            self._mode = FilterMode.STOPPING

    @property
    def position(self) -> np.ndarray:
        """The position last sent (where the filter's plans start) [rad], (7,)."""
        return np.array(self._p)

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
        if self._mode is FilterMode.ESTOP:
            self._mode = FilterMode.STOPPING if self._segment is _Segment.STOP else FilterMode.HOLD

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
        if self._estop_latched and self._mode is not FilterMode.ESTOP:
            self.counters["estops"] += 1
            self._begin_stop(FilterMode.ESTOP)
        elif self._mode is FilterMode.TRACKING and now_ns - self._last_fresh_ns > self._watchdog_ns:
            self.counters["watchdog_stops"] += 1
            self._begin_stop(FilterMode.STOPPING)
        self._advance()
        self.counters["steps"] += 1
        setpoint = ArmSetpoint(np.array(self._p), np.array(self._v), np.array(self._a))
        self.last_calc_ns = time.perf_counter_ns() - start
        accepted = command is not None and rejection is None
        return FilterStep(setpoint, self._mode, accepted, rejection, self.last_calc_ns)

    def _validated(self, command: JointTarget, now_ns: int) -> tuple[list, list, list]:
        """The command's target as three lists of 7 floats, or CommandRejected. Plain Python
        on 7 numbers: cheaper here than a dozen small numpy calls."""
        p = _seven_floats("position", command.position)
        v = _seven_floats("velocity", command.velocity)
        a = (
            [0.0] * N_JOINTS
            if command.acceleration is None
            else _seven_floats("acceleration", command.acceleration)
        )
        # One sum is finite when every term is (a finite sum that overflowed gets the full test).
        if not math.isfinite(sum(p) + sum(v) + sum(a)) and not all(
            map(math.isfinite, (*p, *v, *a))
        ):
            raise CommandRejected(
                "non_finite", "position, velocity and acceleration must be finite"
            )
        age = now_ns - command.stamp_ns
        if age > self._max_age_ns:
            raise CommandRejected(
                "stale",
                f"stamp is {age * 1e-6:.1f} ms old; max_age is {self._max_age_ns * 1e-6:.1f} ms",
            )
        if -age > self._future_ns:
            raise CommandRejected(
                "future_stamp",
                f"stamp is {-age * 1e-6:.1f} ms in the future; tolerance is {self._future_ns * 1e-6:.1f} ms",
            )
        if command.seq <= self._last_seq:
            raise CommandRejected("out_of_order", f"seq {command.seq} <= last seq {self._last_seq}")
        self._last_seq = command.seq
        if self._estop_latched:
            raise CommandRejected("estop", "the e-stop is latched; reset it first")
        # The common case in C-level loops: positions in range and, as a bound of the exact
        # test below, |v| + a²/(2j) within the velocity limit for every joint.
        lim = self.config.limits
        le, mul = operator.le, operator.mul
        if (
            all(map(le, lim.position_min, p))
            and all(map(le, p, lim.position_max))
            and all(map(le, map(abs, a), lim.acceleration))
            and all(
                map(
                    le,
                    map(
                        operator.add, map(abs, v), map(mul, map(mul, a, a), self._half_inverse_jerk)
                    ),
                    lim.velocity,
                )
            )
        ):
            return p, v, a
        for j in range(N_JOINTS):
            if not lim.position_min[j] <= p[j] <= lim.position_max[j]:
                raise CommandRejected(
                    "out_of_range",
                    f"joint {j} target position {p[j]:.4f} outside [{lim.position_min[j]:.4f}, "
                    f"{lim.position_max[j]:.4f}] rad",
                )
            # Releasing an acceleration that pushes the speed up adds a²/(2 j) before braking.
            peak = abs(v[j]) + (
                a[j] * a[j] * self._half_inverse_jerk[j] if v[j] * a[j] >= 0.0 else 0.0
            )
            if peak > lim.velocity[j] or abs(a[j]) > lim.acceleration[j]:
                raise CommandRejected(
                    "out_of_range",
                    f"joint {j} target velocity {v[j]:.3f} rad/s (peak {peak:.3f} with its acceleration "
                    f"{a[j]:.3f}) or acceleration above the limits {lim.velocity[j]} rad/s, "
                    f"{lim.acceleration[j]} rad/s²",
                )
        return p, v, a

    def _accept(self, command: JointTarget, now_ns: int) -> None:
        p, v, a = self._validated(command, now_ns)
        inp = self._approach_input
        inp.current_position, inp.current_velocity, inp.current_acceleration = (
            self._p,
            self._v,
            self._a,
        )
        inp.target_position, inp.target_velocity, inp.target_acceleration = p, v, a
        brake = self._stop_input
        brake.current_position, brake.current_velocity, brake.current_acceleration = p, v, a
        try:
            self._otg.calculate(inp, self._candidate)
            if self._candidate.duration > self._long_plan_s:
                self._unsynchronized_retry(inp)
            self._otg.calculate(brake, self._candidate_brake)
        except RuckigError as err:
            raise CommandRejected("infeasible", f"Ruckig: {str(err).strip()}") from err
        low, high = _extrema(self._candidate, p)
        brake_low, brake_high = _extrema(self._candidate_brake, p)
        lim = self.config.limits
        le, range_min, range_max = operator.le, lim.position_min, lim.position_max
        if not (
            all(map(le, range_min, low))
            and all(map(le, range_min, brake_low))
            and all(map(le, high, range_max))
            and all(map(le, brake_high, range_max))
        ):
            j = next(
                j
                for j in range(N_JOINTS)
                if min(low[j], brake_low[j]) < range_min[j]
                or max(high[j], brake_high[j]) > range_max[j]
            )
            raise CommandRejected(
                "overshoot",
                f"joint {j} would leave its range on the way to the target or braking after it",
            )
        if self._guard is not None:
            violation = self._guard.check(
                self._candidate,
                low,
                high,
                self._candidate_brake if self.config.check_brake else None,
            )
            if violation is not None:
                raise CommandRejected(
                    "keep_out",
                    f"{violation.link} would enter {violation.zone} (clearance {violation.clearance:+.3f} m)",
                )
        self._approach, self._candidate = self._candidate, self._approach
        self._brake, self._candidate_brake = self._candidate_brake, self._brake
        self._approach_duration = self._approach.duration
        self._brake_duration = self._brake.duration
        self._segment = _Segment.PLAN
        self._t = 0.0
        self._mode = FilterMode.TRACKING
        self._last_fresh_ns = now_ns
        self.counters["accepted"] += 1

    def _unsynchronized_retry(self, inp: InputParameter) -> None:
        """A streamed target a cycle ahead can make the time-synchronised plan far longer
        than the slowest joint needs (near the acceleration limits, synchronising the
        joints' profiles can take half a second), so the arm drifts from the stream: plan
        each joint on its own instead and keep whichever plan ends sooner."""
        self.counters["unsynchronized"] += 1
        inp.synchronization = Synchronization.No
        try:
            self._otg.calculate(inp, self._retry)
        finally:
            inp.synchronization = Synchronization.Time
        if self._retry.duration < self._candidate.duration:
            self._candidate, self._retry = self._retry, self._candidate

    def _begin_stop(self, mode: FilterMode) -> None:
        self._mode = mode
        if self._segment is _Segment.HOLD or (not any(self._v) and not any(self._a)):
            self._segment = _Segment.HOLD
            self._hold = self._p
            return
        if self._segment is _Segment.PLAN and self._t >= self._approach_duration:
            return  # already in the plan's own (checked) brake
        inp = self._stop_input
        inp.current_position, inp.current_velocity, inp.current_acceleration = (
            self._p,
            self._v,
            self._a,
        )
        try:
            self._otg.calculate(inp, self._stop)
        except RuckigError:
            # No emergency brake from this state: the active plan itself ends in a checked brake.
            self.counters["stop_errors"] += 1
            return
        self._segment = _Segment.STOP
        self._t = 0.0

    def _advance(self) -> None:
        if self._segment is _Segment.HOLD:
            return
        self._t += self._dt
        if self._segment is _Segment.STOP:
            if self._t < self._stop.duration:
                self._p, self._v, self._a = self._stop.at_time(self._t)
                return
            self._hold = self._stop.at_time(self._stop.duration)[0]
        elif self._t <= self._approach_duration:
            self._p, self._v, self._a = self._approach.at_time(self._t)
            return
        elif self._t - self._approach_duration < self._brake_duration:
            self._p, self._v, self._a = self._brake.at_time(self._t - self._approach_duration)
            return
        else:
            self._hold = self._brake.at_time(self._brake_duration)[0]
        self._segment = _Segment.HOLD
        self._p, self._v, self._a = self._hold, [0.0] * N_JOINTS, [0.0] * N_JOINTS
        if self._mode in (FilterMode.TRACKING, FilterMode.STOPPING):
            self._mode = FilterMode.HOLD
