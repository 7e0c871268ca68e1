"""Homing routes: straight home when clear, via a waypoint when the straight way crosses a
keep-out margin, and the state machine following such a route to READY."""

from __future__ import annotations

import numpy as np

from birdie.drivers.wam.homing import homing_route, refusal
from birdie.drivers.wam.keepout import KeepOut
from birdie.drivers.wam.safety import SafetyConfig
from birdie.drivers.wam.states import DEFAULT_HOME, DriverState
from tests.drivers.test_wam_states import Loop, assert_within_limits

HOME = np.array(DEFAULT_HOME)
#: Where a stroke of the default policy can stop the arm (a driver killed mid-stroke): the
#: straight plan home sweeps the racket head 5 mm into the base column's margin.
MID_STROKE = np.array([-1.604, 1.241, 1.679, 1.951, -3.182, -1.341, -0.388])


def test_straight_route_when_it_is_clear() -> None:
    """From a pose whose straight plan home is accepted the route is just home."""
    start = HOME + np.array([0.3, 0.25, -0.2, -0.3, 0.2, -0.3, 0.4])
    route, refused = homing_route(start, HOME, SafetyConfig())
    assert refused is None and len(route) == 1 and np.array_equal(route[0], HOME)


def test_a_refused_straight_route_goes_via_the_wrist_first() -> None:
    """From mid-stroke the filter refuses the straight plan home (keep-out: base column);
    the route moves the wrist home first, and the filter accepts both legs."""
    config = SafetyConfig()
    straight = refusal(MID_STROKE, HOME, config)
    assert straight is not None and "base_column" in straight
    route, refused = homing_route(MID_STROKE, HOME, config)
    assert refused is None and len(route) == 2
    waypoint = route[0]
    np.testing.assert_array_equal(waypoint[4:], HOME[4:])
    np.testing.assert_array_equal(waypoint[:4], MID_STROKE[:4])
    assert refusal(MID_STROKE, waypoint, config) is None
    assert refusal(waypoint, HOME, config) is None


def test_the_driver_homes_from_mid_stroke_through_the_waypoint() -> None:
    """The state machine started mid-stroke homes without a fault: one waypoint route,
    READY at home, every setpoint within the limits and clear of every keep-out zone
    (forward kinematics on the stream, independent of the filter's own check)."""
    loop = Loop(MID_STROKE)
    loop.home()
    machine = loop.machine
    assert machine.state is DriverState.READY and not machine.faults
    assert machine.counters["homing_waypoints"] == 1
    np.testing.assert_allclose(loop.setpoints[-1].position, HOME, atol=1e-9)
    assert_within_limits(loop.setpoints, SafetyConfig().limits)
    keepout = KeepOut()
    for setpoint in loop.setpoints[::5]:
        clearance = keepout.clearance(setpoint.position)
        assert min(clearance.world.min(), clearance.self.min()) > 0.0


def test_no_clear_route_is_reported_with_the_straight_refusal() -> None:
    """When no route is clear, none is returned and the straight route's refusal says why."""
    start = HOME.copy()
    start[3] = SafetyConfig().limits.position_max[3] + 0.01
    route, refused = homing_route(start, HOME, SafetyConfig())
    assert route == [] and refused is not None and "range" in refused
