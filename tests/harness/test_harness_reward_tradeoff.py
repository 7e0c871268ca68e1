"""The trade-off reward has a real trade-off under the rig's unobservable noise: hitting
faster raises both the mean and the variance of R (the precondition of a risk-graded sweep)."""

from __future__ import annotations

import numpy as np
import pytest

from birdie.control.default_policy import default_policy, default_stroke
from birdie.control.reward import RefereeConfig
from birdie.harness.episode import EpisodeConfig
from birdie.harness.rollouts import EVALUATION, RolloutPool, rollout_seed
from birdie.learning.policy import ContextualGaussianPolicy
from birdie.simrig.config import RigConfig, SystemNoise


def scaled_speed(policy: ContextualGaussianPolicy, factor: float) -> ContextualGaussianPolicy:
    """The policy with its mean q̇_hit (θ[7:]) scaled by ``factor``."""
    weights, offset = policy.mean_weights.copy(), policy.theta_offset.copy()
    weights[:, 7:] *= factor
    offset[7:] *= factor
    return ContextualGaussianPolicy(
        features=policy.features,
        mean_weights=weights,
        cholesky=policy.cholesky,
        theta_offset=offset,
        covariance_type=policy.covariance_type,
        info=policy.info,
    )


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="measured on 60 serves: E[R] 0.39 / 1.02 / -0.45 and Var[R] 1.42 / 1.79 / 0.20 at "
    "q̇ × 0.8 / 1.0 / 1.2: a 1.2× stroke is beyond what the arm follows (docs/decisions/reward.md)",
)
def test_a_faster_hit_raises_both_mean_and_variance_of_the_tradeoff_reward() -> None:
    """The shipped policy with q̇_hit × 0.8 and × 1.2, mean action, on the same 120 noisy
    serves (evaluation stream): E[R] and Var[R] of the trade-off reward are both higher at
    1.2 than at 0.8."""
    config = EpisodeConfig(
        rig=RigConfig(noise=SystemNoise.unobservable()), referee=RefereeConfig(kind="tradeoff")
    )
    seeds = [rollout_seed(77, EVALUATION, i) for i in range(120)]
    base = default_policy().policy
    figures = {}
    with RolloutPool(config, default_stroke(), jobs=2) as pool:
        for factor in (0.8, 1.2):
            results = pool.play(scaled_speed(base, factor), seeds, mean_action=True)
            returns = np.array([r.reward for r in results])
            figures[factor] = (returns.mean(), returns.var())
    assert figures[1.2][0] > figures[0.8][0], figures
    assert figures[1.2][1] > figures[0.8][1], figures
