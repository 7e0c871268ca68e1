"""The WAM driver's state machine: what the driver lets through to the safety filter.

States and transitions (one :meth:`DriverStateMachine.cycle` per control cycle)::

    DISABLED --enable()--> HOMING --home reached--> READY --command accepted--> STREAMING
                                                           HOLD <--watchdog / plan ended--+
                                                           HOLD --command accepted--> STREAMING
    any state but DISABLED --tracking error | backend error | e-stop--> FAULT
    FAULT --reset() at a standstill--> HOMING

- **DISABLED**: constructed, nothing sent. :meth:`~DriverStateMachine.enable` starts the
  filter holding the *measured* position (no jump to a stale setpoint) and records the
  driver's start: a command stamped before it is ignored (counted ``before_start``), so a
  restarted driver never resumes a trajectory streamed to its previous life.
- **HOMING**: an arm still moving is braked to rest first. Then the home pose — or, when
  the straight way there would cross a keep-out margin, a waypoint and then home
  (:mod:`birdie.drivers.wam.homing`, counted ``homing_waypoints``) — is fed to the filter
  every cycle, so the arm moves there within the joint limits and keep-out zones (and the
  watchdog, which needs a fresh command every ``watchdog_timeout``, stays quiet). External
  commands are ignored (``ignored_homing``). Reached when the setpoint is at home and at
  rest (to 1e-6) and the measured position is within ``home_tolerance``; the filter is then
  reset at home so its sequence numbers are the commander's from then on. No clear route,
  a refused target or ``homing_timeout_s`` is a fault.
- **READY**: holding home, waiting for the first command.
- **STREAMING**: the filter is tracking accepted commands.
- **HOLD**: the filter braked (watchdog: no fresh command for ``watchdog_timeout``) or its
  plan ended; it holds still until the next accepted command.
- In READY and HOLD a stream must start where the arm is held: a command further than
  ``start_tolerance`` from the held setpoint on any joint is refused (``start_too_far``)
  and not given to the filter (a malformed or out-of-range one goes to the filter, which
  names what is wrong with it). The filter would reach it within the joint limits, but all
  joints at their limits at once ask more torque than the arm has; and a commander that
  streams a plan made while the driver was down or holding — a restarted driver, say — is
  streaming a trajectory for an arm that is elsewhere. A commander that plans from the
  measured joint state starts within a cycle's motion of it.
- **FAULT**: |q_measured − q_sent| above ``tracking_error_bound`` for
  ``tracking_error_cycles`` cycles in a row, a backend error, or an e-stop. The filter's
  e-stop brakes the setpoint to a standstill within the limits and holds it; commands are
  rejected (reason ``estop``). Latched until :meth:`~DriverStateMachine.reset`, which
  restarts from the measured position through HOMING and, like a start, ignores commands
  stamped before it.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from birdie.drivers.wam.backend import ArmReading, ArmSetpoint
from birdie.drivers.wam.errors import WamError
from birdie.drivers.wam.homing import homing_route
from birdie.drivers.wam.limits import N_JOINTS, JointLimits
from birdie.drivers.wam.safety import (
    FilterMode,
    FilterStep,
    JointTarget,
    SafetyConfig,
    SafetyFilter,
)

#: Default home pose [rad]: the racket hanging in front of the robot, ready for a stroke
#: (the same pose the rig resets its arm to, so a rig run starts at home).
DEFAULT_HOME = (0.0, -0.25, 0.0, 1.9, 0.0, 0.8, 0.0)

#: Setpoint position error [rad], velocity [rad/s] and acceleration [rad/s²] below which
#: homing has arrived (the filter is then reset exactly at rest).
_AT_REST = 1e-6


#: Reasons the state machine itself refuses a command (counters of the same name).
REFUSALS = ("start_too_far",)


class StateMachineError(WamError):
    """The state machine was configured or driven wrongly (bad config, cycle before enable)."""


class DriverState(enum.Enum):
    """The driver's states (the ``DriverState`` enum of ``birdie.proto`` without RUNNING)."""

    DISABLED = "disabled"
    HOMING = "homing"
    READY = "ready"
    STREAMING = "streaming"
    HOLD = "hold"
    FAULT = "fault"


@dataclass(frozen=True, kw_only=True)
class StateMachineConfig:
    """How the driver homes and when it faults.

    home_position: home pose [rad], (7,), inside the filter's joint limits.
    home_tolerance: measured position within this of home on every joint to be READY [rad], > 0.
    homing_timeout_s: longest homing [s], > 0.
    tracking_error_bound: largest |q_measured − q_sent| on any joint before it counts [rad], > 0.
    tracking_error_cycles: consecutive cycles above the bound that make a fault, >= 1.
    start_tolerance: in READY and HOLD, the largest distance on any joint between a command's
        position and the held setpoint that may start a stream [rad], > 0.
    """

    home_position: tuple[float, ...] = DEFAULT_HOME
    home_tolerance: float = 0.02
    homing_timeout_s: float = 30.0
    tracking_error_bound: float = 0.2
    tracking_error_cycles: int = 25
    start_tolerance: float = 0.1

    def __post_init__(self) -> None:
        home = tuple(float(v) for v in self.home_position)
        if len(home) != N_JOINTS or not all(map(math.isfinite, home)):
            raise StateMachineError(
                f"`home_position` must be {N_JOINTS} finite angles [rad], "
                f"got {self.home_position!r}"
            )
        object.__setattr__(self, "home_position", home)
        for name in (
            "home_tolerance", "homing_timeout_s", "tracking_error_bound", "start_tolerance",
        ):  # fmt: skip
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise StateMachineError(f"`{name}` must be finite and > 0, got {value}")
        cycles = self.tracking_error_cycles
        if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
            raise StateMachineError(
                f"`tracking_error_cycles` must be an integer >= 1, got {cycles!r}"
            )


def check_home(home: tuple[float, ...], limits: JointLimits) -> None:
    """Raise :class:`StateMachineError` naming the joints of ``home`` [rad] outside ``limits``."""
    outside = [
        j
        for j in range(N_JOINTS)
        if not limits.position_min[j] <= home[j] <= limits.position_max[j]
    ]
    if outside:
        raise StateMachineError(f"`home_position` joints {outside} are outside the joint limits")


class Cycle(NamedTuple):
    """One control cycle's outcome.

    setpoint: what to send to the arm. state: the state after the cycle.
    step: the safety filter's result (its rejection reason, mode, calc time).
    forwarded: the command given to the filter this cycle (the home pose while homing), or None.
    tracking_error: max |q_measured − q_sent previously| over the joints [rad] (0 without a
        reading).
    """

    setpoint: ArmSetpoint
    state: DriverState
    step: FilterStep
    forwarded: JointTarget | None
    tracking_error: float


class DriverStateMachine:
    """The driver's states around one :class:`SafetyFilter` (see the module docstring).

    safety: the filter's configuration (limits, watchdog, command age, keep-out).
    config: homing and fault settings.

    ``faults`` maps a fault's kind (``tracking_error``, ``backend``, ``estop``, ``homing``)
    to its message while in FAULT; ``counters`` counts ignored and refused commands and
    faults; ``last_rejection`` / ``last_rejection_message`` say why the last refused command
    was refused, by the filter (:data:`~birdie.drivers.wam.safety.REJECTION_REASONS`) or by
    this machine (:data:`REFUSALS`).
    """

    def __init__(
        self, safety: SafetyConfig, config: StateMachineConfig = StateMachineConfig()
    ) -> None:
        self.config = config
        check_home(config.home_position, safety.limits)
        self._home = np.array(config.home_position)
        self.filter = SafetyFilter(self._home, safety)
        self.state = DriverState.DISABLED
        self.faults: dict[str, str] = {}
        self.counters = dict.fromkeys(
            (
                "before_start",
                "ignored_homing",
                *REFUSALS,
                "faults",
                "tracking_error_max_mrad",
                "homings",
                "homing_waypoints",
            ),
            0,
        )
        self.start_ns = 0
        self._zero = np.zeros(N_JOINTS)
        self._homing_seq = 0
        self._homing_start_ns = 0
        self._route: list[np.ndarray] | None = None
        self._over_bound = 0
        self._last_sent: np.ndarray | None = None
        self._moving = False
        self.last_rejection: str | None = None
        self.last_rejection_message = ""

    # --- transitions from outside ---
    def enable(self, reading: ArmReading, now_ns: int) -> None:
        """DISABLED → HOMING: hold the measured position, then home; ``now_ns`` is the start."""
        if self.state is not DriverState.DISABLED:
            raise StateMachineError(f"enable() needs the DISABLED state, not {self.state.value}")
        self._begin_homing(reading, now_ns)

    def estop(self) -> None:
        """Latch the e-stop: FAULT, brake to a standstill and hold until :meth:`reset`."""
        self._fault("estop", "e-stop requested")

    def backend_failed(self, message: str) -> None:
        """The backend could not be read or commanded: FAULT with ``message``."""
        self._fault("backend", message)

    def reset(self, reading: ArmReading, now_ns: int) -> bool:
        """FAULT → HOMING once the setpoint is at a standstill; False (nothing done) otherwise.

        Restarts from the measured position, so the commands stamped before ``now_ns`` are
        ignored like at a start.
        """
        if self.state is not DriverState.FAULT or self.filter.mode is not FilterMode.ESTOP:
            return False
        if self._moving:
            return False
        self.filter.reset_estop()
        self.faults.clear()
        self._begin_homing(reading, now_ns)
        return True

    # --- the cycle ---
    def cycle(self, now_ns: int, reading: ArmReading | None, command: JointTarget | None) -> Cycle:
        """Advance one control cycle.

        now_ns: current time on the commands' clock [ns].
        reading: this cycle's measurement (None when the backend could not be read).
        command: the newest command received since the last cycle, if any.
        """
        if self.state is DriverState.DISABLED:
            raise StateMachineError("cycle() before enable(): the driver is DISABLED")
        error = self._check_tracking(reading)
        forwarded = None
        if self.state is DriverState.HOMING:
            if command is not None:
                self.counters["ignored_homing"] += 1
            forwarded = self._homing_target(now_ns)
        elif command is not None:
            if command.stamp_ns < self.start_ns:
                self.counters["before_start"] += 1
            elif not self._starts_too_far(command):
                forwarded = command
        step = self.filter.step(now_ns, forwarded)
        if step.rejection is not None:
            self.last_rejection = step.rejection
            self.last_rejection_message = self.filter.last_rejection_message
        self._transition(step, reading, now_ns)
        self._last_sent = step.setpoint.position
        self._moving = float(np.max(np.abs(step.setpoint.velocity))) >= _AT_REST
        return Cycle(step.setpoint, self.state, step, forwarded, error)

    def _starts_too_far(self, command: JointTarget) -> bool:
        """In READY or HOLD: refuse (count, record) a command too far from the held setpoint."""
        if self.state not in (DriverState.READY, DriverState.HOLD):
            return False
        try:
            position = np.asarray(command.position, dtype=float)
        except (TypeError, ValueError):
            return False  # malformed: the filter rejects it with its reason
        if position.shape != (N_JOINTS,):
            return False  # wrong size: the filter names it
        distance = np.abs(position - self.filter.position)
        joint = int(np.argmax(distance))
        gap = float(distance[joint])
        if not gap > self.config.start_tolerance:
            return False  # the common case (and NaN, which the filter names)
        limits = self.filter.config.limits
        if not (
            np.all(position >= limits.position_min) and np.all(position <= limits.position_max)
        ):
            return False  # not finite or out of range: the filter names it
        self.counters["start_too_far"] += 1
        self.last_rejection = "start_too_far"
        self.last_rejection_message = (
            f"start_too_far: a stream must start at the held arm, but joint {joint} of the "
            f"command is {gap:.3f} rad from it (start_tolerance {self.config.start_tolerance} "
            "rad); plan from the measured joint state"
        )
        return True

    def _transition(self, step: FilterStep, reading: ArmReading | None, now_ns: int) -> None:
        state = self.state
        if state is DriverState.HOMING:
            if step.rejection is not None:
                self._fault("homing", f"home pose refused: {self.filter.last_rejection_message}")
            elif (
                self._route and len(self._route) > 1 and _at_rest_at(step.setpoint, self._route[0])
            ):
                self._route.pop(0)
            elif self._home_reached(step.setpoint, reading):
                self.filter.reset(self._home, now_ns=now_ns)
                self.state = DriverState.READY
            elif now_ns - self._homing_start_ns > self.config.homing_timeout_s * 1e9:
                self._fault(
                    "homing",
                    f"home not reached within {self.config.homing_timeout_s} s (homing_timeout_s)",
                )
        elif state in (DriverState.READY, DriverState.HOLD):
            if step.accepted:
                self.state = DriverState.STREAMING
        elif state is DriverState.STREAMING and step.mode in (FilterMode.HOLD, FilterMode.STOPPING):
            self.state = DriverState.HOLD

    def _homing_target(self, now_ns: int) -> JointTarget | None:
        """This cycle's homing target: none while a coasting arm is braked (the route
        starts where it comes to rest), then the route's next target."""
        if self._route is None:
            if self.filter.mode is FilterMode.STOPPING:
                return None
            self._route, refused = homing_route(
                self.filter.position, self._home, self.filter.config
            )
            if not self._route:
                self._fault(
                    "homing", f"home pose refused, straight and via every waypoint: {refused}"
                )
                return None
            if len(self._route) > 1:
                self.counters["homing_waypoints"] += 1
        target = JointTarget(self._route[0], self._zero, now_ns, self._homing_seq)
        self._homing_seq += 1
        return target

    def _home_reached(self, setpoint: ArmSetpoint, reading: ArmReading | None) -> bool:
        return (
            _at_rest_at(setpoint, self._home)
            and reading is not None
            and float(np.max(np.abs(reading.q - self._home))) <= self.config.home_tolerance
        )

    def _check_tracking(self, reading: ArmReading | None) -> float:
        if reading is None or self._last_sent is None:
            return 0.0
        error = float(np.max(np.abs(reading.q - self._last_sent)))
        if not math.isfinite(error):
            error = math.inf
        else:
            mrad = round(error * 1e3)
            if mrad > self.counters["tracking_error_max_mrad"]:
                self.counters["tracking_error_max_mrad"] = mrad
        if self.state is DriverState.FAULT:
            return error
        self._over_bound = self._over_bound + 1 if error > self.config.tracking_error_bound else 0
        if self._over_bound >= self.config.tracking_error_cycles:
            self._fault(
                "tracking_error",
                f"|q_measured - q_sent| = {error:.3f} rad above tracking_error_bound "
                f"{self.config.tracking_error_bound} rad for {self._over_bound} cycles",
            )
        return error

    def _begin_homing(self, reading: ArmReading, now_ns: int) -> None:
        self.filter.reset(reading.q, now_ns=now_ns, velocity=reading.qd)
        self.start_ns = now_ns
        self._homing_start_ns = now_ns
        self._homing_seq = 0
        self._route = None
        self._over_bound = 0
        self._last_sent = None
        self._moving = False
        self.counters["homings"] += 1
        self.state = DriverState.HOMING

    def _fault(self, kind: str, message: str) -> None:
        if kind not in self.faults:
            self.counters["faults"] += 1
        self.faults[kind] = message
        self.filter.estop()
        self.state = DriverState.FAULT


def _at_rest_at(setpoint: ArmSetpoint, target: np.ndarray) -> bool:
    """The setpoint is at ``target`` and at rest (Ruckig's replanning from a state at the
    target leaves residues of ~1e-17)."""
    return (
        float(np.max(np.abs(setpoint.velocity))) < _AT_REST
        and float(np.max(np.abs(setpoint.acceleration))) < _AT_REST
        and float(np.max(np.abs(setpoint.position - target))) < _AT_REST
    )
