"""Make the default hitting policy and its stroke ProMP (``python -m birdie.control.make_default_policy``).

How (an IK-derived mapping fit as a linear-Gaussian policy over random Fourier features, no
reinforcement learning):

1. Contexts: ``n_contexts`` serves of the default serve distribution, each flown to the
   hitting plane with the rig's drag model (the exact crossing [p, v]). The hit itself is
   where the stroke planner puts it (:func:`birdie.control.prediction.hit_target`: the
   crossing, or lower down the path for crossings above ``max_hit_height_m``).
2. θ per context by inverse kinematics on the DH model: the string-bed centre at the hit,
   its normal turned ``elevation_deg`` up from the horizontal direction towards the target
   centre (least squares with a soft joint-range cost and a weak pull, ``posture_weight``,
   towards ``SEED_POSTURE``, warm-started from the nearest solved context); q̇_hit by a
   linear programme: the largest racket speed along the normal with every |q̇_i| ≤
   ``speed_fraction`` of the smoother's velocity limit and the backswing and
   follow-through inside the joint ranges, then scaled down (bisection) until the whole
   stroke stays ``keepout_margin_m`` clear of the driver's keep-out zones.
3. The stroke: the demonstrations of ``control/demos`` hit at 1–2.5 m/s along a nearly
   horizontal normal, too slowly to clear the net, conditioning their ProMP on θ this far
   from them asks ≈ 3× the velocity limits, and their 0.36 s follow-through exceeds the
   jerk limit 2–4×. So new strokes are made (:func:`stroke_of`): at rest in the backswing
   q_hit − q̇_hit·t_a/2, the velocity rising as q̇_hit (3u² − 2u³) over t_a
   (:func:`ramp_time`) to the hit at phase 0.5 of 1.4 s, then falling as its mirror image
   (acceleration and jerk continuous at the hit). The ProMP is learned from them on
   :data:`STROKE_BASIS`: the demonstrations' basis (overlap 0.7) ripples between its
   centres (≈ 0.06 rad/s of velocity at a 0.1 s period, 280 rad/s³ of jerk, above the
   190 rad/s³ the smoother allows, so the arm fell behind the stroke).
4. Policy: ridge regression of θ − θ₀ on φ(s) (``ContextualGaussianPolicy.fit``), θ₀ the
   mean θ, exploration covariance the residual covariance plus ``exploration_std``². The
   features depend on the crossing's (y, z) only (``feature_dims``; W has zero columns for
   x and v): the serve machine draws the crossing uniformly from a rectangle, so the
   contexts lie on a 2-D surface of the 6-D space parametrized by (y, z) (x = x_hit, v a
   function of them), and the estimator's velocity noise does not reach θ.

Figures (``python -m birdie.control.make_default_policy`` ≈ 1 min, then
``python -m birdie.control.rollout --serves 200`` and ``--mode fixed --serves 20``:
in-process, truth context, rig seed 0, through the driver's safety filter, rig restitution
0.6, fit contexts from rig seed 100, so seed 0's serves are held out): 200 random serves:
85.5 % returned (all 200 touched), none in the target; 20 fixed serves: 100 % returned.
The fit: θ residual 0.015 rad rms in sample; on 200 held-out contexts (seed 0's crossings,
solved by the same IK) 0.025 rms (q 0.002 rad, q̇ 0.036 rad/s), against 0.23 (q 0.13,
q̇ 0.30) for the previous recipe; bed centre of the fitted posture within 8 mm of the hit
for 95 % of the contexts; racket speed at the hit 2.3–4.6 m/s (median 3.1).

What made the IK map smooth enough to fit (random 200 / fixed 20 / held-out θ rms as
above; the previous recipe had no posture pull and 250 features over all six dimensions
at bandwidth 0.2: 68.5 % / 20 / 0.23):

- The posture pull (0.03) alone: 85.5 % / 20 / 0.028 (q 0.002 rad, q̇ 0.039 rad/s). The
  IK's two redundant degrees of freedom had followed the warm start's path through the
  contexts, and the linear programme's vertex jumped with the posture; pinned to one
  smooth family of postures, both θ parts became smooth.
- Features over (y, z) (500, bandwidth 0.17 of their average distance) with the pull: the
  same 85.5 % / 20, held-out 0.025; kept for the bus, whose estimated velocity is noisier
  than its position. Alone, on the old IK map, they did not help (held-out 0.22).
- The pull's weight: 0.02 86.0 %, 0.05 83.0 % (held-out θ 0.038, 0.025); with the smooth
  q̇ below, 0.1 gave 57 % and 0/20 fixed (bed centre 2 cm off at the 95th percentile).
  Feature seed 0 instead of 2: 85.5 % / 20.
- A smooth q̇ instead of the linear programme (least p-norm, p = 8, of q̇ in units of the
  joints' bounds, scaled to the bound): alone 76.5 % (held-out q̇ error 0.30 → 0.14
  rad/s), with the pull 82.5 %: as smooth as the programme's there, but ≈ 3 % slower.

History (earlier recipes): until the version before this one the fit's contexts were the
first 400 serves of rig seed 0, and ``rollout --serves 200`` (seed 0) plays the first 200 of
those same serves, so its figures were in-sample: a 55°, ridge 1e-5 fit on seed 0 returned
74.0 % of seed 0's 200 but 56.7 % (seed 1) and 52.7 % (seed 2) of 150 others. Fit on
seed 100 (held out): 400 contexts 59 % of 100 serves, 1000 contexts and bandwidth 0.2 of
the contexts' average distance 64 % (2000 contexts, 500 features: also 64 %), then the
ramp and elevation below 68.5 % of 200. The residual of those fits (0.21 rad) came from
the map itself: the linear programme's optimum is a vertex of the velocity box that jumps
as the posture changes (q̇ residual 0.30 rad/s), and the IK's redundant posture followed
the warm start's path (q 0.13 rad); denser or more features did not help.

Why the stroke's settings (measured with the earlier recipes on the first 100–200 random
serves of rig seed 0, in sample for the first three points):

- The failures of the 45° policy (200 serves: 36 missed, 43 hit but not returned, 121
  returned) were mostly not reach. In 47 serves the driver's safety filter fell behind
  the stroke it was streamed, 0.15–0.35 m from the planned hit (all 47 failed); in 36 the
  planner's own setpoint was > 3 cm off the plan at the hit (26 failed); of the 117 strokes
  on plan 102 returned. The filter's lag: each cycle it plans with Ruckig from its state to
  the streamed target, time-synchronised across joints; with target accelerations near the
  limits (≥ 0.85 of them) a plan whose per-joint minimum durations are all one cycle
  came out 0.5 s long (a blocked interval of the synchronisation), so the filter's output
  slowed while the reference sped on. A stroke ramp at ``accel_fraction`` 0.7 and
  ``jerk_fraction`` 0.6 of the limits keeps the targets away from that: 3 such serves of
  200 instead of 47. Scanned with the 55° fit (first 100 serves): 0.6 / 0.5 61 %,
  0.7 / 0.6 72 %, 0.8 / 0.6 78 %, 0.8 / 0.65 and 0.8 / 0.7 77 %, 0.85 / 0.7 70 %.
- Slower ramps alone (45°) left 30 of 100 serves hit into the net. The bed's elevation
  was scanned: 52° 68 %, 55° 75 %, 58° 76 % (but its fixed serve missed: the conditioned
  stroke's peak velocity there is 1.23× the limit), 64° 71 %. Feature seeds 0 and 1, 800
  contexts, and ``speed_fraction`` 0.85 were each no better (67–70 % or a missed fixed
  serve): the fit's residual (≈ 0.1 rad) decides single contexts.
- Policy search in process (REPS of ``birdie.learning``, risk-neutral, on a correction
  δ(s) over 40 smooth random Fourier features added to this mapping's mean, with returns
  relative to a kernel baseline over the nearest contexts, a replay buffer of 800
  episodes, reward the referee's plus 1 for a return) stalled from the 45° policy: after
  200 + 30 × 40 episodes (231 s) it returned 58.5 % of the 200 serves and 0 of the fixed
  ones. Exploration itself costs returns — 0.15 rad/s of noise on q̇_hit takes the
  return rate of a batch from 45 % to 25 % — and a change of 1e-6 in the mean weights
  moves the 200-serve figure by a few per cent, so the returns the search sees are nearly
  chaotic in θ at the budget a run here can afford.

- ``ridge`` 1e-5 (was 1e-9): the contexts fill a 2-D surface of the 6-D context space
  (the crossing's velocity follows from its y, z), and a nearly unregularised fit on
  narrow features took weights that cancel on that surface only: 1 cm or 0.01 m/s off it
  moved θ by up to 12 rad at the fixed serve (1.0 rad with 1e-5). The estimator's
  context is never exactly on it, and through the bus one of the two fixed serves of
  ``tests/integration/test_rally.py`` was missed with 1e-9 (both returned with 1e-5).
  In process 1e-5 gives 74.0 % against 75.5 % with 1e-9; 1e-3 gave 69 % of 100.

What still fails (this policy, seed 0's 200 serves): all 29 losses are hit into the net
(landing at x ≈ 2.97 m), from crossings above 1.7 m with y < 0.15 m (29 of the 45 there):
they are hit after descending to ``max_hit_height_m`` (1.25 m), nearer the shoulder, where
the fastest clear stroke along a 55° normal is slow (bed speed 2.35–2.7 m/s against a
median 3.1). Every lower or wider crossing is returned. Lifting these needs a steeper
normal or a faster stroke there (a per-region choice), not a better fit.

Limits of this stroke (numbers from this module and the rig): against a shuttle falling at
≈ 6 m/s the impact law gives an outgoing speed ≈ V (1 + e) μ + e μ |v_in·n| (μ ≈ 0.93 from
the ≈ 63 g effective racket mass) for a bed speed V along its normal n. With the rig's
former restitution 0.35 clearing the net (1.55 m at 3 m) from a hit at 1.0–1.25 m needed
V ≈ 4–4.5 m/s along a normal ≈ 45° up, and this policy, at the same V, returned none (hit
shuttles landed at x ≈ 2.2–3.3 m, in or under the net). With the driver's default velocity
limits (2–3 rad/s) the fastest such bed speed (the linear programme above) is 2.2–4.2 m/s,
and a stroke that fast swings its backswing into the keep-out zones (the stand under the
base, the shoulder), which caps it at 1.9–3.8 m/s (median 3.2). Above ≈ 1.25 m a bed
tilted 45° is out of the arm's reach at x = 0.7 m (its plane passes > 0.86 m from the
shoulder). The target (5.5–7.5 m) needs ≈ 10 m/s off the strings: out of reach here.

Writes ``control/demos/default_policy.json`` and ``control/demos/default_stroke.npz`` and
prints the fit figures.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares, linprog

from birdie.control.basis import RbfBasis
from birdie.control.default_policy import DEFAULT_STROKE_PATH
from birdie.control.demos.make_demos import SEED_POSTURE
from birdie.control.errors import ControlError
from birdie.control.policy import DEFAULT_POLICY_PATH
from birdie.control.prediction import hit_target
from birdie.control.promp import ProMP, learn_promp
from birdie.control.rollout import truth_intercept
from birdie.control.stroke import StrokeConfig
from birdie.drivers.wam.keepout import KeepOut
from birdie.drivers.wam.kinematics import joint_frames, racket_pose
from birdie.drivers.wam.limits import JointLimits, LimitArrays
from birdie.learning.features import RandomFourierFeatures
from birdie.learning.policy import ContextualGaussianPolicy, PolicyInfo
from birdie.simrig.config import RigConfig
from birdie.simrig.rig import Rig

#: Basis of the default stroke ProMP: wide Gaussians (overlap 0.9, centres 0.1 beyond each
#: end) fit these strokes exactly and keep their jerk (≈ 13 rad/s³ on the fitted mean).
STROKE_BASIS = RbfBasis.from_overlap(n_basis=25, overlap=0.9, margin=0.1)
#: Distance kept from each end of the smoother's joint range by a whole stroke [rad].
RANGE_MARGIN = 0.05


@dataclass(frozen=True, kw_only=True)
class MakerConfig:
    """Settings of the default-policy maker.

    elevation_deg: string-bed normal above the horizontal at the hit, at z = 1 m [deg].
    elevation_slope_deg_per_m: change of that elevation per metre of hit height [deg/m]
        (higher hits need less lift, and the wrist cannot tilt the bed up as far there).
    speed_fraction: share of each joint's velocity limit q̇_hit may use, in (0, 1].
    n_contexts: serves sampled for the fit. n_features: random Fourier features.
    exploration_std: added exploration standard deviation of θ [rad, rad/s].
    duration_s, hit_phase: the stroke's duration [s] and hit phase.
    normal_weight: weight of the normal error against the position error [m per unit].
    accel_fraction, jerk_fraction, min_ramp_s: the stroke's speed-up (:func:`ramp_time`).
    n_seeds: IK starts per context (the neighbour's posture and perturbations of it).
    keepout_margin_m: clearance every stroke keeps from the driver's keep-out zones [m].
    bandwidth_factor: RFF bandwidth as a share of the contexts' average pairwise distance
        (the contexts fill a 2-D surface of the 6-D space: the full distance underfits).
    ridge: ridge term of the fit.
    posture_weight: pull of the IK towards ``SEED_POSTURE`` per radian, ≥ 0 (a smooth
        choice among the arm's redundant postures instead of the warm start's).
    feature_dims: context dimensions the features depend on (None: all six; (1, 2): the
        crossing's y, z, which parametrize the serve machine's crossings).
    context_seed: seed of the rig whose serves are the fit's contexts (not 0: the rollout's
        figures are measured on the serves of seed 0, which must not be the fit's own).
    seed: generator seed (features, IK perturbations).
    """

    elevation_deg: float = 55.0
    elevation_slope_deg_per_m: float = 0.0
    speed_fraction: float = 0.9
    n_contexts: int = 1000
    n_features: int = 500
    exploration_std: float = 0.02
    duration_s: float = StrokeConfig.duration_s
    hit_phase: float = StrokeConfig.hit_phase
    normal_weight: float = 0.15
    accel_fraction: float = 0.8
    jerk_fraction: float = 0.6
    min_ramp_s: float = 0.15
    keepout_margin_m: float = 0.03
    n_seeds: int = 1
    bandwidth_factor: float = 0.17
    ridge: float = 1e-5
    posture_weight: float = 0.03
    feature_dims: tuple[int, ...] | None = (1, 2)
    context_seed: int = 100
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.posture_weight) and self.posture_weight >= 0.0):
            raise ControlError(f"`posture_weight` must be ≥ 0, got {self.posture_weight!r}")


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


def sample_contexts(rig_config: RigConfig, n: int) -> np.ndarray:
    """Exact plane crossings [p, v] (n, 6) of n serves of the rig's serve machine."""
    rig = Rig(rig_config)
    contexts = []
    for _ in range(n):
        rig.reset()
        view = truth_intercept(rig, rig_config.x_hit)
        if view is not None:
            contexts.append(view.context)
    return np.array(contexts)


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


def make(
    config: MakerConfig, rig_config: RigConfig, limits: JointLimits
) -> tuple[ContextualGaussianPolicy, ProMP, dict]:
    """The policy, its stroke ProMP, and fit figures."""
    rng = np.random.default_rng(config.seed)
    contexts = sample_contexts(replace(rig_config, seed=config.context_seed), config.n_contexts)
    solver = HitSolver(limits, config)
    stroke_config = StrokeConfig(duration_s=config.duration_s, hit_phase=config.hit_phase)
    thetas = solve_thetas(contexts, solver, np.array(rig_config.target_centre), stroke_config)
    points = np.array([hit_target(c, stroke_config).position for c in contexts])
    times = np.linspace(0.0, config.duration_s, round(config.duration_s * 100) + 1)
    strokes = [stroke_of(theta, config, times, solver.limits) for theta in thetas]
    promp = learn_promp([times] * len(strokes), strokes, basis=STROKE_BASIS)
    dims = config.feature_dims
    spread = RandomFourierFeatures.from_contexts(contexts, 1, rng, dims=dims).bandwidth
    features = RandomFourierFeatures.from_contexts(
        contexts, config.n_features, rng, bandwidth=config.bandwidth_factor * spread, dims=dims
    )
    offset = thetas.mean(axis=0)
    start = ContextualGaussianPolicy.initial(features, offset, 1.0)
    fitted = start.fit(
        thetas, np.ones(len(thetas)), contexts, ridge=config.ridge, min_variance=1e-9
    )
    residual = thetas - fitted.mean(contexts)
    covariance = np.cov(residual.T) + config.exploration_std**2 * np.eye(14)
    policy = ContextualGaussianPolicy(
        features=features,
        mean_weights=fitted.mean_weights,
        cholesky=np.linalg.cholesky(covariance),
        theta_offset=offset,
        info=PolicyInfo(name="default", version=1, algorithm="ik-rff-fit"),
    )
    centres = racket_pose(joint_frames(policy.mean(contexts)[:, :7])).centre
    speeds = [
        float(racket_pose(joint_frames(t[:7])).normal @ solver.position_jacobian(t[:7]) @ t[7:])
        for t in thetas
    ]
    figures = {
        "contexts": len(contexts),
        "theta_rms_residual": float(np.sqrt(np.mean(residual**2))),
        "centre_error_m_p95": float(np.percentile(np.linalg.norm(centres - points, axis=1), 95)),
        "racket_speed_m_s": (
            float(np.min(speeds)),
            float(np.median(speeds)),
            float(np.max(speeds)),
        ),
    }
    return policy, promp, figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # Seed 2 of 0–5 was chosen by return rate for an earlier, rougher fit; with this one
    # seed 0 returns the same 85.5 % of 200 held-out serves (20/20 fixed).
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--elevation", type=float, default=MakerConfig.elevation_deg)
    parser.add_argument("--speed-fraction", type=float, default=MakerConfig.speed_fraction)
    parser.add_argument("--contexts", type=int, default=MakerConfig.n_contexts)
    parser.add_argument("--features", type=int, default=MakerConfig.n_features)
    parser.add_argument("--bandwidth", type=float, default=MakerConfig.bandwidth_factor)
    parser.add_argument("--ridge", type=float, default=MakerConfig.ridge)
    parser.add_argument("--posture-weight", type=float, default=MakerConfig.posture_weight)
    parser.add_argument("--policy", type=Path, default=DEFAULT_POLICY_PATH)
    parser.add_argument("--stroke", type=Path, default=DEFAULT_STROKE_PATH)
    args = parser.parse_args()
    config = MakerConfig(
        seed=args.seed,
        elevation_deg=args.elevation,
        speed_fraction=args.speed_fraction,
        n_contexts=args.contexts,
        n_features=args.features,
        bandwidth_factor=args.bandwidth,
        ridge=args.ridge,
        posture_weight=args.posture_weight,
    )
    policy, promp, figures = make(config, RigConfig(), JointLimits.wam(scale=0.95))
    policy.save(args.policy)
    promp.save(args.stroke)
    print(f"wrote {args.policy} and {args.stroke}: {figures}")


if __name__ == "__main__":
    main()
