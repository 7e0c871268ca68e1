"""Make the default hitting policy and its stroke ProMP (``python -m birdie.harness.make_ik_policy``).

How (an IK-derived mapping fit as a linear-Gaussian policy over random Fourier features, no
reinforcement learning), with settings :class:`~birdie.harness.ik_policy_config.MakerConfig`:

1. Contexts (:func:`sample_contexts`): ``n_contexts`` serves of the default serve
   distribution, each flown to the hitting plane with the rig's drag model (the exact
   crossing [p, v]).
2. θ = [q_hit, q̇_hit] per context (:mod:`birdie.harness.hit_solver`): inverse kinematics
   of the hit with the string-bed normal ``elevation_deg`` up towards the target centre and
   a weak pull, ``posture_weight``, towards ``SEED_POSTURE``; q̇_hit by a linear programme
   (the fastest racket speed along the normal within ``speed_fraction`` of the velocity
   limits), scaled down until the stroke keeps clear of the driver's keep-out zones.
3. The stroke (:mod:`birdie.harness.nominal_stroke`): a nominal stroke through each θ (a
   cubic-velocity ramp within ``accel_fraction`` / ``jerk_fraction`` of the limits to the
   hit at phase 0.5 of 1.4 s, and its mirror image), and the stroke ProMP learned from
   them on :data:`~birdie.harness.nominal_stroke.STROKE_BASIS`.
4. Policy (:func:`make`): ridge regression of θ − θ₀ on φ(s)
   (``ContextualGaussianPolicy.fit``), θ₀ the mean θ, exploration covariance the residual
   covariance plus ``exploration_std``². The features depend on the crossing's (y, z) only
   (``feature_dims``; W has zero columns for x and v): the serve machine draws the crossing
   uniformly from a rectangle, so the contexts lie on a 2-D surface of the 6-D space
   parametrized by (y, z) (x = x_hit, v a function of them), and the estimator's velocity
   noise does not reach θ.

Figures (``python -m birdie.harness.make_ik_policy`` ≈ 1 min, then
``python -m birdie.harness.rollout --serves 200`` and ``--mode fixed --serves 20``:
in-process, truth context, rig seed 0, through the driver's safety filter, rig restitution
0.6, fit contexts from rig seed 100, so seed 0's serves are held out): 200 random serves:
85.5 % returned (all 200 touched), none in the target; 20 fixed serves: 100 % returned.
The fit: θ residual 0.015 rad rms in sample; on 200 held-out contexts (seed 0's crossings,
solved by the same IK) 0.025 rms (q 0.002 rad, q̇ 0.036 rad/s), against 0.23 (q 0.13,
q̇ 0.30) for the previous recipe; bed centre of the fitted posture within 8 mm of the hit
for 95 % of the contexts; racket speed at the hit 2.3–4.6 m/s (median 3.1).

What made the IK map smooth enough to fit (random 200 / fixed 20 / held-out θ rms as
above; the previous recipe had no posture pull and 250 features over all six dimensions
at bandwidth 0.2: 68.5 % / 20 / 0.23; why the pull works: :mod:`birdie.harness.hit_solver`):

- The posture pull (0.03) alone: 85.5 % / 20 / 0.028 (q 0.002 rad, q̇ 0.039 rad/s).
- Features over (y, z) (500, bandwidth 0.17 of their average distance) with the pull: the
  same 85.5 % / 20, held-out 0.025; kept for the bus, whose estimated velocity is noisier
  than its position. Alone, on the old IK map, they did not help (held-out 0.22).
- The pull's weight: 0.02 86.0 %, 0.05 83.0 % (held-out θ 0.038, 0.025); with the smooth
  q̇ below, 0.1 gave 57 % and 0/20 fixed (bed centre 2 cm off at the 95th percentile).
  Feature seed 0 instead of 2: 85.5 % / 20.
- A smooth q̇ instead of the linear programme (least p-norm, p = 8): alone 76.5 %, with
  the pull 82.5 %.

History (earlier recipes): until the version before this one the fit's contexts were the
first 400 serves of rig seed 0, and ``rollout --serves 200`` (seed 0) plays the first 200 of
those same serves, so its figures were in-sample: a 55°, ridge 1e-5 fit on seed 0 returned
74.0 % of seed 0's 200 but 56.7 % (seed 1) and 52.7 % (seed 2) of 150 others. Fit on
seed 100 (held out): 400 contexts 59 % of 100 serves, 1000 contexts and bandwidth 0.2 of
the contexts' average distance 64 % (2000 contexts, 500 features: also 64 %), then the
ramp and elevation below 68.5 % of 200. The residual of those fits (0.21 rad) came from
the IK map itself (:mod:`birdie.harness.hit_solver`); denser or more features did not help.

Why the stroke's settings (measured with the earlier recipes on the first 100–200 random
serves of rig seed 0, in sample for the first three points):

- The ramp's fractions of the limits (``accel_fraction`` 0.8, ``jerk_fraction`` 0.6) keep
  the driver's safety filter from falling behind the stroke: the measurements are in
  :mod:`birdie.harness.nominal_stroke`.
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

Limits of this stroke (numbers from the maker and the rig): against a shuttle falling at
≈ 6 m/s the impact law gives an outgoing speed ≈ V (1 + e) μ + e μ |v_in·n| (μ ≈ 0.93 from
the ≈ 63 g effective racket mass) for a bed speed V along its normal n. With the rig's
former restitution 0.35 clearing the net (1.55 m at 3 m) from a hit at 1.0–1.25 m needed
V ≈ 4–4.5 m/s along a normal ≈ 45° up, and this policy, at the same V, returned none (hit
shuttles landed at x ≈ 2.2–3.3 m, in or under the net). With the driver's default velocity
limits (2–3 rad/s) the fastest such bed speed (the linear programme of
:meth:`~birdie.harness.hit_solver.HitSolver.fastest`) is 2.2–4.2 m/s, and a stroke that
fast swings its backswing into the keep-out zones (the stand under the base, the
shoulder), which caps it at 1.9–3.8 m/s (median 3.2). Above ≈ 1.25 m a bed tilted 45° is
out of the arm's reach at x = 0.7 m (its plane passes > 0.86 m from the shoulder). The
target (5.5–7.5 m) needs ≈ 10 m/s off the strings: out of reach here.

Writes ``control/demos/default_policy.json`` and ``control/demos/default_stroke.npz``
(``--policy``, ``--stroke`` to write elsewhere) and prints the fit figures.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from birdie.control.default_policy import DEFAULT_STROKE_PATH
from birdie.control.policy import DEFAULT_POLICY_PATH
from birdie.control.prediction import hit_target
from birdie.control.promp import ProMP, learn_promp
from birdie.control.stroke import StrokeConfig
from birdie.drivers.wam.kinematics import joint_frames, racket_pose
from birdie.drivers.wam.limits import JointLimits
from birdie.harness.hit_solver import HitSolver, solve_thetas
from birdie.harness.ik_policy_config import MakerConfig
from birdie.harness.nominal_stroke import STROKE_BASIS, stroke_of
from birdie.harness.truth_context import truth_intercept
from birdie.learning.features import RandomFourierFeatures
from birdie.learning.policy import ContextualGaussianPolicy, PolicyInfo
from birdie.simrig.config import RigConfig
from birdie.simrig.rig import Rig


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
    """Make the default policy and stroke from the command line's settings, write both, and
    print the fit figures."""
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
