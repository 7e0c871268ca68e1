"""Risk-sensitive policy gradient (the paper's eq. gradient_exponential), with Adam steps.

ĝ = (1/n) Σ_i ∇log π(θ_i) g_i with the stable weights g_i of
``objectives.gradient_weights``; the update is ω ← ω + Adam(ĝ). This is the paper's plain
method.
"""

from __future__ import annotations

import numpy as np

from birdie.learning.algorithms.adam import Adam
from birdie.learning.algorithms.base import (
    Learner,
    RiskConfig,
    SearchDistribution,
    Utilities,
    check_positive,
)


def likelihood_ratio_gradient(score: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(1/n) Σ_i score_i · weights_i for score (n, P) and weights (n,); returns (P,)."""
    return weights @ score / score.shape[0]


class PolicyGradient(Learner):
    """Risk-sensitive PG. learning_rate: Adam step size on ω, > 0."""

    name = "pg"

    def __init__(
        self,
        distribution: SearchDistribution,
        *,
        risk: RiskConfig,
        rng: np.random.Generator,
        learning_rate: float = 0.05,
    ) -> None:
        super().__init__(distribution, risk=risk, rng=rng)
        self.optimizer = Adam(
            distribution.n_params, learning_rate=check_positive(learning_rate, "learning_rate")
        )

    def _update(
        self, theta: np.ndarray, signal: Utilities, contexts: np.ndarray | None
    ) -> SearchDistribution:
        gradient = likelihood_ratio_gradient(
            self.score(self.distribution, theta, contexts), signal.weights
        )
        return self.distribution.with_params(
            self.distribution.params() + self.optimizer.step(gradient)
        )
