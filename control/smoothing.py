"""Ruckig online trajectory generation for the hitting controller.

Three moves, all within the WAM's joint limits (jerk-limited, time-optimal):

- :meth:`Smoother.plan` — the whole trajectory from the current state to a target state
  (joining into a ProMP's start state, retracting to rest), computed once, sampled later;
- :meth:`Smoother.step` — one control cycle streaming towards a new target (a reference
  trajectory point by point: target = reference position, velocity and acceleration);
- :meth:`Smoother.stream` — :meth:`step` over a whole reference, for tests and the
  in-process learning mode.

Every call reports its calculation time. By default the smoother uses limits 5 % inside the
driver's (:meth:`JointLimits.wam` with ``scale=0.95``) so what it produces is never refused
by the driver's safety filter for exceeding them.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
from ruckig import (
    ControlInterface,
    InputParameter,
    OutputParameter,
    Result,
    Ruckig,
    RuckigError,
    Trajectory,
)

from birdie.control.errors import ControlError
from birdie.drivers.wam.limits import N_JOINTS, JointLimits


class SmoothingError(ControlError):
    """The smoother was configured or called with invalid arguments, or Ruckig refused them."""


class MotionState(NamedTuple):
    """Joint state: position [rad], velocity [rad/s], acceleration [rad/s²], each (7,)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class SmoothingStep(NamedTuple):
    """One streamed cycle: the new state, whether the target was reached, whether Ruckig
    failed and the cycle braked instead (``fallback``), and the calculation time [ns]."""

    state: MotionState
    reached: bool
    fallback: bool
    calc_ns: int


class StreamResult(NamedTuple):
    """A streamed reference: states (n, 7) each, the cycles that fell back to braking (n,)
    and the calculation time of each cycle [ns], (n,)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    fallback: np.ndarray
    calc_ns: np.ndarray


class Plan:
    """A whole Ruckig trajectory from a state to a target state.

    duration: [s]; calc_ns: time Ruckig took to compute it [ns].
    """

    def __init__(self, trajectory: Trajectory, calc_ns: int) -> None:
        self._trajectory = trajectory
        self.duration: float = trajectory.duration
        self.calc_ns = calc_ns

    def sample(self, times: np.ndarray) -> MotionState:
        """States at times [s] from the plan's start, (m,) → each (m, 7); times past the end
        give the final state (the target)."""
        times = np.clip(np.asarray(times, dtype=float).reshape(-1), 0.0, self.duration)
        out = np.empty((3, len(times), N_JOINTS))
        for i, t in enumerate(times):
            out[:, i] = self._trajectory.at_time(float(t))
        return MotionState(out[0], out[1], out[2])

    def on_grid(self, dt: float) -> MotionState:
        """States every ``dt`` seconds from ``dt`` on, then the end itself (so the last interval
        may be shorter than ``dt``; stream with :meth:`Smoother.step` for a uniform grid)."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise SmoothingError(f"`dt` must be > 0 [s], got {dt}")
        n = max(1, math.ceil(self.duration / dt - 1e-9))
        return self.sample(np.minimum(dt * np.arange(1, n + 1), self.duration))


def _vector(name: str, value: np.ndarray | None) -> list[float]:
    if value is None:
        return [0.0] * N_JOINTS
    array = np.asarray(value, dtype=float)
    if array.shape != (N_JOINTS,) or not np.isfinite(array).all():
        raise SmoothingError(f"`{name}` must be 7 finite numbers, got {value!r}")
    return array.tolist()


class Smoother:
    """Jerk-limited trajectory generation for the controller, one instance per arm.

    initial: the arm's state to start from.
    limits: joint limits to obey (default: the WAM's, scaled by 0.95).
    dt: control period [s], > 0.
    """

    def __init__(
        self, initial: MotionState, *, limits: JointLimits | None = None, dt: float = 0.002
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise SmoothingError(f"`dt` must be > 0 [s], got {dt}")
        self.limits = JointLimits.wam(scale=0.95) if limits is None else limits
        self.dt = dt
        self._otg = Ruckig(N_JOINTS, dt)
        self._input = InputParameter(N_JOINTS)
        self._brake = InputParameter(N_JOINTS)
        self._output = OutputParameter(N_JOINTS)
        for inp in (self._input, self._brake):
            inp.max_velocity = list(self.limits.velocity)
            inp.max_acceleration = list(self.limits.acceleration)
            inp.max_jerk = list(self.limits.jerk)
        self._brake.control_interface = ControlInterface.Velocity
        self._brake.target_velocity = [0.0] * N_JOINTS
        self._brake.target_acceleration = [0.0] * N_JOINTS
        self.fallbacks = 0
        self.reset(initial)

    def reset(self, state: MotionState) -> None:
        """Continue from a given (measured) state."""
        self._input.current_position = _vector("position", state.position)
        self._input.current_velocity = _vector("velocity", state.velocity)
        self._input.current_acceleration = _vector("acceleration", state.acceleration)

    @property
    def state(self) -> MotionState:
        """The current state (after the last :meth:`step`, or as last reset)."""
        inp = self._input
        return MotionState(
            np.array(inp.current_position),
            np.array(inp.current_velocity),
            np.array(inp.current_acceleration),
        )

    def _set_target(
        self, position: np.ndarray, velocity: np.ndarray | None, acceleration: np.ndarray | None
    ) -> None:
        target = _vector("target position", position)
        lo, hi = self.limits.position_min, self.limits.position_max
        if any(not lo[j] <= target[j] <= hi[j] for j in range(N_JOINTS)):
            raise SmoothingError(f"target position {target} outside the joint range [{lo}, {hi}]")
        self._input.target_position = target
        self._input.target_velocity = _vector("target velocity", velocity)
        self._input.target_acceleration = _vector("target acceleration", acceleration)

    def plan(
        self,
        position: np.ndarray,
        velocity: np.ndarray | None = None,
        acceleration: np.ndarray | None = None,
    ) -> Plan:
        """The time-optimal trajectory from the current state to a target state (joining a
        ProMP's start: its position and velocity; retracting: a rest position). Does not move
        the smoother's state; stream or sample the plan.

        position: target [rad], (7,). velocity: [rad/s], (7,), default 0.
        acceleration: [rad/s²], (7,), default 0.
        """
        self._set_target(position, velocity, acceleration)
        self._input.minimum_duration = None
        trajectory = Trajectory(N_JOINTS)
        start = time.perf_counter_ns()
        try:
            self._otg.calculate(self._input, trajectory)
        except RuckigError as err:
            raise SmoothingError(f"Ruckig found no trajectory: {str(err).strip()}") from err
        return Plan(trajectory, time.perf_counter_ns() - start)

    def step(
        self,
        position: np.ndarray,
        velocity: np.ndarray | None = None,
        acceleration: np.ndarray | None = None,
    ) -> SmoothingStep:
        """Advance one cycle towards a target (usually the next reference point).

        When Ruckig raises on a state it produced itself (seen near the velocity limit with a
        new target every cycle), this cycle brakes through the velocity interface instead and
        ``fallback`` is set; the next cycle streams again.
        """
        self._set_target(position, velocity, acceleration)
        # Reach a target one cycle away exactly at the next cycle, not earlier (then drift on).
        self._input.minimum_duration = self.dt
        start = time.perf_counter_ns()
        fallback = False
        try:
            result = self._otg.update(self._input, self._output)
        except RuckigError:
            fallback = True
            self.fallbacks += 1
            brake = self._brake
            brake.current_position = self._input.current_position
            brake.current_velocity = self._input.current_velocity
            brake.current_acceleration = self._input.current_acceleration
            result = self._otg.update(brake, self._output)
        self._output.pass_to_input(self._input)
        calc_ns = time.perf_counter_ns() - start
        out = self._output
        state = MotionState(
            np.array(out.new_position), np.array(out.new_velocity), np.array(out.new_acceleration)
        )
        return SmoothingStep(state, result == Result.Finished and not fallback, fallback, calc_ns)

    def stream(
        self,
        positions: np.ndarray,
        velocities: np.ndarray,
        accelerations: np.ndarray | None = None,
    ) -> StreamResult:
        """Stream a reference point by point, one :meth:`step` per row.

        positions, velocities (and optionally accelerations): the reference, (n, 7) each.
        """
        positions = np.asarray(positions, dtype=float)
        velocities = np.asarray(velocities, dtype=float)
        if (
            positions.ndim != 2
            or positions.shape[1] != N_JOINTS
            or velocities.shape != positions.shape
        ):
            raise SmoothingError(
                f"reference positions and velocities must both be (n, 7), got {positions.shape} and {velocities.shape}"
            )
        if accelerations is not None and np.shape(accelerations) != positions.shape:
            raise SmoothingError(
                f"reference accelerations must be {positions.shape}, got {np.shape(accelerations)}"
            )
        n = len(positions)
        out = np.empty((3, n, N_JOINTS))
        fallback = np.zeros(n, dtype=bool)
        calc = np.empty(n, dtype=np.int64)
        for i in range(n):
            step = self.step(
                positions[i], velocities[i], None if accelerations is None else accelerations[i]
            )
            out[:, i] = step.state
            fallback[i] = step.fallback
            calc[i] = step.calc_ns
        return StreamResult(out[0], out[1], out[2], fallback, calc)
