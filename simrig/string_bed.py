"""The shuttle's contact with the racket's string bed: swept detection and the impact law.

Contacts are swept over each control tick, so nothing tunnels at any speed: the segment of
the shuttle's centre, expressed in the string bed's frame at the tick's start and end, is
tested against the slab |x| <= radius inside the head ellipse. A hit applies an impulse with
normal restitution and Coulomb friction, against the racket's effective mass at the contact
point (the arm feels the reaction), and the shuttle leaves with a small gap to the strings.
:class:`~birdie.simrig.shuttle.ShuttleFlight` runs these each tick near the racket.

Not modelled: contacts with the racket's rim or the arm's links (the shuttle passes through
them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

#: Gap kept between the shuttle's surface and the strings after a hit [m].
SEPARATION = 1e-4


class BedCrossing(NamedTuple):
    """Where, within a tick, the shuttle reached the string bed.

    fraction: share of the tick elapsed at contact, in [0, 1]; side: +1 or −1, the side of
    the bed (along its normal) the shuttle came from; local_y, local_z: contact point in the
    bed's plane [m].
    """

    fraction: float
    side: float
    local_y: float
    local_z: float


def _to_local(p: tuple[float, ...], bed: tuple[float, ...]) -> tuple[float, float, float]:
    """p in the bed frame; bed = (centre (3), row-major rotation (9)) with columns n, y, z."""
    dx, dy, dz = p[0] - bed[0], p[1] - bed[1], p[2] - bed[2]
    r = bed
    return (
        r[3] * dx + r[6] * dy + r[9] * dz,
        r[4] * dx + r[7] * dy + r[10] * dz,
        r[5] * dx + r[8] * dy + r[11] * dz,
    )


def sweep_string_bed(
    p0: tuple[float, ...],
    p1: tuple[float, ...],
    bed0: tuple[float, ...],
    bed1: tuple[float, ...],
    radius: float,
    semi_y: float,
    semi_z: float,
) -> BedCrossing | None:
    """First contact of the shuttle's sphere with the string bed during one tick, if any.

    p0, p1: shuttle centre at the tick's start and end, world [m]; bed0, bed1: bed pose at
    the same instants as (centre (3), row-major rotation (9)), rotation columns = (normal,
    head y axis, shaft z axis); radius: shuttle contact radius [m]; semi_y, semi_z: head
    ellipse semi-axes [m]. The relative motion is taken linear in the bed's frame.
    """
    l0 = _to_local(p0, bed0)
    l1 = _to_local(p1, bed1)
    side = 1.0 if l0[0] >= 0.0 else -1.0
    a0, a1 = side * l0[0], side * l1[0]
    if a0 >= radius:
        if a1 >= radius:
            return None
        fraction = (a0 - radius) / (a0 - a1)
    elif a1 < a0:
        fraction = 0.0
    else:
        return None
    ly = l0[1] + fraction * (l1[1] - l0[1])
    lz = l0[2] + fraction * (l1[2] - l0[2])
    if (ly / semi_y) ** 2 + (lz / semi_z) ** 2 > 1.0:
        return None
    return BedCrossing(fraction, side, ly, lz)


class BedContact(NamedTuple):
    """The contact's place on the strings: point, world [m] (3,), on the bed at the tick's
    end; normal: unit bed normal towards the shuttle's side at the contact instant (3,)."""

    point: np.ndarray
    normal: np.ndarray


def bed_contact(
    crossing: BedCrossing, bed0: tuple[float, ...], bed1: tuple[float, ...]
) -> BedContact:
    """Contact point and normal of ``crossing``, from the bed poses at the tick's start and
    end (as in :func:`sweep_string_bed`); the normal is interpolated to the contact instant."""
    f = crossing.fraction
    normal0, normal1 = np.array(bed0[3:12:3]), np.array(bed1[3:12:3])
    normal = normal0 + f * (normal1 - normal0)
    normal *= crossing.side / np.linalg.norm(normal)
    rotation1 = np.array(bed1[3:]).reshape(3, 3)
    point = np.array(bed1[:3]) + rotation1 @ np.array([0.0, crossing.local_y, crossing.local_z])
    return BedContact(point, normal)


class Impulse(NamedTuple):
    """Result of the impact law: impulse on the shuttle [N s], (3,), and its new velocity [m/s], (3,)."""

    impulse: np.ndarray
    velocity: np.ndarray


def string_bed_impulse(
    shuttle_velocity: np.ndarray,
    bed_velocity: np.ndarray,
    normal: np.ndarray,
    racket_compliance: np.ndarray,
    mass: float,
    restitution: float,
    friction: float,
) -> Impulse | None:
    """Impact of the shuttle on the strings, or None if the two are already separating.

    shuttle_velocity, bed_velocity: of the shuttle and of the string-bed point it touches
    [m/s], (3,); normal: unit bed normal pointing to the shuttle's side, (3,);
    racket_compliance: J M⁻¹ Jᵀ of the contact point [1/kg], (3, 3); mass: shuttle [kg].
    Normal impulse j_n = −(1 + e) v_n / (1/m + nᵀKn); tangential impulse opposes the sliding
    velocity, capped by friction · j_n (Coulomb) and by what stops the sliding.
    """
    relative = shuttle_velocity - bed_velocity
    v_n = float(relative @ normal)
    if v_n >= 0.0:
        return None
    inv_mass = 1.0 / mass
    j_n = -(1.0 + restitution) * v_n / (inv_mass + float(normal @ racket_compliance @ normal))
    impulse = j_n * normal
    sliding = relative - v_n * normal
    speed_t = float(np.linalg.norm(sliding))
    if speed_t > 1e-12:
        tangent = sliding / speed_t
        stick = speed_t / (inv_mass + float(tangent @ racket_compliance @ tangent))
        impulse = impulse - min(friction * j_n, stick) * tangent
    return Impulse(impulse, shuttle_velocity + impulse * inv_mass)


def clear_of_strings(
    state: tuple[float, ...], bed: tuple[float, ...], side: float, radius: float
) -> tuple[float, ...]:
    """``state`` (px, py, pz, vx, vy, vz) [m, m/s] after a hit, its position pushed along the
    bed normal until the shuttle's surface is :data:`SEPARATION` clear of the strings on
    ``side`` (+1 or −1); bed: pose as in :func:`sweep_string_bed`; radius: shuttle [m]."""
    gap = radius + SEPARATION - side * _to_local(state, bed)[0]
    if gap > 0.0:
        push = side * gap * np.array(bed[3:12:3])
        return (state[0] + push[0], state[1] + push[1], state[2] + push[2], *state[3:])
    return state


@dataclass(frozen=True)
class HitEvent:
    """A contact of the shuttle with the string bed.

    time [s]; position: contact point, world [m] (3,); velocity_in, velocity_out: shuttle
    velocity before and after [m/s] (3,); racket_velocity: of the bed point hit [m/s] (3,);
    normal: bed normal towards the shuttle's side (3,); impulse: on the shuttle [N s] (3,).
    """

    time: float
    position: np.ndarray
    velocity_in: np.ndarray
    velocity_out: np.ndarray
    racket_velocity: np.ndarray
    normal: np.ndarray
    impulse: np.ndarray


class RacketContact(Protocol):
    """What the flight needs from the arm (implemented by the rig's scene)."""

    def bed_pose(self) -> tuple[float, ...]:
        """String-bed pose now as (centre (3), row-major rotation (9)), see :func:`sweep_string_bed`."""
        ...

    def contact_response(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Velocity of the racket's material point at ``point`` [m/s] (3,) and J M⁻¹ Jᵀ (3, 3)."""
        ...

    def apply_impulse(self, point: np.ndarray, impulse: np.ndarray) -> None:
        """Apply ``impulse`` [N s] (3,) to the racket at ``point``: change the arm's joint velocities."""
        ...
