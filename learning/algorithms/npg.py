"""Risk-sensitive natural policy gradient with a KL-bounded step (Kakade 2002; Peters & Schaal 2008).

The natural direction d = F⁻¹ĝ of the risk-sensitive gradient ĝ is scaled so that the
second-order KL of the step is ε: ω ← ω + sqrt(2ε / ĝᵀd) d.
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
from birdie.learning.algorithms.pg import likelihood_ratio_gradient


class NaturalPolicyGradient(Learner):
    """Risk-sensitive NPG. kl_bound: ε, the KL of each step [nats], > 0."""

    name = "npg"

    def __init__(
        self,
        distribution: SearchDistribution,
        *,
        risk: RiskConfig,
        rng: np.random.Generator,
        kl_bound: float = 0.01,
    ) -> None:
        super().__init__(distribution, risk=risk, rng=rng)
        self.kl_bound = check_positive(kl_bound, "kl_bound")

    def _update(
        self, theta: np.ndarray, signal: Utilities, contexts: np.ndarray | None
    ) -> SearchDistribution:
        gradient = likelihood_ratio_gradient(
            self.score(self.distribution, theta, contexts), signal.weights
        )
        direction = self.natural(self.distribution, gradient, contexts)
        curvature = float(gradient @ direction)
        if not curvature > 0.0:
            return self.distribution
        step = math.sqrt(2.0 * self.kl_bound / curvature)
        return self.distribution.with_params(self.distribution.params() + step * direction)
