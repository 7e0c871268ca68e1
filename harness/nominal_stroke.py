"""The default policy's nominal stroke through θ = [q_hit, q̇_hit], and its ProMP basis.

Why new strokes: the demonstrations of ``control/demos`` hit at 1–2.5 m/s along a nearly
horizontal normal, too slowly to clear the net, conditioning their ProMP on θ this far from
them asks ≈ 3× the velocity limits, and their 0.36 s follow-through exceeds the jerk limit
2–4×. So the maker (:mod:`birdie.harness.make_ik_policy`) makes its own
(:func:`stroke_of`): at rest in the backswing q_hit − q̇_hit·t_a/2, the velocity rising as
q̇_hit (3u² − 2u³) over t_a (:func:`ramp_time`) to the hit at phase 0.5 of 1.4 s, then
falling as its mirror image (acceleration and jerk continuous at the hit), and learns the
stroke ProMP from them on :data:`STROKE_BASIS`: the demonstrations' basis (overlap 0.7)
ripples between its centres (≈ 0.06 rad/s of velocity at a 0.1 s period, 280 rad/s³ of
jerk, above the 190 rad/s³ the smoother allows, so the arm fell behind the stroke).

Why the ramp's fractions of the limits (measured with earlier recipes on the first 100–200
random serves of rig seed 0, in sample): the failures of a 45° policy (200 serves: 36
missed, 43 hit but not returned, 121 returned) were mostly not reach. In 47 serves the
driver's safety filter fell behind the stroke it was streamed, 0.15–0.35 m from the planned
hit (all 47 failed); in 36 the planner's own setpoint was > 3 cm off the plan at the hit
(26 failed); of the 117 strokes on plan 102 returned. The filter's lag: each cycle it plans
with Ruckig from its state to the streamed target, time-synchronised across joints; with
target accelerations near the limits (≥ 0.85 of them) a plan whose per-joint minimum
durations are all one cycle came out 0.5 s long (a blocked interval of the
synchronisation), so the filter's output slowed while the reference sped on. A ramp at
``accel_fraction`` 0.7 and ``jerk_fraction`` 0.6 of the limits keeps the targets away from
that: 3 such serves of 200 instead of 47. Scanned with a 55° fit (first 100 serves):
0.6 / 0.5 61 %, 0.7 / 0.6 72 %, 0.8 / 0.6 78 % (the default), 0.8 / 0.65 and 0.8 / 0.7
77 %, 0.85 / 0.7 70 %.
"""

from __future__ import annotations

import numpy as np

from birdie.control.basis import RbfBasis
from birdie.drivers.wam.keepout import KeepOut
from birdie.drivers.wam.limits import LimitArrays
from birdie.harness.ik_policy_config import MakerConfig

#: Basis of the default stroke ProMP: wide Gaussians (overlap 0.9, centres 0.1 beyond each
#: end) fit these strokes exactly and keep their jerk (≈ 13 rad/s³ on the fitted mean).
STROKE_BASIS = RbfBasis.from_overlap(n_basis=25, overlap=0.9, margin=0.1)


def ramp_time(qd_hit: np.ndarray, limits: LimitArrays, config: MakerConfig) -> float:
    """Duration [s] of the stroke's speed-up to q̇_hit (and of its slow-down after): the
    shortest with the cubic velocity profile inside ``accel_fraction`` of the acceleration
    limits (peak 1.5 |q̇| / t) and ``jerk_fraction`` of the jerk limits (peak 6 |q̇| / t²),
    at least ``min_ramp_s`` and at most the time to the hit."""
    speed = np.abs(qd_hit)
    by_acceleration = np.max(1.5 * speed / (config.accel_fraction * limits.acceleration))
    by_jerk = np.sqrt(np.max(6.0 * speed / (config.jerk_fraction * limits.jerk)))
    t_hit = config.hit_phase * config.duration_s
    return float(min(t_hit, max(config.min_ramp_s, by_acceleration, by_jerk)))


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
