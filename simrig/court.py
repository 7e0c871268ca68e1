"""The court as the shuttle meets it: the net, the far half's lines and the target.

:class:`~birdie.simrig.shuttle.ShuttleFlight` finds where within a tick the shuttle crosses
the net's plane x = net_x or reaches the floor z = 0; this module says what that crossing
or landing is. A crossing below the tape and above the net's bottom (within the court's
width) is caught, and the flight drops the shuttle at the net's foot; any other crossing is
recorded, over or under the net. A landing is in court inside the far half's doubles lines
and in target inside the target rectangle; the serve's outcome is decided from it.

Not modelled: bounces on the floor or off the net.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from birdie.simrig.config import RigConfig


@dataclass(frozen=True)
class NetCrossing:
    """The shuttle reaching the net's plane x = net_x.

    time [s]; position [m] (3,); velocity [m/s] (3,); over: it passed above the tape;
    caught: it hit the net and dropped.
    """

    time: float
    position: np.ndarray
    velocity: np.ndarray
    over: bool
    caught: bool


@dataclass(frozen=True)
class Landing:
    """Where the shuttle reached the floor: time [s], position [m] (3,) with z = 0, in_court
    (inside the far half's doubles lines), in_target (inside the target rectangle)."""

    time: float
    position: np.ndarray
    in_court: bool
    in_target: bool


def classify_net_crossing(config: RigConfig, time: float, state: np.ndarray) -> NetCrossing:
    """The crossing of the net's plane at ``time`` [s] by the shuttle's ``state`` then
    (px, py, pz, vx, vy, vz) [m, m/s] (6,): over the tape, caught by the net, or under it."""
    y, z = float(state[1]), float(state[2])
    top = config.net_height(y)
    caught = abs(y) <= config.court_width / 2 and top - config.net_depth <= z <= top
    return NetCrossing(time, state[:3], state[3:], z > top, caught)


def classify_landing(config: RigConfig, time: float, position: np.ndarray) -> Landing:
    """The landing at ``time`` [s] at ``position`` [m] (3,) on the floor (z = 0): whether it
    is inside the far half's doubles lines and inside the target rectangle."""
    x, y = float(position[0]), float(position[1])
    in_court = (
        config.net_x < x <= config.net_x + config.court_half_length
        and abs(y) <= config.court_width / 2
    )
    (tx, ty), (lx, ly) = config.target_centre, config.target_size
    in_target = abs(x - tx) <= lx / 2 and abs(y - ty) <= ly / 2
    return Landing(time, position, in_court, in_target)
