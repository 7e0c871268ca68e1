"""What the stroke planner is told about the shuttle, and where the racket meets it.

:class:`InterceptView` is a hitting-plane prediction (from the estimator's
``birdie.Intercept``, or from the rig's truth in the in-process mode); :func:`hit_target` is
where and when the hit is planned for it (see ``StrokeConfig.max_hit_height_m``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from birdie.estimation.flight import FlightModel

if TYPE_CHECKING:
    from birdie.control.stroke import StrokeConfig


class HitTarget(NamedTuple):
    """Where and when the racket meets the shuttle: position [m] (3,), the shuttle's velocity
    [m/s] (3,) there, and the delay after the plane crossing [s] (≥ 0)."""

    position: np.ndarray
    velocity: np.ndarray
    delay_s: float


def hit_target(context: np.ndarray, config: StrokeConfig) -> HitTarget:
    """The hit for a plane crossing s = [p, v] (6,): the crossing itself, or the point where
    the predicted path descends to ``max_hit_height_m`` (RK4 of the drag model, 1 ms steps)."""
    position, velocity = np.array(context[:3], dtype=float), np.array(context[3:], dtype=float)
    ceiling = config.max_hit_height_m
    if ceiling is None or position[2] <= ceiling or velocity[2] >= 0.0:
        return HitTarget(position, velocity, 0.0)
    model = FlightModel(gravity=config.gravity, drag_length=config.drag_length_m)
    state = model.state(position, velocity)
    h, elapsed = 0.001, 0.0
    while state[2] > ceiling and elapsed < 2.0:
        previous = state
        state = model.step(state, h)
        elapsed += h
    f = (previous[2] - ceiling) / (previous[2] - state[2])
    point = previous + f * (state - previous)
    return HitTarget(point[:3], point[3:6], elapsed - h + f * h)


class InterceptView(NamedTuple):
    """A hitting-plane prediction as the planner needs it.

    track_id: the shuttle track it belongs to; valid: the estimator had a confirmed track and
    the shuttle will reach the plane; stamp_ns: time of the estimate [ns]; hit_stamp_ns:
    predicted crossing of the plane [ns]; position [m] (3,), velocity [m/s] (3,) at the plane;
    covariance: (6, 6) of [p, v] there; source_stamp_ns: camera stamp behind it (latency).
    """

    track_id: int
    valid: bool
    stamp_ns: int
    hit_stamp_ns: int
    position: np.ndarray
    velocity: np.ndarray
    covariance: np.ndarray
    source_stamp_ns: int = 0

    @property
    def context(self) -> np.ndarray:
        """The policy's context s = [p, v] (6,)."""
        return np.concatenate([self.position, self.velocity])

    @property
    def position_std(self) -> float:
        """Largest standard deviation of the predicted position [m]."""
        block = 0.5 * (self.covariance[:3, :3] + self.covariance[:3, :3].T)
        return math.sqrt(max(0.0, float(np.linalg.eigvalsh(block)[-1])))
