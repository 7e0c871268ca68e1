"""Episodic REPS (Peters et al. 2010): a KL-bounded reweighting, then a weighted ML fit.

The new policy is π ∝ q exp(u / η) with η* = argmin_{η>0} ηε + η log E_q exp(u / η)
(eq. reps_dual), fitted to the samples by weighted maximum likelihood (eq. reps_fit_pol).
Here u are the risk-sensitive utilities of the returns (the stable gradient weights,
increasing in R), so REPS maximises the same entropic risk as the gradient methods; with
γ = 0 they are the returns minus their mean and this is the textbook algorithm.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import logsumexp

from birdie.learning.algorithms.base import (
    Learner,
    RiskConfig,
    SearchDistribution,
    Utilities,
    check_positive,
)
from birdie.learning.errors import InvalidParameterError


def reps_temperature(utilities: np.ndarray, kl_bound: float) -> float:
    """η* minimising the REPS dual ηε + η log mean exp(u/η) for utilities u (n,), ε > 0."""
    kl_bound = check_positive(kl_bound, "kl_bound")
    spread = float(utilities.max() - utilities.min())
    if spread == 0.0:
        return math.inf
    shifted = utilities - utilities.max()
    log_n = math.log(utilities.size)

    def dual(log_eta: float) -> float:
        eta = math.exp(log_eta)
        return eta * kl_bound + eta * (logsumexp(shifted / eta) - log_n)

    scale = math.log(spread)
    result = minimize_scalar(
        dual, bounds=(scale - 15.0, scale + 15.0), method="bounded", options={"xatol": 1e-8}
    )
    return math.exp(result.x)


def reps_weights(utilities: np.ndarray, eta: float) -> np.ndarray:
    """Sample weights exp((u − max u) / η), (n,); all ones for η = ∞."""
    if math.isinf(eta):
        return np.ones_like(utilities)
    return np.exp((utilities - utilities.max()) / eta)


class RelativeEntropyPolicySearch(Learner):
    """REPS. kl_bound: ε [nats], > 0. min_variance: floor added to fitted variances, ≥ 0.
    ridge: Tikhonov term of a contextual fit's feature weights (sample weights sum to 1), ≥ 0."""

    name = "reps"

    def __init__(
        self,
        distribution: SearchDistribution,
        *,
        risk: RiskConfig,
        rng: np.random.Generator,
        kl_bound: float = 0.5,
        min_variance: float = 0.0,
        ridge: float = 1e-6,
    ) -> None:
        super().__init__(distribution, risk=risk, rng=rng)
        self.kl_bound = check_positive(kl_bound, "kl_bound")
        if not (math.isfinite(min_variance) and min_variance >= 0.0):
            raise InvalidParameterError(
                f"`min_variance` must be finite and ≥ 0, got {min_variance}"
            )
        self.min_variance = min_variance
        if not (math.isfinite(ridge) and ridge >= 0.0):
            raise InvalidParameterError(f"`ridge` must be finite and ≥ 0, got {ridge}")
        self.ridge = ridge
        self.temperature = math.inf

    def _update(
        self, theta: np.ndarray, signal: Utilities, contexts: np.ndarray | None
    ) -> SearchDistribution:
        self.temperature = reps_temperature(signal.weights, self.kl_bound)
        if math.isinf(self.temperature):
            return self.distribution
        return self.fit(
            theta,
            reps_weights(signal.weights, self.temperature),
            contexts,
            self.min_variance,
            self.ridge,
        )
