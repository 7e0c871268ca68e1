"""Cartesian keep-out zones for the WAM and its racket, checked on forward kinematics.

The robot is a chain of capsules (:data:`SEGMENTS`: upper arm, elbow offsets, forearm, wrist,
racket shaft and head, each a segment between two :data:`kinematics.LINK_POINTS` with a
radius). Zones (world frame, ``birdie.bus.frames``):

- ``floor``: z below ``floor_margin``, for every capsule (exact: a segment's lowest point is
  an end);
- ``net``: the region ``|x − net_x| ≤ net_half_thickness, z ≤ net_height`` (unbounded in y,
  which is conservative), inflated by ``net_margin``, for every capsule;
- ``base_column``: the stand under the WAM, a vertical cylinder of ``column_radius`` around
  the base axis from the floor up to ``column_top``, inflated by ``column_margin``, for every
  capsule but the upper arm (which starts on the base axis, above the stand);
- ``self_shoulder`` and ``self_upper_arm``: the racket head (its five points, each a sphere of
  ``racket_radius``) against the shoulder housing (a sphere at frame 0) and the upper-arm
  capsule, with ``self_margin``.

A *clearance* is the distance left before a zone's margin is touched [m]; negative inside.
For the net and the column it is a lower bound, ``max`` of the segment's distance in the two
directions that bound the region (horizontal and vertical), which is exact away from the
region's edge and never larger than the true distance.
Between two configurations a point moves at most ``Σ_j L_j |Δq_j|`` where ``L_j`` bounds the
distance from joint j's axis to anything distal (:meth:`KeepOut.lever_arms`), so one
configuration with clearance ``c`` certifies every configuration within that weighted L1
distance (half of it for self-collision, where both bodies move). The safety filter's plans
are checked against these zones by :class:`~birdie.drivers.wam.plan_guard.PlanGuard`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from birdie.bus import frames as world
from birdie.drivers.wam import kinematics as kin
from birdie.drivers.wam.errors import KeepOutError

ZONES = ("floor", "net", "base_column", "self_shoulder", "self_upper_arm")

#: The robot's capsules: name, start and end point (names in :data:`kinematics.LINK_POINTS`).
SEGMENTS = (
    ("upper_arm", "shoulder", "upper_arm_end"),
    ("elbow_out", "upper_arm_end", "elbow_offset"),
    ("elbow_in", "elbow_offset", "elbow"),
    ("forearm", "elbow", "wrist"),
    ("wrist", "wrist", "tool_plate"),
    ("racket_shaft", "tool_plate", "racket_throat"),
    ("racket_head", "racket_throat", "racket_tip"),
    ("racket_width", "racket_left", "racket_right"),
)
#: Default capsule radii [m], in :data:`SEGMENTS` order: the WAM's link housings (upper arm
#: and elbow ≈ 0.08, forearm 0.06, wrist 0.05) and the racket's shaft and frame.
DEFAULT_SEGMENT_RADII = (0.08, 0.08, 0.08, 0.06, 0.05, 0.015, 0.02, 0.02)

_RACKET_POINTS = ("racket_throat", "racket_centre", "racket_tip", "racket_left", "racket_right")
#: What a clearance's last axis indexes: the capsules (world zones), then the racket points
#: (self-collision zones).
PARTS = tuple(name for name, _, _ in SEGMENTS) + _RACKET_POINTS

_RACKET = slice(kin.POINT_INDEX["racket_throat"], kin.POINT_INDEX["racket_right"] + 1)
_STARTS = [kin.POINT_INDEX[a] for _, a, _ in SEGMENTS]
_ENDS = [kin.POINT_INDEX[b] for _, _, b in SEGMENTS]
_N_SEGMENTS = len(SEGMENTS)
_SHOULDER = kin.POINT_INDEX["shoulder"]
_UPPER_ARM_END = kin.POINT_INDEX["upper_arm_end"]


@dataclass(frozen=True, kw_only=True)
class KeepOutConfig:
    """Geometry of the keep-out zones [m]; every margin and radius >= 0.

    base_position: world position of the WAM base frame 0.
    segment_radii: capsule radius of each of :data:`SEGMENTS`, (8,).
    racket_radius: sphere radius of the racket points in the self-collision check.
    racket: racket head geometry on the tool plate.
    """

    base_position: tuple[float, float, float] = kin.DEFAULT_BASE
    racket: kin.RacketGeometry = field(default_factory=kin.RacketGeometry)
    segment_radii: tuple[float, ...] = DEFAULT_SEGMENT_RADII
    racket_radius: float = 0.02
    floor_margin: float = 0.10
    net_x: float = world.NET_X
    net_height: float = world.NET_HEIGHT_POSTS
    net_half_thickness: float = 0.02
    net_margin: float = 0.20
    column_radius: float = 0.15
    column_top: float = world.WAM_BASE_HEIGHT - 0.15
    column_margin: float = 0.05
    shoulder_radius: float = 0.15
    self_margin: float = 0.05

    def __post_init__(self) -> None:
        if len(self.segment_radii) != len(SEGMENTS):
            raise KeepOutError(
                f"`segment_radii` must have {len(SEGMENTS)} entries, got {len(self.segment_radii)}"
            )
        if not all(math.isfinite(r) and r >= 0.0 for r in self.segment_radii):
            raise KeepOutError(
                f"`segment_radii` must be finite and >= 0 [m], got {self.segment_radii}"
            )
        if len(self.base_position) != 3 or not all(math.isfinite(v) for v in self.base_position):
            raise KeepOutError(
                f"`base_position` must be 3 finite numbers [m], got {self.base_position}"
            )
        for name in (
            "racket_radius",
            "floor_margin",
            "net_half_thickness",
            "net_margin",
            "column_radius",
            "column_margin",
            "shoulder_radius",
            "self_margin",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise KeepOutError(f"`{name}` must be finite and >= 0 [m], got {value}")
        for name in ("net_x", "net_height", "column_top"):
            if not math.isfinite(getattr(self, name)):
                raise KeepOutError(f"`{name}` must be finite [m], got {getattr(self, name)}")


class Violation(NamedTuple):
    """The first keep-out violation found: ``zone`` (one of :data:`ZONES`), ``link`` (a name
    from :data:`PARTS`), the ``sample`` index and its clearance [m] (< 0)."""

    zone: str
    link: str
    sample: int
    clearance: float


class Clearance(NamedTuple):
    """Per-configuration clearances [m], each (n,): to world zones and to the robot itself."""

    world: np.ndarray
    self: np.ndarray


class KeepOut:
    """Keep-out checks for batches of WAM configurations.

    config: zone geometry.
    """

    def __init__(self, config: KeepOutConfig = KeepOutConfig()) -> None:
        self.config = config
        self._radii = np.array(config.segment_radii)
        self._column_xy = np.array(config.base_position[:2])
        self._lever = self.lever_arms(config.racket)

    @staticmethod
    def lever_arms(racket: kin.RacketGeometry) -> np.ndarray:
        """L_j: an upper bound on the distance from joint j's axis to any point distal to it,
        (7,) [m] — the sum of the distal DH lengths plus the racket's reach."""
        reach = racket.bed_offset + racket.head_semi_z + racket.head_semi_y
        lengths = np.abs(np.array(kin.DH_A)) + np.abs(np.array(kin.DH_D))
        return np.cumsum(lengths[::-1])[::-1] + reach

    @property
    def lever(self) -> np.ndarray:
        """:meth:`lever_arms` for this configuration's racket, (7,) [m]."""
        return self._lever

    def points(self, q: np.ndarray) -> np.ndarray:
        """World link points for joint positions (n, 7): (n, 11, 3) [m]."""
        return kin.link_points(np.atleast_2d(q), self.config.base_position, self.config.racket)

    def zone_clearances(self, points: np.ndarray) -> np.ndarray:
        """Clearance of every part (:data:`PARTS`) to every zone, (len(ZONES), n, 13) [m], from
        link points (n, 11, 3); ``inf`` where a zone does not apply to a part."""
        cfg = self.config
        start = points[..., _STARTS, :]
        end = points[..., _ENDS, :]
        out = np.full((len(ZONES), points.shape[0], len(PARTS)), np.inf)
        world = out[:3, :, :_N_SEGMENTS]
        low_z = np.minimum(start[..., 2], end[..., 2])
        world[0] = low_z - self._radii - cfg.floor_margin

        # Net: |x − net_x| along the segment (0 if it crosses the plane) and height above it.
        dx_start, dx_end = start[..., 0] - cfg.net_x, end[..., 0] - cfg.net_x
        across = np.where(
            dx_start * dx_end <= 0.0, 0.0, np.minimum(np.abs(dx_start), np.abs(dx_end))
        )
        world[1] = np.maximum(across - cfg.net_half_thickness, low_z - cfg.net_height)
        world[1] -= self._radii + cfg.net_margin

        # Column: horizontal distance of the segment to the base axis, and height above the top.
        a = start[..., :2] - self._column_xy
        d = end[..., :2] - start[..., :2]
        s = np.clip(-np.sum(a * d, axis=-1) / np.maximum(np.sum(d * d, axis=-1), 1e-12), 0.0, 1.0)
        near = a + s[..., None] * d
        radial = np.sqrt(np.sum(near * near, axis=-1))
        world[2] = np.maximum(radial - cfg.column_radius, low_z - cfg.column_top)
        world[2] -= self._radii + cfg.column_margin
        world[2][..., 0] = np.inf  # the upper arm starts on the base axis, above the stand

        racket = points[..., _RACKET, :]
        shoulder = points[..., _SHOULDER : _SHOULDER + 1, :]
        elbow = points[..., _UPPER_ARM_END : _UPPER_ARM_END + 1, :]
        to_shoulder = racket - shoulder
        own = cfg.racket_radius + cfg.self_margin
        out[3, :, _N_SEGMENTS:] = (
            np.sqrt(np.sum(to_shoulder * to_shoulder, axis=-1)) - own - cfg.shoulder_radius
        )
        out[4, :, _N_SEGMENTS:] = _segment_distance(racket, shoulder, elbow) - own - self._radii[0]
        return out

    def clearance(self, q: np.ndarray) -> Clearance:
        """World and self clearances of configurations (n, 7), each (n,) [m]."""
        zones = self.zone_clearances(self.points(q))
        return Clearance(world=zones[:3].min(axis=(0, 2)), self=zones[3:].min(axis=(0, 2)))

    def certified_radius(self, q: np.ndarray) -> float:
        """Weighted L1 radius ``r`` such that every configuration q' with
        ``Σ_j L_j |q'_j − q_j| ≤ r`` is outside every zone; < 0 if q itself is inside one.

        q: joint positions [rad], (7,).
        """
        c = self.clearance(np.asarray(q, dtype=float)[None, :])
        return float(min(c.world[0], 0.5 * c.self[0]))

    def first_violation(self, q: np.ndarray) -> Violation | None:
        """The first sample (in order) of configurations (n, 7) that is inside a zone, or None."""
        zones = self.zone_clearances(self.points(q))
        bad = zones < 0.0
        if not bad.any():
            return None
        samples = np.nonzero(bad.any(axis=(0, 2)))[0]
        sample = int(samples[0])
        zone, link = np.unravel_index(np.argmin(zones[:, sample, :]), zones[:, sample, :].shape)
        return Violation(
            zone=ZONES[zone],
            link=PARTS[link],
            sample=sample,
            clearance=float(zones[zone, sample, link]),
        )


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p (..., k, 3) to segments a→b (..., 1, 3), (..., k)."""
    ab = b - a
    pa = p - a
    t = np.clip(np.sum(pa * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-12), 0.0, 1.0)
    gap = pa - t[..., None] * ab
    return np.sqrt(np.sum(gap * gap, axis=-1))
