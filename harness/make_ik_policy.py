"""Make the inverse-kinematics baseline policy and its stroke ProMP (``python -m birdie.harness.make_ik_policy``).

The baseline is not learned: it fits, on the rig's *truth*, an inverse-kinematics solution of
the hit as a linear-Gaussian policy over random Fourier features (settings:
:class:`~birdie.harness.ik_policy_config.MakerConfig`). It is what ``birdie learn --start
default`` starts from and what learned policies are compared with.

1. Contexts (:func:`sample_contexts`): ``n_contexts`` serves of the default serve
   distribution of rig seed ``context_seed`` (100, so that evaluations on other seeds are
   held out), each flown to the hitting plane with the rig's drag model (the exact
   crossing [p, v]: truth, which no learned policy ever sees).
2. θ = [q_hit, q̇_hit] per context (:mod:`birdie.harness.hit_solver`): inverse kinematics
   of the hit with the string-bed normal ``elevation_deg`` up towards the target centre and
   a weak pull, ``posture_weight``, towards ``SEED_POSTURE``; q̇_hit by a linear programme
   (the fastest racket speed along the normal within ``speed_fraction`` of the velocity
   limits), scaled down until the stroke keeps clear of the driver's keep-out zones.
3. The stroke (:mod:`birdie.harness.nominal_stroke`): a nominal stroke through each θ (a
   cubic-velocity ramp within ``accel_fraction`` / ``jerk_fraction`` of the limits to the
   hit at phase 0.5 of 1.4 s, and its mirror image), and the stroke ProMP learned from
   them on :data:`~birdie.harness.nominal_stroke.STROKE_BASIS`.
4. The policy (:func:`make`): ridge regression of θ − θ₀ on φ(s)
   (``ContextualGaussianPolicy.fit``), θ₀ the mean θ, exploration covariance the residual
   covariance plus ``exploration_std``². The features depend on the crossing's (y, z) only
   (``feature_dims``): the serve machine draws the crossing uniformly from a rectangle, so
   the contexts lie on a 2-D surface of the 6-D space parametrized by (y, z).

Figures (in process, rig seed 0's serves, through the driver's safety filter): with the
truth context 85.5 % of 200 random serves and 20 of 20 fixed serves returned; with the
estimator's context, `tests/harness/test_harness_episode.py` (slow) checks ≥ 76 % of 200.
How the recipe's settings were chosen, with their numbers, is in
``docs/decisions/ik-baseline-policy.md``.

Writes ``control/demos/default_policy.json`` and ``control/demos/default_stroke.npz``
(``--policy``, ``--stroke`` to write elsewhere) and prints the fit figures.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from birdie.bus.stats import percentile_summary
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
        "centre_error_m_p95": percentile_summary(np.linalg.norm(centres - points, axis=1), (95,))[
            "p95"
        ],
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
