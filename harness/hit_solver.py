"""θ = [q_hit, q̇_hit] per hit for the default policy: IK with a posture pull, then q̇_hit.

For each context the hit is where the stroke planner puts it
(:func:`birdie.control.prediction.hit_target`: the crossing, or lower down the path for
crossings above ``max_hit_height_m``). On the DH model:

- q_hit (:meth:`HitSolver.posture`): least squares putting the string-bed centre at the
  hit and its normal ``elevation_deg`` up from the horizontal direction towards the target
  centre, with a soft joint-range cost and a weak pull, ``posture_weight``, towards
  ``SEED_POSTURE``, warm-started from the nearest solved context (:func:`solve_thetas`).
- q̇_hit (:meth:`HitSolver.fastest`): a linear programme, the largest racket speed along
  the normal with every |q̇_i| ≤ ``speed_fraction`` of the smoother's velocity limit and the
  backswing and follow-through (:mod:`birdie.harness.nominal_stroke`) inside the joint
  ranges, then scaled down (bisection, :func:`hit_theta`) until the whole stroke stays
  ``keepout_margin_m`` clear of the driver's keep-out zones. With the driver's default
  velocity limits (2–3 rad/s) the programme's bed speed is 2.2–4.2 m/s; a stroke that fast
  swings its backswing into the keep-out zones (the stand under the base, the shoulder),
  which caps it at 1.9–3.8 m/s (median 3.2; both along a normal ≈ 45° up).

Why the posture pull (fit figures in :mod:`birdie.harness.make_ik_policy`): without
it the fit's residual (0.21 rad; held out 0.23, q 0.13 rad, q̇ 0.30 rad/s) came from the
map itself. The IK's two redundant degrees of freedom followed the warm start's path
through the contexts, and the linear programme's optimum, a vertex of the velocity box,
jumped as the posture changed; denser or more features did not help. Pinned to one smooth
family of postures by the pull (0.03), both θ parts became smooth (held out, with features
over all six dimensions: 0.028 rad rms, q 0.002 rad, q̇ 0.039 rad/s). A smooth q̇ instead of the programme (least p-norm, p = 8, of
q̇ in units of the joints' bounds, scaled to the bound) took the held-out q̇ error from 0.30
to 0.14 rad/s without the pull; with the pull it is as smooth as the programme's there,
but ≈ 3 % slower.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares, linprog

from birdie.control.demos.make_demos import SEED_POSTURE
from birdie.control.errors import ControlError
from birdie.control.prediction import hit_target
from birdie.control.stroke import StrokeConfig
from birdie.drivers.wam.keepout import KeepOut
from birdie.drivers.wam.kinematics import joint_frames, racket_pose
from birdie.drivers.wam.limits import JointLimits
from birdie.harness.ik_policy_config import MakerConfig
from birdie.harness.nominal_stroke import clear_of_keepout, ramp_time

#: Distance kept from each end of the smoother's joint range by a whole stroke [rad].
RANGE_MARGIN = 0.05


class HitSolver:
    """Hitting postures and velocities on the DH model within joint limits.

    limits: the limits a stroke must respect (the smoother's). config: the maker's settings.
    """

    def __init__(self, limits: JointLimits, config: MakerConfig) -> None:
        self.limits = limits.arrays()
        self.config = config
        low, high = self.limits.position_min, self.limits.position_max
        self._middle, self._half = 0.5 * (low + high), 0.5 * (high - low)

    def normal(self, point: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Unit normal (3,) towards target (x, y) [m] from point (3,), elevated by elevation_deg."""
        horizontal = np.array([target[0] - point[0], target[1] - point[1], 0.0])
        horizontal /= np.linalg.norm(horizontal)
        config = self.config
        elevation = math.radians(
            config.elevation_deg + config.elevation_slope_deg_per_m * (point[2] - 1.0)
        )
        return math.cos(elevation) * horizontal + np.array([0.0, 0.0, math.sin(elevation)])

    def _residual(self, q: np.ndarray, point: np.ndarray, normal: np.ndarray) -> np.ndarray:
        pose = racket_pose(joint_frames(q))
        scaled = (q - self._middle) / self._half
        return np.concatenate(
            [
                pose.centre - point,
                self.config.normal_weight * (pose.normal - normal),
                0.05 * scaled**4,
                self.config.posture_weight * (q - SEED_POSTURE),
            ]
        )

    def posture(self, point: np.ndarray, normal: np.ndarray, seed: np.ndarray) -> np.ndarray:
        """q (7,) [rad] with the string-bed centre at point (3,) [m] and the normal (3,)."""
        low, high = self.limits.position_min + 0.05, self.limits.position_max - 0.05
        start = np.clip(seed, low + 1e-6, high - 1e-6)
        fit = least_squares(
            self._residual, start, args=(point, normal), bounds=(low, high), xtol=1e-12, ftol=1e-12
        )
        return fit.x

    def position_jacobian(self, q: np.ndarray, step: float = 1e-6) -> np.ndarray:
        """d centre / d q (3, 7) by central differences."""
        offsets = step * np.eye(7)
        plus = racket_pose(joint_frames(q + offsets)).centre
        minus = racket_pose(joint_frames(q - offsets)).centre
        return ((plus - minus) / (2.0 * step)).T

    def fastest(self, q: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, float]:
        """q̇ (7,) [rad/s] giving the largest racket speed [m/s] along direction (3,), unit."""
        jacobian = self.position_jacobian(q)
        bound = self.config.speed_fraction * self.limits.velocity
        # Backswing q − q̇·t_a/2 and follow-through q + q̇·t_a/2 inside the range, with the
        # longest ramp time t_a any q̇ within the bound can need.
        t_a = ramp_time(bound, self.limits, self.config)
        room_low = q - (self.limits.position_min + RANGE_MARGIN)
        room_high = (self.limits.position_max - RANGE_MARGIN) - q
        upper = np.minimum(bound, 2.0 * np.minimum(room_low, room_high) / t_a)
        lower = -upper
        lower, upper = np.minimum(lower, 0.0), np.maximum(upper, 0.0)
        cost = np.zeros(8)
        cost[-1] = -1.0
        solution = linprog(
            cost,
            A_eq=np.hstack([jacobian, -direction[:, None]]),
            b_eq=np.zeros(3),
            bounds=[(lo, hi) for lo, hi in zip(lower, upper, strict=True)] + [(0.0, None)],
        )
        if not solution.success:
            raise ControlError(f"no hitting velocity along {direction} at q = {q.round(3)}")
        return solution.x[:7], float(solution.x[-1])


def hit_theta(
    point: np.ndarray, normal: np.ndarray, seed: np.ndarray, solver: HitSolver, keepout: KeepOut
) -> tuple[np.ndarray, float]:
    """θ (14,) for one hit from one IK seed, and its racket speed along the normal [m/s]:
    the posture, the fastest q̇ (:meth:`HitSolver.fastest`), scaled down (bisection to 2 %)
    to the largest share whose whole stroke keeps clear of the keep-out zones (a fast
    stroke's backswing reaches the stand and the shoulder). Speed 0: no clear stroke, or the
    posture missed the point by more than 2 cm."""
    q = solver.posture(point, normal, seed)
    pose = racket_pose(joint_frames(q))
    qd, speed = solver.fastest(q, pose.normal)
    config, limits = solver.config, solver.limits
    if not clear_of_keepout(np.concatenate([q, qd]), config, keepout, limits):
        low, high = 0.0, 1.0
        while high - low > 0.02:
            middle = 0.5 * (low + high)
            if clear_of_keepout(np.concatenate([q, middle * qd]), config, keepout, limits):
                low = middle
            else:
                high = middle
        qd, speed = low * qd, low * speed
    if np.linalg.norm(pose.centre - point) > 0.02:
        speed = 0.0
    return np.concatenate([q, qd]), speed


def solve_thetas(
    contexts: np.ndarray, solver: HitSolver, target: np.ndarray, stroke: StrokeConfig
) -> np.ndarray:
    """θ (n, 14) per context (the hit at :func:`hit_target`): from the nearest solved
    neighbour's posture and ``n_seeds`` − 1 perturbations of it, the fastest clear stroke
    (the neighbour's own branch kept unless another is > 5 % faster: a smoother map)."""
    points = np.array([hit_target(context, stroke).position for context in contexts])
    order = np.argsort(contexts[:, 2])[::-1]
    keepout = KeepOut()
    rng = np.random.default_rng(solver.config.seed)
    thetas = np.zeros((len(contexts), 14))
    solved: list[int] = []
    for index in order:
        point = points[index]
        base = SEED_POSTURE
        if solved:
            near = min(solved, key=lambda j: float(np.linalg.norm(points[j] - point)))
            base = thetas[near, :7]
        normal = solver.normal(point, target)
        best, best_speed = hit_theta(point, normal, base, solver, keepout)
        for _ in range(solver.config.n_seeds - 1):
            seed = base + rng.normal(0.0, 0.4, 7)
            theta, speed = hit_theta(point, normal, seed, solver, keepout)
            if speed > 1.05 * best_speed:
                best, best_speed = theta, speed
        thetas[index] = best
        solved.append(int(index))
    return thetas
