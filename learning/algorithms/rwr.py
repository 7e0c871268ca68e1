"""Reward-weighted regression (Peters & Schaal 2007) on the risk-sensitive utilities.

Weights exp(β (u − max u) / std(u)) — the exponential transformation of RWR with a fixed
inverse temperature β on standardised utilities — then a weighted ML fit.
"""

from __future__ import annotations

import math

import numpy as np

from birdie.learning.algorithms.base import (
    Learner,
    RiskConfig,
    SearchDistribution,
    Utilities,
    check_positive,
)
from birdie.learning.errors import InvalidParameterError


class RewardWeightedRegression(Learner):
    """RWR. beta: inverse temperature on standardised utilities, > 0. min_variance: ≥ 0.
    ridge: Tikhonov term of a contextual fit's feature weights, ≥ 0."""

    name = "rwr"

    def __init__(
        self,
        distribution: SearchDistribution,
        *,
        risk: RiskConfig,
        rng: np.random.Generator,
        beta: float = 2.0,
        min_variance: float = 0.0,
        ridge: float = 1e-6,
    ) -> None:
        super().__init__(distribution, risk=risk, rng=rng)
        self.beta = check_positive(beta, "beta")
        if not (math.isfinite(min_variance) and min_variance >= 0.0):
            raise InvalidParameterError(
                f"`min_variance` must be finite and ≥ 0, got {min_variance}"
            )
        self.min_variance = min_variance
        if not (math.isfinite(ridge) and ridge >= 0.0):
            raise InvalidParameterError(f"`ridge` must be finite and ≥ 0, got {ridge}")
        self.ridge = ridge

    def _update(
        self, theta: np.ndarray, signal: Utilities, contexts: np.ndarray | None
    ) -> SearchDistribution:
        spread = signal.weights.std()
        if not spread > 0.0:
            return self.distribution
        weights = np.exp(self.beta * (signal.weights - signal.weights.max()) / spread)
        return self.fit(theta, weights, contexts, self.min_variance, self.ridge)
