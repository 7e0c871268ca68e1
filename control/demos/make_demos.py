"""Generate the hitting-stroke demonstrations shipped as ``strokes.npz``.

Each stroke starts at rest in a backswing posture, brings the racket's string-bed centre to
a hitting point on the plane x = x_hit (world frame, ``birdie.bus.frames``) with a racket
velocity towards the net (+x, slightly up), then follows through to rest. Hitting postures
come from inverse kinematics on the WAM's DH forward kinematics
(``birdie.drivers.wam.kinematics``): the string-bed centre exactly (damped least squares),
and in its null space the string-bed normal turned towards the net as far as the joint
ranges allow (10°–60° off on the shipped grid). The joint velocity at the hit is the
limit-weighted least-norm one giving the racket velocity. Each segment is a quintic in time
(rest → hit → rest, continuous up to acceleration). Strokes that would leave the WAM's
default limits (drivers.wam.limits) are slowed down until they fit.

Run ``python -m birdie.control.demos.make_demos`` to rewrite the file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from birdie.bus import frames as world
from birdie.control.errors import ControlError
from birdie.drivers.wam.kinematics import joint_frames, racket_pose
from birdie.drivers.wam.limits import JointLimits

OUTPUT = Path(__file__).with_name("strokes.npz")

#: IK seed for the centre of the hitting area (found by a multi-start search of this IK):
#: string bed within ≈ 20° of facing the net, every joint inside 70 % of its range.
SEED_POSTURE = np.array([-1.31, 1.33, 1.58, 1.58, -2.16, -1.0, -0.19])
#: Where the string-bed centre starts, at rest, relative to the hitting point [m]:
#: behind it (away from the net) and below it, a backswing.
BACKSWING = np.array([-0.25, 0.0, -0.1])
#: Pull of the backswing posture towards the hitting posture in the IK (short strokes).
ANCHOR_WEIGHT = 1.0
#: Slowest racket speed at the hit a stroke may be slowed down to [m/s].
MIN_RACKET_SPEED = 0.6
NET_NORMAL = np.array([1.0, 0.0, 0.0])
#: Scale of the string-bed normal in the task vector (its Jacobian rows) [m per unit].
NORMAL_WEIGHT = 0.3
#: Weight of the joint-range cost Σ u⁸ (u: position scaled to [−1, 1] over the range)
#: against the normal misalignment in the IK's secondary objective.
RANGE_WEIGHT = 0.5
#: Fraction of each joint range's half-width about its middle a stroke may use (the range
#: is already 5° inside the mechanical stops, drivers.wam.limits).
RANGE_MARGIN = 0.9
#: Fraction of each velocity and acceleration limit a stroke may use.
LIMIT_MARGIN = 0.85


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
    *,
    face_net: bool = True,
    anchor_weight: float = 0.0,
    iterations: int = 1500,
) -> np.ndarray:
    """Joint positions (7,) putting the string-bed centre at `point` (3,) [m].

    Primary task: the centre, by damped least squares. Secondary, by gradient descent in
    the primary task's null space: turn the string-bed normal towards +x (the net) if
    `face_net`, stay away from the ends of the joint ranges and, with `anchor_weight` > 0,
    close to `seed`.
    """
    low, high = np.array(limits.position_min), np.array(limits.position_max)
    middle, half_range = 0.5 * (low + high), 0.5 * (high - low)
    q = seed.copy()
    for _ in range(iterations):
        current = task(q[None])[0]
        jacobian = task_jacobian(q)
        position_jacobian, normal_jacobian = jacobian[:3], jacobian[3:]
        error = point - current[:3]
        normal_error = NORMAL_WEIGHT * NET_NORMAL - current[3:]
        primary = position_jacobian.T @ np.linalg.solve(
            position_jacobian @ position_jacobian.T + 1e-6 * np.eye(3), error
        )
        null = np.eye(7) - np.linalg.pinv(position_jacobian) @ position_jacobian
        scaled = (q - middle) / half_range
        gradient = (
            -float(face_net) * normal_jacobian.T @ normal_error
            + RANGE_WEIGHT * 8.0 * scaled**7 / half_range
            + anchor_weight * (q - seed)
        )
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
    """Position, velocity and acceleration (n, 7) of a quintic at times s (n,)."""
    powers = np.arange(6)
    basis = s[:, None] ** powers
    velocity = np.zeros_like(basis)
    velocity[:, 1:] = powers[1:] * s[:, None] ** (powers[1:] - 1)
    accel = np.zeros_like(basis)
    accel[:, 2:] = powers[2:] * (powers[2:] - 1) * s[:, None] ** (powers[2:] - 2)
    return basis @ coefficients, velocity @ coefficients, accel @ coefficients


def stroke(
    q_start: np.ndarray,
    q_hit: np.ndarray,
    qd_hit: np.ndarray,
    *,
    hit_phase: float,
    duration: float,
    times: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, q̇, q̈ (n, 7) of a rest → hit → rest stroke at times (n,) in [0, duration] [s]."""
    t_hit = hit_phase * duration
    follow = duration - t_hit
    q_end = q_hit + 0.5 * qd_hit * follow  # coasting to rest under constant deceleration
    approach = quintic((q_start, np.zeros(7)), (q_hit, qd_hit), t_hit)
    through = quintic((q_hit, qd_hit), (q_end, np.zeros(7)), follow)
    before = times <= t_hit
    parts = [evaluate(approach, times[before]), evaluate(through, times[~before] - t_hit)]
    return tuple(np.vstack([a, b]) for a, b in zip(*parts, strict=True))


def within_limits(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, limits: JointLimits) -> bool:
    """Whether a stroke stays in the middle RANGE_MARGIN of every joint range and below
    LIMIT_MARGIN of every velocity and acceleration limit."""
    arrays = limits.arrays()
    middle = 0.5 * (arrays.position_min + arrays.position_max)
    half_range = 0.5 * (arrays.position_max - arrays.position_min)
    return bool(
        np.all(np.abs(q - middle) <= RANGE_MARGIN * half_range)
        and np.all(np.abs(qd) <= LIMIT_MARGIN * arrays.velocity)
        and np.all(np.abs(qdd) <= LIMIT_MARGIN * arrays.acceleration)
    )


def make_strokes(
    *,
    seed: int = 0,
    n_y: int = 4,
    n_z: int = 4,
    duration: float = 1.2,
    hit_phase: float = 0.7,
    rate: float = 100.0,
    racket_speed: float = 2.5,
) -> dict[str, np.ndarray]:
    """Strokes to a grid of n_y × n_z hitting points on x = x_hit, y ∈ [−0.5, 0.5] m,
    z ∈ [1.0, 2.0] m, sampled at `rate` [Hz]. Returns the arrays written to strokes.npz."""
    rng = np.random.default_rng(seed)
    limits = JointLimits()
    times = np.linspace(0.0, duration, round(duration * rate) + 1)
    strokes: dict[str, list[np.ndarray]] = {
        key: [] for key in ("hit_points", "hit_racket_velocities", "q", "q_hit", "qd_hit")
    }
    # A snake through the grid, each IK seeded by its neighbour's solution: neighbouring
    # strokes stay on the same branch of the redundant arm's solutions.
    q_seed = SEED_POSTURE
    for row, z in enumerate(np.linspace(2.0, 1.0, n_z)):
        ys = np.linspace(0.5, -0.5, n_y)
        for y in ys if row % 2 == 0 else ys[::-1]:
            point = np.array([world.DEFAULT_X_HIT, y, z])
            q_hit = q_seed = solve_ik(point, q_seed, limits)
            q_start = solve_ik(
                point + BACKSWING, q_hit, limits, face_net=False, anchor_weight=ANCHOR_WEIGHT
            )
            direction = NET_NORMAL + np.array([0.0, rng.uniform(-0.1, 0.1), rng.uniform(0.1, 0.3)])
            speed = racket_speed * rng.uniform(0.85, 1.15)
            while True:
                velocity = speed * direction / np.linalg.norm(direction)
                qd_hit = hit_velocity(q_hit, velocity, limits)
                q, qd, qdd = stroke(
                    q_start, q_hit, qd_hit, hit_phase=hit_phase, duration=duration, times=times
                )
                if within_limits(q, qd, qdd, limits):
                    break
                speed *= 0.95
                if speed < MIN_RACKET_SPEED:
                    arrays = limits.arrays()
                    raise ControlError(
                        f"no stroke to {point} within the limits at ≥ {MIN_RACKET_SPEED} m/s:"
                        f" peak |q̇|/limit {(np.abs(qd).max(axis=0) / arrays.velocity).round(2)},"
                        f" |q̈|/limit {(np.abs(qdd).max(axis=0) / arrays.acceleration).round(2)}"
                    )
            for key, value in zip(strokes, (point, velocity, q, q_hit, qd_hit), strict=True):
                strokes[key].append(value)
    arrays = {key: np.array(values) for key, values in strokes.items()}
    return {
        "times": times,
        "hit_phase": np.array(hit_phase),
        "seed": np.array(seed),
        **arrays,
    }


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
