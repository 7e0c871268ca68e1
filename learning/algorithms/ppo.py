"""Risk-sensitive PPO: the clipped surrogate (Schulman et al. 2017) on the transformed returns.

Advantages are the risk-sensitive gradient weights g_i, standardised per batch. Each batch
is reused for several epochs of Adam ascent on

    L(ω) = mean_i min(r_i A_i, clip(r_i, 1 − c, 1 + c) A_i),   r_i = π_ω(θ_i) / π_old(θ_i),

whose gradient at ω_old is the risk-sensitive policy gradient (scaled).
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
from birdie.learning.errors import InvalidParameterError


class ProximalPolicyOptimization(Learner):
    """Risk-sensitive PPO.

    clip: c, the ratio clip half-width, in (0, 1). epochs: passes over each batch, ≥ 1.
    learning_rate: Adam step size on ω, > 0.
    """

    name = "ppo"

    def __init__(
        self,
        distribution: SearchDistribution,
        *,
        risk: RiskConfig,
        rng: np.random.Generator,
        clip: float = 0.2,
        epochs: int = 5,
        learning_rate: float = 0.02,
    ) -> None:
        super().__init__(distribution, risk=risk, rng=rng)
        if not 0.0 < clip < 1.0:
            raise InvalidParameterError(f"`clip` must be in (0, 1), got {clip}")
        if isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 1:
            raise InvalidParameterError(f"`epochs` must be an integer ≥ 1, got {epochs!r}")
        self.clip = clip
        self.epochs = epochs
        self.optimizer = Adam(
            distribution.n_params, learning_rate=check_positive(learning_rate, "learning_rate")
        )

    def _update(
        self, theta: np.ndarray, signal: Utilities, contexts: np.ndarray | None
    ) -> SearchDistribution:
        spread = signal.weights.std()
        if not spread > 0.0:
            return self.distribution
        advantages = (signal.weights - signal.weights.mean()) / spread
        old_log_prob = self.log_prob(self.distribution, theta, contexts)
        current = self.distribution
        for _ in range(self.epochs):
            ratio = np.exp(self.log_prob(current, theta, contexts) - old_log_prob)
            clipped = ((advantages > 0.0) & (ratio > 1.0 + self.clip)) | (
                (advantages < 0.0) & (ratio < 1.0 - self.clip)
            )
            if clipped.all():
                break
            weights = np.where(clipped, 0.0, ratio * advantages)
            gradient = weights @ self.score(current, theta, contexts) / theta.shape[0]
            current = current.with_params(current.params() + self.optimizer.step(gradient))
        return current
