"""The checks a joint command must pass before the WAM safety filter follows it.

Each check raises :class:`~birdie.drivers.wam.errors.CommandRejected` with its reason code
(:data:`birdie.drivers.wam.safety.REJECTION_REASONS`): first the command itself
(:meth:`CommandCheck.validated`: its fields' size and finiteness, its stamp, its sequence
number, the e-stop latch, the target's range and velocity), then, once Ruckig has planned the
approach to it and the brake after it, that plan (:meth:`CommandCheck.check_plan`: every joint
stays inside its range over the whole plan, by Ruckig's exact extrema, and the racket and the
links stay out of the keep-out zones). Ruckig's own refusal ("infeasible") is the filter's.

Plain Python on 7 numbers throughout: each check runs once per 2 ms cycle, and at this size
it is cheaper than a dozen small numpy calls.
"""

from __future__ import annotations

import math
import operator
from typing import TYPE_CHECKING

import numpy as np

from birdie.drivers.wam.errors import CommandRejected
from birdie.drivers.wam.limits import N_JOINTS, JointLimits

if TYPE_CHECKING:
    from ruckig import Trajectory

    from birdie.drivers.wam.plan_guard import PlanGuard
    from birdie.drivers.wam.safety import JointTarget

_SEVEN, _FLOAT, _ARRAY = (N_JOINTS,), np.dtype(np.float64), np.ndarray
_BOUND_MIN, _BOUND_MAX = operator.attrgetter("min"), operator.attrgetter("max")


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


class CommandCheck:
    """Every check of a command and of the plan to it, with the sequence number last seen.

    limits: joint limits the sent stream obeys.
    max_age: oldest command stamp accepted, relative to now [s], > 0.
    future_tolerance: how far a stamp may lie in the future [s], >= 0.
    guard: the keep-out guard; None skips the keep-out check.
    check_brake: keep-out-check each plan's brake too, not only its approach.
    (The filter's :class:`~birdie.drivers.wam.safety.SafetyConfig` validates these.)
    """

    def __init__(
        self,
        limits: JointLimits,
        *,
        max_age: float,
        future_tolerance: float,
        guard: PlanGuard | None,
        check_brake: bool,
    ) -> None:
        self.limits = limits
        self._half_inverse_jerk = [0.5 / j for j in limits.jerk]
        # Bounds on the 21 numbers of a target (position, velocity, acceleration) that imply
        # every range test of `_within_limits`: |a| <= a_max and |v| <= v_max − a_max²/(2 j),
        # less 1e-9 v_max so that the exact test's rounding cannot fail what this passed.
        speed = [
            v - a * a * h - 1e-9 * v
            for v, a, h in zip(
                limits.velocity, limits.acceleration, self._half_inverse_jerk, strict=True
            )
        ]
        self._state_min = [
            *limits.position_min,
            *(-s for s in speed),
            *(-a for a in limits.acceleration),
        ]
        self._state_max = [*limits.position_max, *speed, *limits.acceleration]
        self._max_age_ns = round(max_age * 1e9)
        self._future_ns = round(future_tolerance * 1e9)
        self._guard = guard
        self._check_brake = check_brake
        self._last_seq = -1

    def forget_sequence(self) -> None:
        """Accept any sequence number >= 0 next (start-up, re-homing)."""
        self._last_seq = -1

    def validated(
        self, command: JointTarget, now_ns: int, estop_latched: bool
    ) -> tuple[list, list, list]:
        """The command's target position, velocity and acceleration as lists of 7 floats, or
        CommandRejected. A command that passes the sequence check is recorded as the last
        seen, whatever the later checks say.

        command: the command. now_ns: current time on its clock [ns].
        estop_latched: the filter's e-stop is latched (the command is refused).
        """
        position, velocity, acceleration = command.position, command.velocity, command.acceleration
        if (  # the common case, float64 arrays (7,), without a call per field
            type(position) is _ARRAY
            and type(velocity) is _ARRAY
            and position.dtype is _FLOAT
            and velocity.dtype is _FLOAT
            and position.shape == _SEVEN
            and velocity.shape == _SEVEN
        ):
            p, v = position.tolist(), velocity.tolist()
        else:
            p = _seven_floats("position", position)
            v = _seven_floats("velocity", velocity)
        if acceleration is None:
            a = [0.0] * N_JOINTS
        elif (
            type(acceleration) is _ARRAY
            and acceleration.dtype is _FLOAT
            and acceleration.shape == _SEVEN
        ):
            a = acceleration.tolist()
        else:
            a = _seven_floats("acceleration", acceleration)
        state = p + v + a
        # One sum is finite when every term is (a finite sum that overflowed gets the full test).
        if not math.isfinite(sum(state)) and not all(map(math.isfinite, state)):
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
        if estop_latched:
            raise CommandRejected("estop", "the e-stop is latched; reset it first")
        # The common case in two C-level loops over the 21 numbers (see `__init__`).
        le = operator.le
        if all(map(le, self._state_min, state)) and all(map(le, state, self._state_max)):
            return p, v, a
        self._within_limits(p, v, a)
        return p, v, a

    def _within_limits(self, p: list[float], v: list[float], a: list[float]) -> None:
        """CommandRejected("out_of_range") unless every target position is in its range and
        every target velocity, with the speed its acceleration adds before it can brake, and
        acceleration are within the limits."""
        # As a bound of the exact test below, in C-level loops: |v| + a²/(2j) within the
        # velocity limit for every joint.
        lim = self.limits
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
            return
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

    def check_plan(self, approach: Trajectory, brake: Trajectory, target: list[float]) -> None:
        """CommandRejected("overshoot") when a joint would leave its range on the approach or
        the brake after it, CommandRejected("keep_out") when the approach (and with
        ``check_brake`` the brake) would enter a keep-out zone; else None.

        approach: Ruckig trajectory from the state last sent to the target.
        brake: Ruckig trajectory from the target state to a standstill.
        target: the target position [rad], 7 floats (where both trajectories meet).
        """
        # Ruckig 0.19's bounds of a zero-duration trajectory include 0 whatever the position,
        # so that case is the target itself (written out twice: no helper call per cycle).
        if approach.duration > 0.0:
            bounds = approach.position_extrema
            low, high = list(map(_BOUND_MIN, bounds)), list(map(_BOUND_MAX, bounds))
        else:
            low = high = target
        if brake.duration > 0.0:
            bounds = brake.position_extrema
            brake_low, brake_high = list(map(_BOUND_MIN, bounds)), list(map(_BOUND_MAX, bounds))
        else:
            brake_low = brake_high = target
        lim = self.limits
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
            violation = self._guard.check(approach, low, high, brake if self._check_brake else None)
            if violation is not None:
                raise CommandRejected(
                    "keep_out",
                    f"{violation.link} would enter {violation.zone} (clearance {violation.clearance:+.3f} m)",
                )
