"""The entropic risk measure and its likelihood-ratio policy gradient, estimated from samples.

For returns R_i, i = 1..N, of parameters θ_i ~ π_ω, the paper's objective (eq.
risky_policy_search_objective) is

    J_γ = ψ_γ = −(1/γ) log( (1/N) Σ_i exp(−γ R_i) ),

computed with log-sum-exp so it stays finite for |γ| up to 1000 and beyond; γ = 0 is its
limit, the mean return. γ > 0 is risk-averse, γ < 0 risk-seeking.

The gradient (eq. gradient_exponential) is E[∇log π · (−1/γ) exp(−γ(R − ψ_γ))]. Its weight
has a 1/γ that blows up as γ → 0 while its mean-zero part does not, so this module returns
the weight with the additive constant 1/γ removed (a baseline: E[∇log π] = 0),

    g_i = −expm1(−γ (R_i − ψ_γ)) / γ   →   R_i − mean(R)   as γ → 0,

which equals the policy gradient with a mean-return baseline in the limit (eq.
risk_pg_with_baseline). The sample mean of g is exactly 0 because ψ_γ is estimated from the
same samples.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import logsumexp

from birdie.learning.errors import InvalidParameterError, InvalidReturnsError

#: |γ (R − ψ)| below this uses the series of expm1(x)/x, so tiny γ loses no digits.
_SERIES_THRESHOLD = 1e-5


def check_gamma(gamma: float) -> float:
    """Return γ as a float after checking it is a finite real number (0 is the risk-neutral limit)."""
    if isinstance(gamma, bool) or not isinstance(gamma, int | float | np.floating | np.integer):
        raise InvalidParameterError(f"risk factor `gamma` must be a real number, got {gamma!r}")
    gamma = float(gamma)
    if not math.isfinite(gamma):
        raise InvalidParameterError(f"risk factor `gamma` must be finite, got {gamma}")
    return gamma


def check_returns(returns: np.ndarray, *, ndim: int = 1) -> np.ndarray:
    """Return `returns` as a float array of `ndim` dimensions with at least one sample.

    Raises InvalidReturnsError naming the first non-finite sample (its index) or the shape.
    """
    values = np.asarray(returns, dtype=float)
    if values.ndim != ndim or values.shape[0] == 0 or values.size == 0:
        raise InvalidReturnsError(
            f"returns must be a non-empty array of {ndim} dimension(s), got shape {values.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1))
    if bad.size:
        index = int(bad[0])
        raise InvalidReturnsError(
            f"return of sample {index} is not finite ({values[index]!r}); "
            f"{bad.size} of {values.shape[0]} samples are non-finite, all must be finite"
        )
    return values


def entropic_risk(returns: np.ndarray, gamma: float) -> float:
    """The entropic risk J_γ = −(1/γ) log mean exp(−γ R) of sampled returns.

    returns: (n,) sampled returns R_i. gamma: risk factor γ (0: the mean).
    """
    values = check_returns(returns)
    gamma = check_gamma(gamma)
    if gamma == 0.0:
        return float(values.mean())
    return _entropic_risk(values, gamma)


def _entropic_risk(values: np.ndarray, gamma: float) -> float:
    center = values.mean()
    exponents = -gamma * (values - center)
    peak = exponents.max()
    if peak - exponents.min() < 1.0:
        # log1p/expm1 keep the digits that log(mean(exp(x))) loses to cancellation at tiny γ
        log_mean = math.log1p(np.expm1(exponents).mean())
    else:
        log_mean = peak + math.log(np.exp(exponents - peak).mean())
    return float(center - log_mean / gamma)


def risk_weights(returns: np.ndarray, gamma: float) -> np.ndarray:
    """Normalized weights w_i = exp(−γ (R_i − ψ_γ)), shape (n,), with mean exactly 1.

    They reweight samples towards the low returns for γ > 0 and the high ones for γ < 0;
    γ = 0 gives all ones.
    """
    values = check_returns(returns)
    gamma = check_gamma(gamma)
    if gamma == 0.0:
        return np.ones_like(values)
    return np.exp(-gamma * (values - _entropic_risk(values, gamma)))


def gradient_weights(returns: np.ndarray, gamma: float, *, baseline: float = 0.0) -> np.ndarray:
    """Per-sample weights g_i of the risk-sensitive likelihood-ratio gradient, shape (n,).

    The gradient estimate is (1/n) Σ_i ∇log π(θ_i) g_i with
    g_i = −expm1(−γ (R_i − ψ_γ)) / γ − baseline; γ = 0 gives R_i − mean(R) − baseline.
    `baseline` is an optional additive baseline in units of return; the paper's raw weight
    −(1/γ) exp(−γ (R − ψ_γ)) is `baseline = 1/γ`.
    """
    values = check_returns(returns)
    gamma = check_gamma(gamma)
    if not math.isfinite(baseline):
        raise InvalidParameterError(f"`baseline` must be finite, got {baseline}")
    if gamma == 0.0:
        return values - values.mean() - baseline
    psi = _entropic_risk(values, gamma)
    x = -gamma * (values - psi)
    small = np.abs(x) < _SERIES_THRESHOLD
    safe_x = np.where(small, 1.0, x)
    ratio = np.where(small, 1.0 + x / 2.0 + x * x / 6.0, np.expm1(safe_x) / safe_x)
    return (values - psi) * ratio - baseline


#: Estimators of the entropic risk of R given one θ from its k repeated returns.
CONDITIONAL_ESTIMATORS = ("log-mean-exp", "cumulant")


def conditional_risk(
    returns: np.ndarray, gamma: float, *, estimator: str = "cumulant"
) -> np.ndarray:
    """Entropic risk of the return given each θ, from k repeated rollouts of each, shape (n,).

    This separates the system's own variability (the spread of R at a fixed θ) from the
    search distribution's exploration noise (the spread of θ): a learner then maximises
    E_θ[ρ_γ(θ)] risk-neutrally over θ.

    returns: (n, k) returns, row i from k ≥ 2 rollouts of θ_i.
    estimator: "log-mean-exp" — −(1/γ) log mean_j exp(−γ R_ij), consistent but biased
        upwards by about (exp(γ² Var R) − 1) / (2 k γ), which is large once γ² Var R ≫ 1;
        "cumulant" — mean − (γ/2)·var (unbiased sample variance), the second-order cumulant
        expansion of the entropic risk, exact for Gaussian returns and low-variance at
        any γ, but blind to skewness.
    """
    values = check_returns(returns, ndim=2)
    gamma = check_gamma(gamma)
    if values.shape[1] < 2:
        raise InvalidReturnsError(
            f"conditional risk needs k ≥ 2 returns per θ, got shape {values.shape} (n, k)"
        )
    if estimator == "cumulant":
        return values.mean(axis=1) - 0.5 * gamma * values.var(axis=1, ddof=1)
    if estimator == "log-mean-exp":
        if gamma == 0.0:
            return values.mean(axis=1)
        log_mean = logsumexp(-gamma * values, axis=1) - math.log(values.shape[1])
        return -log_mean / gamma
    raise InvalidParameterError(
        f"`estimator` must be one of {CONDITIONAL_ESTIMATORS}, got {estimator!r}"
    )
