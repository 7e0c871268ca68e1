"""Joint limits of the 7-DOF Barrett WAM as used by the safety filter and the smoother.

Position ranges are the commonly quoted WAM joint ranges (PHYSICS.md) shrunk by a margin on
each side. Velocity, acceleration and jerk limits are a safety choice, not the hardware's
capability; see :class:`JointLimits` for the values and why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from birdie.drivers.wam.errors import LimitsError

N_JOINTS = 7

#: Quoted WAM joint ranges [rad] (PHYSICS.md): j1 ±150°, j2 ±113°, j3 ±157°, j4 −50…180°,
#: j5 −273…71°, j6 ±90°, j7 ±172°. These are the mechanical stops; never command them.
WAM_HARD_POSITION_MIN = tuple(
    math.radians(d) for d in (-150.0, -113.0, -157.0, -50.0, -273.0, -90.0, -172.0)
)
WAM_HARD_POSITION_MAX = tuple(
    math.radians(d) for d in (150.0, 113.0, 157.0, 180.0, 71.0, 90.0, 172.0)
)

#: Default margin kept from every mechanical stop [rad] (5°): room for tracking error and
#: for the controller's own overshoot before the stop's damper is reached.
DEFAULT_POSITION_MARGIN = math.radians(5.0)

#: Default velocity limits [rad/s]. A derated choice: the shoulder and elbow joints (j1–j4)
#: swing the whole ≈ 1.5 m lever of arm and racket, so 2.0–2.5 rad/s already gives each of
#: them a racket-head speed of ≈ 3–4 m/s; the wrist joints (j5–j7) carry only the 0.68 m
#: racket and get 3.0 rad/s. The figures were not taken from a Barrett datasheet (none was
#: available here); treat them as a conservative starting point to revisit on the real arm.
DEFAULT_VELOCITY = (2.0, 2.0, 2.5, 2.5, 3.0, 3.0, 3.0)
#: Default acceleration limits [rad/s²]: reaching full speed in 0.2–0.3 s, which a stroke
#: needs, while keeping joint torques (inertia × acceleration) inside the cable drives' range.
DEFAULT_ACCELERATION = (10.0, 10.0, 12.0, 12.0, 15.0, 15.0, 15.0)
#: Default jerk limits [rad/s³]: acceleration ramps of 50–75 ms, slow enough not to excite
#: the cable transmissions' first resonance (tens of Hz) with step-like torque changes.
DEFAULT_JERK = (200.0, 200.0, 200.0, 200.0, 200.0, 200.0, 200.0)


def _shrunk(bounds: tuple[float, ...], margin: float, sign: float) -> tuple[float, ...]:
    return tuple(b + sign * margin for b in bounds)


@dataclass(frozen=True, kw_only=True)
class JointLimits:
    """Position, velocity, acceleration and jerk limits of the arm's joints.

    position_min, position_max: allowed joint range [rad], (7,); defaults are the WAM's
        mechanical ranges shrunk by :data:`DEFAULT_POSITION_MARGIN` on each side.
    velocity: symmetric velocity bound [rad/s], (7,), > 0.
    acceleration: symmetric acceleration bound [rad/s²], (7,), > 0.
    jerk: symmetric jerk bound [rad/s³], (7,), > 0.

    The defaults are a safety choice for learning on a real arm next to people, not the
    hardware's capability: see the module constants for the reasoning behind each figure.
    """

    position_min: tuple[float, ...] = _shrunk(WAM_HARD_POSITION_MIN, DEFAULT_POSITION_MARGIN, +1.0)
    position_max: tuple[float, ...] = _shrunk(WAM_HARD_POSITION_MAX, DEFAULT_POSITION_MARGIN, -1.0)
    velocity: tuple[float, ...] = DEFAULT_VELOCITY
    acceleration: tuple[float, ...] = DEFAULT_ACCELERATION
    jerk: tuple[float, ...] = DEFAULT_JERK

    def __post_init__(self) -> None:
        for name in ("position_min", "position_max", "velocity", "acceleration", "jerk"):
            values = tuple(float(v) for v in getattr(self, name))
            if len(values) != N_JOINTS:
                raise LimitsError(f"`{name}` must have {N_JOINTS} entries, got {len(values)}")
            if not all(math.isfinite(v) for v in values):
                raise LimitsError(f"`{name}` must be finite, got {values}")
            object.__setattr__(self, name, values)
        for name in ("velocity", "acceleration", "jerk"):
            bad = [i for i, v in enumerate(getattr(self, name)) if v <= 0.0]
            if bad:
                raise LimitsError(f"`{name}` must be > 0 for every joint; joints {bad} are not")
        for i, (lo, hi) in enumerate(zip(self.position_min, self.position_max, strict=True)):
            if not lo < hi:
                raise LimitsError(
                    f"joint {i}: `position_min` ({lo:.4f}) must be < `position_max` ({hi:.4f}) [rad]"
                )

    @classmethod
    def wam(cls, *, margin: float = DEFAULT_POSITION_MARGIN, scale: float = 1.0) -> JointLimits:
        """The default WAM limits with another position margin and a speed scale.

        margin: kept from each mechanical stop [rad], >= 0 and small enough to leave a range.
        scale: multiplies velocity, acceleration and jerk, in (0, 1] (a slower, safer arm).
        """
        if not 0.0 < scale <= 1.0:
            raise LimitsError(f"`scale` must be in (0, 1], got {scale}")
        if margin < 0.0:
            raise LimitsError(f"`margin` must be >= 0 [rad], got {margin}")
        return cls(
            position_min=_shrunk(WAM_HARD_POSITION_MIN, margin, +1.0),
            position_max=_shrunk(WAM_HARD_POSITION_MAX, margin, -1.0),
            velocity=tuple(scale * v for v in DEFAULT_VELOCITY),
            acceleration=tuple(scale * a for a in DEFAULT_ACCELERATION),
            jerk=tuple(scale * j for j in DEFAULT_JERK),
        )

    def arrays(self) -> LimitArrays:
        """The limits as float arrays (7,) for vectorised checks."""
        return LimitArrays(
            position_min=np.array(self.position_min),
            position_max=np.array(self.position_max),
            velocity=np.array(self.velocity),
            acceleration=np.array(self.acceleration),
            jerk=np.array(self.jerk),
        )


@dataclass(frozen=True)
class LimitArrays:
    """:class:`JointLimits` as numpy arrays, each (7,), same units."""

    position_min: np.ndarray
    position_max: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
