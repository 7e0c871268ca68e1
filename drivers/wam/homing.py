"""The route a homing driver takes: straight home when that is clear, else via a waypoint.

The safety filter plans home as one time-synchronised Ruckig trajectory in joint space and
refuses it when it would bring the racket or a link into a keep-out zone. From about one in
eight states of the default policy's strokes (the arm stopped mid-stroke, e.g. by a driver
restart) the straight route sweeps the racket a few millimetres into the base column's
margin, and a driver that cannot home cannot serve again. Moving some joints home first
avoids that: the route is ``[waypoint, home]`` with the waypoint the arm's position with
the joints of one :data:`WAYPOINT_JOINTS` entry set to their home angles (the first entry,
the wrist, clears every such state of the strokes; the others are fall-backs). Each leg is
checked, rest to rest, exactly as the filter will plan it.
"""

from __future__ import annotations

import numpy as np

from birdie.drivers.wam.safety import JointTarget, SafetyConfig, SafetyFilter

#: Joint groups moved home first, in the order they are tried: the wrist; the elbow and
#: the wrist; everything but the base yaw; the elbow; the base yaw.
WAYPOINT_JOINTS: tuple[tuple[int, ...], ...] = (
    (4, 5, 6),
    (3, 4, 5, 6),
    (1, 2, 3, 4, 5, 6),
    (3,),
    (0,),
)


def refusal(start: np.ndarray, target: np.ndarray, config: SafetyConfig) -> str | None:
    """Why the filter would refuse to move from ``start`` to ``target`` (both at rest,
    (7,) [rad]), or None when it would accept the move."""
    probe = SafetyFilter(start, config)
    step = probe.step(0, JointTarget(target, np.zeros_like(target), 0, 0))
    return None if step.rejection is None else probe.last_rejection_message


def homing_route(
    start: np.ndarray, home: np.ndarray, config: SafetyConfig
) -> tuple[list[np.ndarray], str | None]:
    """The targets to home through from ``start`` at rest, ending at ``home`` (7,) [rad], and
    None; or an empty route and why the straight route is refused when no route is clear."""
    straight = refusal(start, home, config)
    if straight is None:
        return [home], None
    for joints in WAYPOINT_JOINTS:
        waypoint = start.copy()
        waypoint[list(joints)] = home[list(joints)]
        if refusal(start, waypoint, config) is None and refusal(waypoint, home, config) is None:
            return [waypoint, home], None
    return [], straight
