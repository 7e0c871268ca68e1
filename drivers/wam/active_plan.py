"""What the WAM safety filter sends: the state last sent and the plan it follows, one control
cycle at a time.

The arm is always on one of three segments: the active *plan* (a Ruckig trajectory to the
last accepted target followed by its brake to a standstill), an emergency *brake* from the
state last sent (Ruckig velocity interface, target velocity 0, each joint as fast as its
limits allow), or a *hold* where the last of them ended. A new plan or brake starts from the
exact state last sent, so position, velocity and acceleration stay continuous and the jerk
bounded across switches. Which plans to follow and when to brake is the filter's
(:class:`~birdie.drivers.wam.safety.SafetyFilter`).
"""

from __future__ import annotations

import enum

from ruckig import ControlInterface, InputParameter, Ruckig, Synchronization, Trajectory

from birdie.drivers.wam.limits import N_JOINTS, JointLimits


def limited_input(limits: JointLimits) -> InputParameter:
    """A Ruckig input (position interface) with the velocity, acceleration and jerk limits."""
    inp = InputParameter(N_JOINTS)
    inp.max_velocity = list(limits.velocity)
    inp.max_acceleration = list(limits.acceleration)
    inp.max_jerk = list(limits.jerk)
    return inp


def brake_input(limits: JointLimits) -> InputParameter:
    """A Ruckig input for a brake to a standstill within the limits: velocity interface,
    target velocity and acceleration 0, each joint on its own (no synchronisation); set its
    ``current_*`` state before each use."""
    inp = limited_input(limits)
    inp.control_interface = ControlInterface.Velocity
    inp.synchronization = Synchronization.No
    inp.target_velocity = [0.0] * N_JOINTS
    inp.target_acceleration = [0.0] * N_JOINTS
    return inp


class _Segment(enum.Enum):
    HOLD = 0
    PLAN = 1
    STOP = 2


# Looked up every cycle: a module name is cheaper than an enum member looked up on its class.
_HOLD, _PLAN, _STOP = _Segment.HOLD, _Segment.PLAN, _Segment.STOP


class ActivePlan:
    """The state last sent and the segment it is on (plan, emergency brake or hold).

    ``position``, ``velocity``, ``acceleration``: the state last sent [rad, rad/s, rad/s²],
    lists of 7 floats (the next plan starts from them). ``approach``, ``brake``: the active
    plan's Ruckig trajectories (read them, switch them with :meth:`follow`).

    It holds every joint at 0 rad until :meth:`hold` says where the arm is.

    otg: the Ruckig calculator brakes are planned with. limits: joint limits of the brakes.
    dt: control period [s].
    """

    def __init__(self, otg: Ruckig, limits: JointLimits, dt: float) -> None:
        self._otg = otg
        self._dt = dt
        self._stop_input = brake_input(limits)
        self._stop = Trajectory(N_JOINTS)
        self.approach, self.brake = Trajectory(N_JOINTS), Trajectory(N_JOINTS)
        self.hold([0.0] * N_JOINTS)

    def hold(self, position: list[float]) -> None:
        """Hold still at ``position`` [rad], 7 floats, from this cycle on; drops the plan."""
        self.position = position
        self.velocity = [0.0] * N_JOINTS
        self.acceleration = [0.0] * N_JOINTS
        self._segment = _HOLD
        self._t = 0.0
        self._approach_duration = 0.0
        self._brake_duration = 0.0

    @property
    def braking(self) -> bool:
        """True while on an emergency brake (:meth:`stop` or :meth:`brake_from`)."""
        return self._segment is _STOP

    def follow(self, approach: Trajectory, brake: Trajectory, end: float | None = None) -> None:
        """Switch to a plan from the state last sent: ``approach`` to its target (or to its
        state at ``end`` [s], when given), then ``brake`` from there to a standstill. The
        plan's first setpoint is the next cycle's."""
        self.approach, self.brake = approach, brake
        self._approach_duration = approach.duration if end is None else end
        self._brake_duration = brake.duration
        self._segment = _PLAN
        self._t = 0.0

    def stop(self) -> None:
        """Come to a standstill as soon as the limits allow: hold when already at rest, keep
        the plan's own (checked) brake when already in it, else brake from the state last
        sent. Raises ``RuckigError`` when Ruckig finds no brake (the segment is kept)."""
        if self._segment is _HOLD or (not any(self.velocity) and not any(self.acceleration)):
            self._segment = _HOLD
            return
        if self._segment is _PLAN and self._t >= self._approach_duration:
            return
        self.brake_from(self.velocity)

    def brake_from(self, velocity: list[float]) -> None:
        """Brake to a standstill from the position and acceleration last sent with
        ``velocity`` [rad/s], 7 floats (the state last sent's, or a coasting arm's measured
        one). Raises ``RuckigError`` when Ruckig finds no brake (nothing changes)."""
        inp = self._stop_input
        inp.current_position, inp.current_velocity, inp.current_acceleration = (
            self.position,
            velocity,
            self.acceleration,
        )
        self._otg.calculate(inp, self._stop)
        self.velocity = velocity
        self._segment = _STOP
        self._t = 0.0

    def advance(self) -> bool:
        """Move the state last sent on by one control period. True when the plan or brake
        ended this cycle (the arm now holds still where it ended)."""
        segment = self._segment
        if segment is _HOLD:
            return False
        t = self._t = self._t + self._dt
        if segment is _STOP:
            if t < self._stop.duration:
                self.position, self.velocity, self.acceleration = self._stop.at_time(t)
                return False
            end = self._stop.at_time(self._stop.duration)[0]
        elif t <= self._approach_duration:
            self.position, self.velocity, self.acceleration = self.approach.at_time(t)
            return False
        elif t - self._approach_duration < self._brake_duration:
            self.position, self.velocity, self.acceleration = self.brake.at_time(
                t - self._approach_duration
            )
            return False
        else:
            end = self.brake.at_time(self._brake_duration)[0]
        self._segment = _HOLD
        self.position, self.velocity, self.acceleration = end, [0.0] * N_JOINTS, [0.0] * N_JOINTS
        return True
