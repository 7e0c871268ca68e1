"""One serve's flight: the shuttle from launch to the floor, its events and outcome.

The shuttle is a point mass under gravity and quadratic drag, a = −g e_z − |v| v / L,
integrated here with one classical RK4 step per control tick (not by MuJoCo: its RK4 costs
four model evaluations per step, and a per-step Python drag force would cost the real-time
factor). Each tick the flight looks for what the shuttle meets, swept over the tick so
nothing tunnels at any speed: the string bed (:mod:`birdie.simrig.string_bed`: swept contact
and the impact law against the racket's effective mass), the net's plane x = net_x and the
floor z = 0 (:mod:`birdie.simrig.court`: caught or over the net, in court or in target). The
shuttle stops where it reaches the floor; the serve's outcome is decided there.

Not modelled: the shuttle's flip after a hit (a point mass from the first tick).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from birdie.bus import frames
from birdie.simrig.config import RigConfig
from birdie.simrig.court import Landing, NetCrossing, classify_landing, classify_net_crossing
from birdie.simrig.string_bed import (
    HitEvent,
    RacketContact,
    bed_contact,
    clear_of_strings,
    string_bed_impulse,
    sweep_string_bed,
)


def flight_step(
    state: tuple[float, ...], h: float, gravity: float, inv_length: float
) -> tuple[float, ...]:
    """One RK4 step of the drag ODE.

    state: (px, py, pz, vx, vy, vz) [m, m/s]; h: step [s]; gravity: g [m/s²];
    inv_length: 1 / L [1/m]. Returns the state after h.
    """
    px, py, pz, vx, vy, vz = state
    half = 0.5 * h
    s = inv_length * math.sqrt(vx * vx + vy * vy + vz * vz)
    a1x, a1y, a1z = -s * vx, -s * vy, -gravity - s * vz
    v2x, v2y, v2z = vx + half * a1x, vy + half * a1y, vz + half * a1z
    s = inv_length * math.sqrt(v2x * v2x + v2y * v2y + v2z * v2z)
    a2x, a2y, a2z = -s * v2x, -s * v2y, -gravity - s * v2z
    v3x, v3y, v3z = vx + half * a2x, vy + half * a2y, vz + half * a2z
    s = inv_length * math.sqrt(v3x * v3x + v3y * v3y + v3z * v3z)
    a3x, a3y, a3z = -s * v3x, -s * v3y, -gravity - s * v3z
    v4x, v4y, v4z = vx + h * a3x, vy + h * a3y, vz + h * a3z
    s = inv_length * math.sqrt(v4x * v4x + v4y * v4y + v4z * v4z)
    a4x, a4y, a4z = -s * v4x, -s * v4y, -gravity - s * v4z
    w = h / 6.0
    return (
        px + w * (vx + 2.0 * (v2x + v3x) + v4x),
        py + w * (vy + 2.0 * (v2y + v3y) + v4y),
        pz + w * (vz + 2.0 * (v2z + v3z) + v4z),
        vx + w * (a1x + 2.0 * (a2x + a3x) + a4x),
        vy + w * (a1y + 2.0 * (a2y + a3y) + a4y),
        vz + w * (a1z + 2.0 * (a2z + a3z) + a4z),
    )


class Outcome(StrEnum):
    """What became of a serve."""

    IN_FLIGHT = "in_flight"
    MISSED = "missed"
    HIT_NOT_RETURNED = "hit_not_returned"
    RETURNED = "returned"
    TARGET = "target"


@dataclass(frozen=True)
class PlaneCrossing:
    """The shuttle passing a vertical plane: time [s], position [m] (3,), velocity [m/s] (3,)."""

    time: float
    position: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True)
class ClosestApproach:
    """Smallest shuttle–string-bed-centre distance seen at the ticks near the racket.

    time [s]; shuttle, racket: shuttle and bed-centre positions then [m] (3,); distance [m].
    """

    time: float
    shuttle: np.ndarray
    racket: np.ndarray
    distance: float


def _hermite_midpoint(a: tuple[float, ...], b: tuple[float, ...], span: float) -> tuple[float, ...]:
    """State halfway between states a and b, span [s] apart, on their cubic Hermite curve."""
    position = [(a[i] + b[i]) / 2 + span / 8 * (a[i + 3] - b[i + 3]) for i in range(3)]
    velocity = [1.5 * (b[i] - a[i]) / span - (a[i + 3] + b[i + 3]) / 4 for i in range(3)]
    return (*position, *velocity)


def _lerp(a: tuple[float, ...], b: tuple[float, ...], f: float) -> np.ndarray:
    return np.array([a[i] + f * (b[i] - a[i]) for i in range(len(a))])


class ShuttleFlight:
    """One serve's flight from launch to the floor, with its events and outcome.

    config: the rig's configuration (court, net, target, shuttle, gravity, control period);
    time: launch time [s]; position, velocity: launch state, world [m, m/s] (3,);
    shoulder: world position of the WAM's frame 0 [m] (3,); reach: largest distance of any
    string-bed point from it [m]; aero_length, restitution: this shuttle's L [m] and string-bed
    restitution (None: the configuration's). Call :meth:`advance` once per control tick; within reach
    + 0.4 m of the shoulder it sweeps the string bed (a tick moves shuttle and racket
    relative to each other by well under 0.4 m: 200 m/s). Where nothing can happen within
    two ticks it coasts: one RK4 step over both, the tick between read from their cubic
    Hermite curve (half the integration cost; both well inside a micrometre of the ODE).
    """

    def __init__(
        self,
        config: RigConfig,
        *,
        time: float,
        position: tuple[float, float, float],
        velocity: tuple[float, float, float],
        shoulder: tuple[float, float, float],
        reach: float,
        aero_length: float | None = None,
        restitution: float | None = None,
    ) -> None:
        self._config = config
        self._h = config.control_period
        self._g = config.gravity
        length = config.shuttle.aero_length if aero_length is None else aero_length
        self._inv_length = 1.0 / length
        self._restitution = config.shuttle.restitution if restitution is None else restitution
        self._state = (*map(float, position), *map(float, velocity))
        self._time = float(time)
        self._shoulder = shoulder
        self._x_hit = config.x_hit
        self._net_x = config.net_x
        self._near_radius = reach + config.shuttle.radius + 0.4
        self._near_radius_sq = self._near_radius**2
        self._coast_end: tuple[float, ...] | None = None
        self._coast_mid: tuple[float, ...] | None = None
        self._bed_prev: tuple[float, ...] | None = None
        self.active = True
        self.hits: list[HitEvent] = []
        self.crossing: PlaneCrossing | None = None
        self.net_crossings: list[NetCrossing] = []
        self.landing: Landing | None = None
        self.closest: ClosestApproach | None = None

    @property
    def state(self) -> tuple[float, ...]:
        """(px, py, pz, vx, vy, vz) now [m, m/s]."""
        if self._coast_end is not None:
            if self._coast_mid is None:
                self._coast_mid = _hermite_midpoint(self._state, self._coast_end, 2.0 * self._h)
            return self._coast_mid
        return self._state

    @property
    def time(self) -> float:
        """Time of :attr:`state` [s]."""
        return self._time

    @property
    def inv_length(self) -> float:
        """This shuttle's 1 / L [1/m]."""
        return self._inv_length

    def advance(self, racket: RacketContact) -> None:
        """Fly one control tick, the arm having already moved through it; the string bed is
        looked at (and swept against) only when the shuttle is near enough to meet it."""
        if not self.active:
            return
        t0, h = self._time, self._h
        if self._coast_end is not None:
            self._state, self._coast_end, self._coast_mid = self._coast_end, None, None
            self._time = t0 + h
            return
        s0 = self._state
        if self._far_from_everything(s0):
            self._coast_end = flight_step(s0, 2.0 * h, self._g, self._inv_length)
            self._time = t0 + h
            self._bed_prev = None
            return
        s1 = flight_step(s0, h, self._g, self._inv_length)
        start, start_time, pre_end, pre_fraction = s0, t0, s1, 1.0
        o = self._shoulder
        dx, dy, dz = s0[0] - o[0], s0[1] - o[1], s0[2] - o[2]
        if dx * dx + dy * dy + dz * dz < self._near_radius_sq:
            bed = racket.bed_pose()
            if self._bed_prev is not None:
                hit = self._hit(s0, s1, self._bed_prev, bed, racket)
                if hit is not None:
                    pre_fraction, contact_state, s1 = hit
                    pre_end, start, start_time = contact_state, contact_state, t0 + pre_fraction * h
            self._bed_prev = bed
            self._track_closest(s1, bed, t0 + h)
        elif self._bed_prev is not None:
            self._bed_prev = None
        if self.crossing is None and pre_end[0] <= self._x_hit:
            self._check_hitting_plane(s0, pre_end, t0, pre_fraction * h)
        self._time = t0 + h
        self._state = s1
        net_x = self._net_x
        if (start[0] - net_x) * (s1[0] - net_x) < 0.0:
            self._check_net(start, start_time)
        if self._state[2] <= 0.0:
            self._check_floor(start, start_time)

    def near_racket(self) -> bool:
        """Whether the shuttle is now within the neighbourhood of the shoulder where it can
        meet the string bed (reach + radius + 0.4 m)."""
        px, py, pz = self.state[:3]
        o = self._shoulder
        dx, dy, dz = px - o[0], py - o[1], pz - o[2]
        return dx * dx + dy * dy + dz * dz < self._near_radius_sq

    def _far_from_everything(self, s: tuple[float, ...]) -> bool:
        """Whether nothing can happen to the shuttle within the next two ticks: free flight
        moves it by at most (|v| + 2 g h) 2h, which keeps it clear of the floor, the net's
        plane, the hitting plane (until crossed) and the racket's neighbourhood."""
        px, py, pz, vx, vy, vz = s
        span = 2.0 * self._h
        reach = (math.sqrt(vx * vx + vy * vy + vz * vz) + self._g * span) * span + 1e-3
        if pz <= reach or abs(px - self._net_x) <= reach:
            return False
        if self.crossing is None and px - self._x_hit <= reach:
            return False
        o = self._shoulder
        dx, dy, dz = px - o[0], py - o[1], pz - o[2]
        clear = self._near_radius + reach
        return dx * dx + dy * dy + dz * dz > clear * clear

    def _hit(
        self,
        s0: tuple[float, ...],
        s1: tuple[float, ...],
        bed0: tuple[float, ...],
        bed1: tuple[float, ...],
        racket: RacketContact,
    ) -> tuple[float, tuple[float, ...], tuple[float, ...]] | None:
        radius = self._config.shuttle.radius
        crossing = sweep_string_bed(
            s0, s1, bed0, bed1, radius, frames.RACKET_HEAD_SEMI_Y, frames.RACKET_HEAD_SEMI_Z
        )
        if crossing is None:
            return None
        f = crossing.fraction
        contact = _lerp(s0, s1, f)
        point, normal = bed_contact(crossing, bed0, bed1)
        bed_velocity, compliance = racket.contact_response(point)
        shuttle = self._config.shuttle
        result = string_bed_impulse(
            contact[3:],
            bed_velocity,
            normal,
            compliance,
            shuttle.mass,
            self._restitution,
            shuttle.friction,
        )
        if result is None:
            return None
        racket.apply_impulse(point, -result.impulse)
        time = self._time + f * self._h
        self.hits.append(
            HitEvent(
                time,
                contact[:3].copy(),
                contact[3:].copy(),
                result.velocity,
                bed_velocity,
                normal,
                result.impulse,
            )
        )
        contact_state = (*contact[:3].tolist(), *result.velocity.tolist())
        after = flight_step(contact_state, (1.0 - f) * self._h, self._g, self._inv_length)
        return f, contact_state, clear_of_strings(after, bed1, crossing.side, radius)

    def _track_closest(self, s: tuple[float, ...], bed: tuple[float, ...], time: float) -> None:
        distance = math.dist(s[:3], bed[:3])
        if self.closest is None or distance < self.closest.distance:
            self.closest = ClosestApproach(time, np.array(s[:3]), np.array(bed[:3]), distance)

    def _check_hitting_plane(
        self, s0: tuple[float, ...], s1: tuple[float, ...], t0: float, span: float
    ) -> None:
        x_hit = self._config.x_hit
        if s0[0] > x_hit >= s1[0]:
            f = (s0[0] - x_hit) / (s0[0] - s1[0])
            state = _lerp(s0, s1, f)
            self.crossing = PlaneCrossing(t0 + f * span, state[:3], state[3:])

    def _check_net(self, s0: tuple[float, ...], t0: float) -> None:
        s1, net_x = self._state, self._net_x
        f = (s0[0] - net_x) / (s0[0] - s1[0])
        crossing = classify_net_crossing(self._config, t0 + f * (self._time - t0), _lerp(s0, s1, f))
        self.net_crossings.append(crossing)
        if crossing.caught:
            back = math.copysign(self._config.shuttle.radius, s0[0] - net_x)
            y, z = float(crossing.position[1]), float(crossing.position[2])
            self._state = (net_x + back, y, z, 0.0, 0.0, 0.0)

    def _check_floor(self, s0: tuple[float, ...], t0: float) -> None:
        s1 = self._state
        f = s0[2] / (s0[2] - s1[2]) if s0[2] > s1[2] else 1.0
        position = _lerp(s0[:3], s1[:3], f)
        position[2] = 0.0
        self.landing = classify_landing(self._config, t0 + f * (self._time - t0), position)
        self._state = (float(position[0]), float(position[1]), 0.0, 0.0, 0.0, 0.0)
        self.active = False

    @property
    def outcome(self) -> Outcome:
        """The serve's outcome so far; decided when the shuttle lands."""
        if self.landing is None:
            return Outcome.IN_FLIGHT
        if not self.hits:
            return Outcome.MISSED
        last_hit = self.hits[-1].time
        over = any(c.over and c.velocity[0] > 0.0 and c.time > last_hit for c in self.net_crossings)
        if over and self.landing.position[0] > self._config.net_x:
            return Outcome.TARGET if self.landing.in_target else Outcome.RETURNED
        return Outcome.HIT_NOT_RETURNED
