"""Keep-out clearances of the sent trajectory, from the zone geometry recorded in the log.

Written from the zones' definitions, sharing no code with the filter's checks: the robot is
the recorded capsules (a segment between two named points of :mod:`.fk` with a radius),
and a clearance is the exact distance [m] from a capsule's axis to a zone's region minus
the capsule's radius and the zone's margin (negative inside). Zones (world frame):

- ``floor``: the half-space z ≤ 0, for every capsule (the lower end of the segment);
- ``net``: the half-strip ``|x − net_x| ≤ net_half_thickness, z ≤ net_height``, unbounded
  in y, for every capsule;
- ``base_column``: the cylinder of ``column_radius`` about the base's vertical axis up to
  ``column_top``, for every capsule but the first (the upper arm starts on that axis);
- ``self_shoulder``: each racket point (a sphere of ``racket_radius``) against the shoulder
  sphere (``shoulder_radius`` at the base frame), with ``self_margin``;
- ``self_upper_arm``: each racket point against the first capsule, with ``self_margin``.

The distance from a segment to the net's or the column's region is convex along the
segment, so a golden-section search over the segment parameter finds it (to about
1e-9 m for these lengths after :data:`GOLDEN_STEPS` steps).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from birdie.drivers.wam.audit.fk import POINTS, AuditError, UrdfArm

ZONES = ("floor", "net", "base_column", "self_shoulder", "self_upper_arm")
RACKET_POINTS = ("racket_throat", "racket_centre", "racket_tip", "racket_left", "racket_right")
GOLDEN_STEPS = 48
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


class ZoneClearance(NamedTuple):
    """Per zone: the clearance of each sample, (n,) [m], and the part that sets it, (n,)."""

    clearance: dict[str, np.ndarray]
    part: dict[str, np.ndarray]


def _golden_min(distance: Any, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """min over t ∈ [0, 1] of distance(start + t (end − start)), elementwise over (..., 3)."""
    lo, hi = np.zeros(start.shape[:-1]), np.ones(start.shape[:-1])
    d = end - start

    def at(t: np.ndarray) -> np.ndarray:
        return distance(start + t[..., None] * d)

    a, b = hi - _INV_PHI * (hi - lo), lo + _INV_PHI * (hi - lo)
    fa, fb = at(a), at(b)
    for _ in range(GOLDEN_STEPS):
        left = fa <= fb
        hi = np.where(left, b, hi)
        lo = np.where(left, lo, a)
        a_new = hi - _INV_PHI * (hi - lo)
        b_new = lo + _INV_PHI * (hi - lo)
        a, b = np.where(left, a_new, b), np.where(left, a, b_new)
        fa, fb = np.where(left, at(a), fb), np.where(left, fa, at(b))
    return np.minimum.reduce([fa, fb, distance(start), distance(end)])


class Zones:
    """The recorded keep-out geometry (the log's ``keepout_json`` as a dict)."""

    def __init__(self, geometry: dict[str, Any], arm: UrdfArm | None = None) -> None:
        try:
            self.geometry = geometry
            self.arm = arm or UrdfArm()
            names = [str(p) for p in geometry["link_points"]]
            if tuple(names) != POINTS:
                raise AuditError(f"recorded link points {names} are not the audit's {POINTS}")
            self.segments = [(str(s[0]), POINTS.index(s[1]), POINTS.index(s[2]))
                             for s in geometry["segments"]]  # fmt: skip
            self.radii = np.array(geometry["segment_radii"], dtype=float)
            if len(self.radii) != len(self.segments):
                raise AuditError("recorded `segment_radii` and `segments` differ in length")
            self.base = np.array(geometry["base_position"], dtype=float)
            self.racket = {k: float(v) for k, v in geometry["racket"].items()}
            self.g = {k: float(geometry[k]) for k in (
                "floor_margin", "net_x", "net_height", "net_half_thickness", "net_margin",
                "column_radius", "column_top", "column_margin", "shoulder_radius",
                "racket_radius", "self_margin")}  # fmt: skip
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise AuditError(f"the recorded keep-out geometry is incomplete: {exc!r}") from exc

    def clearances(self, q: np.ndarray) -> ZoneClearance:
        """Clearances of configurations (n, 7) [rad] to every zone of :data:`ZONES`."""
        g = self.g
        pts = self.arm.points(q, self.base, self.racket)
        start = np.stack([pts[:, a] for _, a, _ in self.segments], axis=1)  # (n, s, 3)
        end = np.stack([pts[:, b] for _, _, b in self.segments], axis=1)
        radii = self.radii[None, :]
        names = [name for name, _, _ in self.segments]

        def net_distance(p: np.ndarray) -> np.ndarray:
            dx = np.maximum(np.abs(p[..., 0] - g["net_x"]) - g["net_half_thickness"], 0.0)
            dz = np.maximum(p[..., 2] - g["net_height"], 0.0)
            return np.hypot(dx, dz)

        def column_distance(p: np.ndarray) -> np.ndarray:
            radial = np.hypot(p[..., 0] - self.base[0], p[..., 1] - self.base[1])
            dr = np.maximum(radial - g["column_radius"], 0.0)
            return np.hypot(dr, np.maximum(p[..., 2] - g["column_top"], 0.0))

        per_part: dict[str, tuple[np.ndarray, list[str]]] = {
            "floor": (np.minimum(start[..., 2], end[..., 2]) - radii - g["floor_margin"], names),
            "net": (_golden_min(net_distance, start, end) - radii - g["net_margin"], names),
        }
        column = _golden_min(column_distance, start[:, 1:], end[:, 1:])
        per_part["base_column"] = (column - radii[:, 1:] - g["column_margin"], names[1:])
        racket = pts[:, [POINTS.index(p) for p in RACKET_POINTS]]  # (n, 5, 3)
        own = g["racket_radius"] + g["self_margin"]
        shoulder = pts[:, POINTS.index("shoulder")][:, None, :]
        per_part["self_shoulder"] = (
            np.linalg.norm(racket - shoulder, axis=-1) - own - g["shoulder_radius"],
            list(RACKET_POINTS),
        )
        a, b = start[:, :1], end[:, :1]
        ab = b - a
        t = np.clip(np.sum((racket - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-12), 0, 1)
        gap = racket - (a + t[..., None] * ab)
        per_part["self_upper_arm"] = (
            np.linalg.norm(gap, axis=-1) - own - self.radii[0],
            list(RACKET_POINTS),
        )
        clearance, part = {}, {}
        for zone in ZONES:
            values, labels = per_part[zone]
            index = np.argmin(values, axis=1)
            clearance[zone] = values[np.arange(len(values)), index]
            part[zone] = np.array(labels)[index]
        return ZoneClearance(clearance, part)
