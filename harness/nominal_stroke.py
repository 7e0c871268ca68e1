"""The IK baseline's stroke through θ = [q_hit, q̇_hit], and its ProMP basis.

The maker (:mod:`birdie.harness.make_ik_policy`) makes one stroke per context
(:func:`stroke_of`): at rest in the backswing q_hit − q̇_hit·t_a/2, the velocity rising as
q̇_hit (3u² − 2u³) over t_a (:func:`ramp_time`) to the hit at phase 0.5 of 1.4 s, then
falling as its mirror image (acceleration continuous at the hit), and learns the stroke
ProMP from them on :data:`STROKE_BASIS`, the demonstrations' basis. The demonstrations'
swing (:func:`birdie.control.demos.make_demos.stroke`) has the same shape.

The ramp's fractions of the limits (``accel_fraction`` 0.8, ``jerk_fraction`` 0.6) keep
the streamed targets away from the safety filter's slow plans near the acceleration
limits; the scan behind them is in ``docs/decisions/ik-baseline-stroke-ramp.md``.
"""

from __future__ import annotations

import numpy as np

from birdie.control.demos import DEFAULT_BASIS
from birdie.control.demos.make_demos import ramp_time as swing_ramp_time
from birdie.drivers.wam.keepout import KeepOut
from birdie.drivers.wam.limits import LimitArrays
from birdie.harness.ik_policy_config import MakerConfig

#: Basis of the baseline's stroke ProMP: the demonstrations' (it fits these strokes and keeps
#: their jerk, ≈ 13 rad/s³ on the fitted mean).
STROKE_BASIS = DEFAULT_BASIS


def ramp_time(qd_hit: np.ndarray, limits: LimitArrays, config: MakerConfig) -> float:
    """Duration [s] of the stroke's speed-up to q̇_hit (and of its slow-down after):
    :func:`birdie.control.demos.make_demos.ramp_time` with the maker's fractions of the
    limits and shortest ramp, at most the time to the hit."""
    return swing_ramp_time(
        qd_hit,
        limits,
        accel_fraction=config.accel_fraction,
        jerk_fraction=config.jerk_fraction,
        min_ramp_s=config.min_ramp_s,
        longest_s=config.hit_phase * config.duration_s,
    )


def stroke_of(
    theta: np.ndarray, config: MakerConfig, times: np.ndarray, limits: LimitArrays
) -> np.ndarray:
    """Joint positions (n, 7) of the stroke through θ at times (n,) [s]: rest at the
    backswing q_hit − q̇_hit·t_a/2, speed-up over t_a (velocity q̇_hit (3u² − 2u³)), the hit,
    the mirror-image slow-down over t_a, rest at q_hit + q̇_hit·t_a/2 (t_a: :func:`ramp_time`)."""
    q_hit, qd_hit = theta[:7], theta[7:]
    t_hit = config.hit_phase * config.duration_s
    t_a = ramp_time(qd_hit, limits, config)
    u = np.clip((times - (t_hit - t_a)) / t_a, 0.0, 1.0)[:, None]
    w = np.clip((times - t_hit) / t_a, 0.0, 1.0)[:, None]
    before = (times <= t_hit)[:, None]
    speed_up = q_hit - 0.5 * qd_hit * t_a + qd_hit * t_a * (u**3 - 0.5 * u**4)
    slow_down = q_hit + qd_hit * t_a * (w - w**3 + 0.5 * w**4)
    return np.where(before, speed_up, slow_down)


def clear_of_keepout(
    theta: np.ndarray, config: MakerConfig, keepout: KeepOut, limits: LimitArrays
) -> bool:
    """Whether the stroke through θ keeps every link and the racket ``keepout_margin_m``
    clear of the driver's keep-out zones (checked every 20 ms of the stroke)."""
    times = np.linspace(0.0, config.duration_s, round(config.duration_s * 50) + 1)
    for row in stroke_of(theta, config, times, limits):
        clearance = keepout.clearance(row)
        if min(clearance.world.min(), clearance.self.min()) < config.keepout_margin_m:
            return False
    return True
