"""Generate the hitting-stroke demonstrations shipped as ``strokes.npz``.

The demonstrated stroke is the underhand lift a player returns a serve with: the racket
held back at rest in a backswing, swung forward and up through a hitting point with the
string bed open ``ELEVATION_DEG`` above the horizontal towards the net, then slowed to
rest in a follow-through. The hitting points are a grid over the hitting area: the plane
x = x_hit (world frame, ``birdie.bus.frames``), y ∈ [−0.5, 0.5] m, z from 1.0 m up to the
stroke planner's highest hit (``StrokeConfig.max_hit_height_m``). No serve is looked at.

Each stroke, on the WAM's DH forward kinematics (``birdie.drivers.wam.kinematics``):

- the hitting posture by inverse kinematics: the string-bed centre exactly (damped least
  squares), and in its null space the normal turned towards the lift's direction, away
  from the ends of the joint ranges;
- the joint velocity at the hit, the limit-weighted least-norm one giving the racket a
  velocity along that direction at ``RACKET_SPEED`` × U(0.85, 1.15) (a demonstrator's
  spread), slowed down by 5 % steps until the whole stroke stays within
  ``LIMIT_MARGIN`` of the smoother's velocity, acceleration and jerk limits and
  ``KEEPOUT_MARGIN`` clear of the driver's keep-out zones;
- the swing (:func:`stroke`): at rest until the ramp time before the hit, a quintic to the
  hit state, its mirror image to rest after it.

Run ``python -m birdie.control.demos.make_demos`` to rewrite the file.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from birdie.bus import frames as world
from birdie.control.errors import ControlError
from birdie.control.stroke import StrokeConfig
from birdie.drivers.wam.keepout import KeepOut
from birdie.drivers.wam.kinematics import joint_frames, racket_pose
from birdie.drivers.wam.limits import JointLimits, LimitArrays

OUTPUT = Path(__file__).with_name("strokes.npz")

#: IK seed for the centre of the hitting area (found by a multi-start search of this IK):
#: string bed within ≈ 20° of facing the net, every joint inside 70 % of its range.
SEED_POSTURE = np.array([-1.31, 1.33, 1.58, 1.58, -2.16, -1.0, -0.19])
#: String-bed normal above the horizontal at the hit [deg]: the lift's open face.
ELEVATION_DEG = 55.0
#: Demonstrated racket speed at the hit before any slowing down [m/s].
RACKET_SPEED = 3.5
#: Slowest racket speed at the hit a stroke may be slowed down to [m/s].
MIN_RACKET_SPEED = 1.0
#: Scale of the string-bed normal in the task vector (its Jacobian rows) [m per unit].
NORMAL_WEIGHT = 0.3
#: Weight of the joint-range cost Σ u⁸ (u: position scaled to [−1, 1] over the range)
#: against the normal misalignment in the IK's secondary objective.
RANGE_WEIGHT = 0.5
#: Fraction of each joint range's half-width about its middle a stroke may use (the range
#: is already 5° inside the mechanical stops, drivers.wam.limits).
RANGE_MARGIN = 0.9
#: Fraction of each velocity, acceleration and jerk limit a stroke may use.
LIMIT_MARGIN = 0.9
#: Fractions of the acceleration and jerk limits the swing's ramp is planned for, and its
#: shortest duration [s] (:func:`ramp_time`).
ACCEL_FRACTION = 0.8
JERK_FRACTION = 0.6
MIN_RAMP_S = 0.15
#: Clearance every stroke keeps from the driver's keep-out zones [m].
KEEPOUT_MARGIN = 0.03


def lift_direction(elevation_deg: float = ELEVATION_DEG) -> np.ndarray:
    """Unit vector (3,) towards the net (+x), ``elevation_deg`` above the horizontal."""
    elevation = math.radians(elevation_deg)
    return np.array([math.cos(elevation), 0.0, math.sin(elevation)])


def task(q: np.ndarray) -> np.ndarray:
    """String-bed centre [m] and weighted normal for joint positions (n, 7): (n, 6)."""
    pose = racket_pose(joint_frames(q))
    return np.concatenate([pose.centre, NORMAL_WEIGHT * pose.normal], axis=-1)


def task_jacobian(q: np.ndarray, step: float = 1e-7) -> np.ndarray:
    """d task / d q (6, 7) by central differences on the DH forward kinematics."""
    offsets = step * np.eye(7)
    plus, minus = task(q + offsets), task(q - offsets)
    return ((plus - minus) / (2.0 * step)).T


def solve_ik(
    point: np.ndarray,
    seed: np.ndarray,
    limits: JointLimits,
    normal: np.ndarray,
    *,
    iterations: int = 1500,
) -> np.ndarray:
    """Joint positions (7,) putting the string-bed centre at `point` (3,) [m].

    Primary task: the centre, by damped least squares. Secondary, by gradient descent in
    the primary task's null space: turn the string-bed normal towards `normal` (3,, unit)
    and stay away from the ends of the joint ranges.
    """
    low, high = np.array(limits.position_min), np.array(limits.position_max)
    middle, half_range = 0.5 * (low + high), 0.5 * (high - low)
    q = seed.copy()
    for _ in range(iterations):
        current = task(q[None])[0]
        jacobian = task_jacobian(q)
        position_jacobian, normal_jacobian = jacobian[:3], jacobian[3:]
        error = point - current[:3]
        normal_error = NORMAL_WEIGHT * normal - current[3:]
        primary = position_jacobian.T @ np.linalg.solve(
            position_jacobian @ position_jacobian.T + 1e-6 * np.eye(3), error
        )
        null = np.eye(7) - np.linalg.pinv(position_jacobian) @ position_jacobian
        scaled = (q - middle) / half_range
        gradient = -normal_jacobian.T @ normal_error + RANGE_WEIGHT * 8.0 * scaled**7 / half_range
        step = primary - 0.5 * null @ gradient
        largest = np.abs(step).max()
        q = q + step * min(1.0, 0.1 / largest)
        if np.linalg.norm(error) < 1e-9 and largest < 1e-7:
            break
    residual = np.linalg.norm(point - task(q[None])[0, :3])
    if residual > 1e-6 or np.any(np.abs(q - middle) > RANGE_MARGIN * half_range):
        raise ControlError(
            f"IK for hitting point {point} failed: residual {residual:.2e} m, q = {q.round(3)}"
        )
    return q


def hit_velocity(q: np.ndarray, racket_velocity: np.ndarray, limits: JointLimits) -> np.ndarray:
    """Joint velocity (7,) [rad/s] giving the string-bed centre `racket_velocity` (3,) [m/s]
    with the least Σ (q̇_i / s_i)², s_i = q̇max_i (1 − u_i²) where u_i ∈ [−1, 1] is the joint's
    place in its range: joints share the motion by their speed and the room they have left."""
    jacobian = task_jacobian(q)[:3]
    low, high = np.array(limits.position_min), np.array(limits.position_max)
    place = (q - 0.5 * (low + high)) / (0.5 * (high - low))
    weight = (np.array(limits.velocity) * (1.0 - place**2)) ** 2
    weighted = jacobian * weight
    return weighted.T @ np.linalg.solve(weighted @ jacobian.T, racket_velocity)


def ramp_time(
    qd_hit: np.ndarray,
    limits: LimitArrays,
    *,
    accel_fraction: float = ACCEL_FRACTION,
    jerk_fraction: float = JERK_FRACTION,
    min_ramp_s: float = MIN_RAMP_S,
    longest_s: float = math.inf,
) -> float:
    """Duration [s] of a swing's speed-up from rest to q̇_hit (and of its slow-down): the
    shortest whose velocity profile q̇_hit (3u² − 2u³) stays inside ``accel_fraction`` of
    the acceleration limits (peak 1.5 |q̇| / t) and ``jerk_fraction`` of the jerk limits
    (peak 6 |q̇| / t²), at least ``min_ramp_s`` and at most ``longest_s``."""
    speed = np.abs(qd_hit)
    by_acceleration = np.max(1.5 * speed / (accel_fraction * limits.acceleration))
    by_jerk = np.sqrt(np.max(6.0 * speed / (jerk_fraction * limits.jerk)))
    return float(min(longest_s, max(min_ramp_s, by_acceleration, by_jerk)))


def quintic(
    start: tuple[np.ndarray, np.ndarray], end: tuple[np.ndarray, np.ndarray], duration: float
) -> np.ndarray:
    """Coefficients (6, 7) of q(s) = Σ c_k s^k, s ∈ [0, duration], from (q, q̇) at both ends
    with zero acceleration there."""
    (q0, v0), (q1, v1) = start, end
    d = duration
    delta = q1 - q0 - v0 * d
    c3 = (10.0 * delta - 4.0 * d * (v1 - v0)) / d**3
    c4 = (-15.0 * delta + 7.0 * d * (v1 - v0)) / d**4
    c5 = (6.0 * delta - 3.0 * d * (v1 - v0)) / d**5
    return np.array([q0, v0, np.zeros(7), c3, c4, c5])


def evaluate(coefficients: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, ...]:
    """Position, velocity, acceleration and jerk (n, 7) of a quintic at times s (n,)."""
    powers = np.arange(6)
    rows = []
    for order in range(4):
        factor = np.ones(6)
        for k in range(order):
            factor = factor * np.maximum(powers - k, 0)
        exponent = np.maximum(powers - order, 0)
        rows.append((factor * s[:, None] ** exponent) @ coefficients)
    return tuple(rows)


def stroke(
    q_hit: np.ndarray,
    qd_hit: np.ndarray,
    *,
    ramp_s: float,
    hit_phase: float,
    duration: float,
    times: np.ndarray,
) -> tuple[np.ndarray, ...]:
    """q, q̇, q̈, q⃛ (n, 7) at times (n,) in [0, duration] [s] of a swing through the hit
    state at ``hit_phase``: at rest in the backswing q_hit − q̇_hit·ramp_s/2 until ramp_s
    before the hit, a quintic to (q_hit, q̇_hit), and after the hit its mirror image to rest
    at q_hit + q̇_hit·ramp_s/2 (with ramp_s the time to the hit: a swing from the start)."""
    t_hit = hit_phase * duration
    if not 0.0 < ramp_s <= min(t_hit, duration - t_hit) + 1e-12:
        raise ControlError(
            f"`ramp_s` must be in (0, {min(t_hit, duration - t_hit):.3f}] s, got {ramp_s!r}"
        )
    back, through = q_hit - 0.5 * qd_hit * ramp_s, q_hit + 0.5 * qd_hit * ramp_s
    speed_up = quintic((back, np.zeros(7)), (q_hit, qd_hit), ramp_s)
    slow_down = quintic((q_hit, qd_hit), (through, np.zeros(7)), ramp_s)
    before, after = times - (t_hit - ramp_s), times - t_hit
    approach = evaluate(speed_up, np.clip(before, 0.0, ramp_s))
    follow = evaluate(slow_down, np.clip(after, 0.0, ramp_s))
    swinging = (times <= t_hit)[:, None]
    waiting, resting = (before < 0.0)[:, None], (after > ramp_s)[:, None]
    q = np.where(swinging, approach[0], follow[0])
    out = [np.where(waiting, back, np.where(resting, through, q))]
    for order in range(1, 4):
        value = np.where(swinging, approach[order], follow[order])
        out.append(np.where(waiting | resting, 0.0, value))
    return tuple(out)


def within_limits(
    strokes: tuple[np.ndarray, ...], limits: JointLimits, keepout: KeepOut, times: np.ndarray
) -> bool:
    """Whether a stroke (q, q̇, q̈, q⃛) stays in the middle RANGE_MARGIN of every joint range,
    below LIMIT_MARGIN of every velocity, acceleration and jerk limit, and KEEPOUT_MARGIN
    clear of the keep-out zones (checked every 20 ms)."""
    q, qd, qdd, jerk = strokes
    arrays = limits.arrays()
    middle = 0.5 * (arrays.position_min + arrays.position_max)
    half_range = 0.5 * (arrays.position_max - arrays.position_min)
    if not (
        np.all(np.abs(q - middle) <= RANGE_MARGIN * half_range)
        and np.all(np.abs(qd) <= LIMIT_MARGIN * arrays.velocity)
        and np.all(np.abs(qdd) <= LIMIT_MARGIN * arrays.acceleration)
        and np.all(np.abs(jerk) <= LIMIT_MARGIN * arrays.jerk)
    ):
        return False
    every = max(1, round(0.02 / (times[1] - times[0])))
    for row in q[::every]:
        clearance = keepout.clearance(row)
        if min(clearance.world.min(), clearance.self.min()) < KEEPOUT_MARGIN:
            return False
    return True


def make_strokes(
    *,
    seed: int = 0,
    n_y: int = 7,
    n_z: int = 5,
    rate: float = 100.0,
    racket_speed: float = RACKET_SPEED,
) -> dict[str, np.ndarray]:
    """Strokes to a grid of n_y × n_z hitting points over the hitting area (module
    docstring), with the stroke planner's default timing, sampled at `rate` [Hz]. Returns
    the arrays written to strokes.npz."""
    rng = np.random.default_rng(seed)
    planner = StrokeConfig()
    duration, hit_phase = planner.duration_s, planner.hit_phase
    limits = JointLimits.wam(scale=0.95)  # the smoother's (control.smoothing)
    arrays = limits.arrays()
    keepout = KeepOut()
    top = planner.max_hit_height_m if planner.max_hit_height_m is not None else 2.0
    times = np.linspace(0.0, duration, round(duration * rate) + 1)
    t_hit = hit_phase * duration
    direction = lift_direction()
    strokes: dict[str, list[np.ndarray]] = {
        key: [] for key in ("hit_points", "hit_racket_velocities", "q", "q_hit", "qd_hit")
    }
    # A snake through the grid, each IK seeded by its neighbour's solution: neighbouring
    # strokes stay on the same branch of the redundant arm's solutions.
    q_seed = SEED_POSTURE
    for row, z in enumerate(np.linspace(top, 1.0, n_z)):
        ys = np.linspace(0.5, -0.5, n_y)
        for y in ys if row % 2 == 0 else ys[::-1]:
            point = np.array([world.DEFAULT_X_HIT, y, z])
            q_hit = q_seed = solve_ik(point, q_seed, limits, direction)
            speed = racket_speed * rng.uniform(0.85, 1.15)
            while True:
                velocity = speed * direction
                qd_hit = hit_velocity(q_hit, velocity, limits)
                ramp = ramp_time(qd_hit, arrays, longest_s=min(t_hit, duration - t_hit))
                motion = stroke(
                    q_hit,
                    qd_hit,
                    ramp_s=ramp,
                    hit_phase=hit_phase,
                    duration=duration,
                    times=times,
                )
                if within_limits(motion, limits, keepout, times):
                    break
                speed *= 0.95
                if speed < MIN_RACKET_SPEED:
                    _, qd, qdd, _ = motion
                    raise ControlError(
                        f"no stroke to {point} within the limits at ≥ {MIN_RACKET_SPEED} m/s:"
                        f" peak |q̇|/limit {(np.abs(qd).max(axis=0) / arrays.velocity).round(2)},"
                        f" |q̈|/limit {(np.abs(qdd).max(axis=0) / arrays.acceleration).round(2)}"
                    )
            for key, value in zip(
                strokes, (point, velocity, motion[0], q_hit, qd_hit), strict=True
            ):
                strokes[key].append(value)
    out = {key: np.array(values) for key, values in strokes.items()}
    return {"times": times, "hit_phase": np.array(hit_phase), "seed": np.array(seed), **out}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("-o", "--output", type=Path, default=OUTPUT)
    args = parser.parse_args()
    strokes = make_strokes(seed=args.seed)
    np.savez_compressed(args.output, **strokes)
    speeds = np.linalg.norm(strokes["hit_racket_velocities"], axis=1)
    print(
        f"wrote {len(strokes['q'])} strokes to {args.output} "
        f"({args.output.stat().st_size / 1024:.0f} kB), racket speed at hit "
        f"{speeds.min():.2f}–{speeds.max():.2f} m/s"
    )


if __name__ == "__main__":
    main()
