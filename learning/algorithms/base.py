"""The ask/tell interface every learner follows, and how returns become per-θ utilities.

A learner holds a search distribution — a ``Gaussian`` over θ, or a
``ContextualGaussianPolicy`` over θ given a context s — and is driven by

    theta = learner.ask(n, contexts)          # (n, d) parameters to try
    learner.tell(theta, returns, contexts)    # returns (n,) or (n, k): k rollouts per θ

so the same loop serves the paper's experiments, the WAM in the rig, and episodes read back
from MCAP logs (``tell`` does not require that θ came from ``ask``; on-policy methods assume
it did).

Returns (n, k) with k > 1 are k rollouts of each θ. By default they are pooled, as in the
paper: the risk is that of the return under the whole search distribution, exploration
noise included. With ``RiskConfig(separate_exploration=True)`` the risk of R given each θ
is estimated from its k rollouts (``objectives.conditional_risk``) and the learner
maximises E_θ[ρ_γ(R | θ)] risk-neutrally over θ — the separation of system variability from
exploration noise that the paper's conclusion asks for.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from birdie.learning import objectives
from birdie.learning.distributions import Gaussian
from birdie.learning.errors import InvalidParameterError, ShapeError
from birdie.learning.policy import ContextualGaussianPolicy

SearchDistribution = Gaussian | ContextualGaussianPolicy


@dataclass(frozen=True, kw_only=True)
class RiskConfig:
    """What a learner maximises.

    gamma: risk factor γ of the entropic risk (> 0 averse, < 0 seeking, 0 neutral).
    separate_exploration: with (n, k) returns, estimate the risk of R given each θ and
        average it over θ, instead of pooling all returns.
    conditional_estimator: "cumulant" or "log-mean-exp" (see ``objectives.conditional_risk``).
    baseline: additive baseline subtracted from the gradient weights [return units].
    """

    gamma: float = 0.0
    separate_exploration: bool = False
    conditional_estimator: str = "cumulant"
    baseline: float = 0.0

    def __post_init__(self) -> None:
        objectives.check_gamma(self.gamma)
        if self.conditional_estimator not in objectives.CONDITIONAL_ESTIMATORS:
            raise InvalidParameterError(
                f"`conditional_estimator` must be one of {objectives.CONDITIONAL_ESTIMATORS}, "
                f"got {self.conditional_estimator!r}"
            )
        if not math.isfinite(self.baseline):
            raise InvalidParameterError(f"`baseline` must be finite, got {self.baseline}")


@dataclass(frozen=True, kw_only=True)
class Utilities:
    """Per-θ signal a learner updates on.

    weights: (n,) risk-sensitive gradient weights (eq. gradient_exponential, stable form),
        increasing in the return, sample mean 0 (before the additive baseline).
    objective: the batch estimate of the objective (entropic risk, or mean conditional risk).
    """

    weights: np.ndarray
    objective: float


@dataclass(frozen=True, kw_only=True)
class Update:
    """What one `tell` did: the batch objective estimate and KL(new ‖ old) [nats]."""

    objective: float
    kl: float
    n_samples: int


def utilities(returns: np.ndarray, n_theta: int, risk: RiskConfig) -> Utilities:
    """Turn returns (n,) or (n, k) for n θ's into per-θ gradient weights."""
    values = np.asarray(returns, dtype=float)
    if values.ndim not in (1, 2) or values.shape[0] != n_theta:
        raise ShapeError(
            f"returns must have shape ({n_theta},) or ({n_theta}, k) to match theta, got {values.shape}"
        )
    values = objectives.check_returns(values, ndim=values.ndim)
    if values.ndim == 2 and values.shape[1] > 1 and risk.separate_exploration:
        per_theta = objectives.conditional_risk(
            values, risk.gamma, estimator=risk.conditional_estimator
        )
        weights = objectives.gradient_weights(per_theta, 0.0, baseline=risk.baseline)
        return Utilities(weights=weights, objective=float(per_theta.mean()))
    flat = values.reshape(-1)
    pooled = objectives.gradient_weights(flat, risk.gamma, baseline=risk.baseline)
    weights = pooled.reshape(n_theta, -1).mean(axis=1)
    return Utilities(weights=weights, objective=objectives.entropic_risk(flat, risk.gamma))


class Learner(ABC):
    """A policy-search learner behind the ask/tell interface.

    distribution: the initial search distribution. risk: the objective. rng: the generator
    every random draw uses (seeded by the caller for reproducibility).
    """

    name = "learner"

    def __init__(
        self, distribution: SearchDistribution, *, risk: RiskConfig, rng: np.random.Generator
    ) -> None:
        if not isinstance(distribution, Gaussian | ContextualGaussianPolicy):
            raise InvalidParameterError(
                "distribution must be a Gaussian or a ContextualGaussianPolicy, "
                f"got {type(distribution).__name__}"
            )
        self.distribution = distribution
        self.risk = risk
        self.rng = rng
        self.iteration = 0

    @property
    def contextual(self) -> bool:
        """Whether the search distribution takes contexts."""
        return isinstance(self.distribution, ContextualGaussianPolicy)

    def ask(
        self, n: int, contexts: np.ndarray | None = None, *, mirrored: bool = False
    ) -> np.ndarray:
        """n parameter vectors θ (n, d) to evaluate; contexts (n, input_dim) if contextual.

        mirrored: draw antithetic pairs μ ± ε (n even; context-free distributions only), a
        variance reduction for the mean's gradient (symmetric sampling, Sehnke et al. 2010).
        """
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise InvalidParameterError(f"`n` must be an integer ≥ 1, got {n!r}")
        self._check_contexts(contexts, n)
        if self.contextual:
            if mirrored:
                raise InvalidParameterError("mirrored sampling needs a context-free distribution")
            return self.distribution.sample(contexts, self.rng)
        if not mirrored:
            return self.distribution.sample(n, self.rng)
        if n % 2:
            raise InvalidParameterError(f"mirrored sampling needs an even `n`, got {n}")
        half = self.distribution.sample(n // 2, self.rng) - self.distribution.mean
        return self.distribution.mean + np.vstack([half, -half])

    def tell(
        self, theta: np.ndarray, returns: np.ndarray, contexts: np.ndarray | None = None
    ) -> Update:
        """Update on θ (n, d) and their returns (n,) or (n, k); contexts (n, input_dim) if contextual."""
        theta = np.asarray(theta, dtype=float)
        dim = self.distribution.mean_weights.shape[1] if self.contextual else self.distribution.dim
        if theta.ndim != 2 or theta.shape[1] != dim:
            raise ShapeError(f"theta must have shape (n, {dim}), got {theta.shape}")
        self._check_contexts(contexts, theta.shape[0])
        signal = utilities(returns, theta.shape[0], self.risk)
        old = self.distribution
        self.distribution = self._update(theta, signal, contexts)
        self.iteration += 1
        return Update(
            objective=signal.objective,
            kl=self.kl(self.distribution, old, contexts),
            n_samples=theta.shape[0],
        )

    @abstractmethod
    def _update(
        self, theta: np.ndarray, signal: Utilities, contexts: np.ndarray | None
    ) -> SearchDistribution:
        """The new search distribution after one batch."""

    def score(
        self, distribution: SearchDistribution, theta: np.ndarray, contexts: np.ndarray | None
    ) -> np.ndarray:
        """∇_ω log π(θ_i [| s_i]), (n, n_params)."""
        return distribution.score(theta, contexts) if self.contextual else distribution.score(theta)

    def log_prob(
        self, distribution: SearchDistribution, theta: np.ndarray, contexts: np.ndarray | None
    ) -> np.ndarray:
        """log π(θ_i [| s_i]), (n,)."""
        return (
            distribution.log_prob(theta, contexts)
            if self.contextual
            else distribution.log_prob(theta)
        )

    def natural(
        self, distribution: SearchDistribution, gradient: np.ndarray, contexts: np.ndarray | None
    ) -> np.ndarray:
        """F⁻¹ g at `distribution`."""
        if self.contextual:
            return distribution.natural_direction(gradient, contexts)
        return distribution.natural_direction(gradient)

    def fit(
        self,
        theta: np.ndarray,
        weights: np.ndarray,
        contexts: np.ndarray | None,
        min_variance: float,
        ridge: float = 1e-6,
    ) -> SearchDistribution:
        """Weighted maximum-likelihood fit of the current distribution's kind (``ridge``: the
        contextual fit's Tikhonov term on its feature weights)."""
        if self.contextual:
            return self.distribution.fit(
                theta, weights, contexts, ridge=ridge, min_variance=min_variance
            )
        return self.distribution.fit(theta, weights, min_variance=min_variance)

    def kl(
        self, new: SearchDistribution, old: SearchDistribution, contexts: np.ndarray | None
    ) -> float:
        """KL(new ‖ old), averaged over the contexts if contextual."""
        return new.kl(old, contexts) if self.contextual else new.kl(old)

    def _check_contexts(self, contexts: np.ndarray | None, n: int) -> None:
        if not self.contextual:
            if contexts is not None:
                raise ShapeError(
                    "this learner's distribution takes no contexts; pass contexts=None"
                )
            return
        if contexts is None:
            raise ShapeError("a contextual learner needs contexts (n, input_dim)")
        shape = np.shape(contexts)
        expected = (n, self.distribution.features.input_dim)
        if shape != expected:
            raise ShapeError(f"contexts must have shape {expected}, got {shape}")


def check_positive(value: float, name: str) -> float:
    """Return `value` as a float after checking it is finite and > 0."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise InvalidParameterError(f"`{name}` must be a number > 0, got {value!r}")
    if not (math.isfinite(value) and value > 0.0):
        raise InvalidParameterError(f"`{name}` must be finite and > 0, got {value}")
    return float(value)
