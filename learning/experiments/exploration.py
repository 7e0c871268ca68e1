"""The paper's 1-D exploration toy: gradient fields of J_γ(μ, log σ) = −(1/γ) log E exp(γ|θ|).

θ ~ N(μ, σ²), so R = −|θ| and J_γ is the entropic risk of R. The folded normal's moment
generating function gives it in closed form:

    E exp(t|θ|) = e^{μt + σ²t²/2} Φ(μ/σ + σt) + e^{−μt + σ²t²/2} Φ(−μ/σ + σt),

evaluated in logs (``scipy.special.log_ndtr``) so it stays finite for |γ| in the hundreds;
γ = 0 is the limit −E|θ| = −σ√(2/π) e^{−μ²/2σ²} − μ(1 − 2Φ(−μ/σ)). The parameters are the
covariant ones of the paper (μ, ω₂ = log σ), in which these gradients are also the natural
gradients up to the constant metric diag(1/σ², 2).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.special import log_ndtr, ndtr

from birdie.learning.experiments.common import write_json
from birdie.learning.objectives import check_gamma

#: γ of the three panels: risk-neutral, risk-averse, risk-seeking.
FIELDS = {"neutral": 0.0, "averse": 1.0, "seeking": -1.0}
MU_GRID = np.linspace(-3.0, 3.0, 25)
LOG_SIGMA_GRID = np.linspace(-2.0, 1.0, 16)


class ObjectiveGradient(NamedTuple):
    """J_γ and its partial derivatives, each broadcast to the shape of (μ, log σ)."""

    value: np.ndarray
    d_mu: np.ndarray
    d_log_sigma: np.ndarray


def _log_pdf(x: np.ndarray) -> np.ndarray:
    return -0.5 * x * x - 0.5 * math.log(2.0 * math.pi)


def objective(mu: np.ndarray, log_sigma: np.ndarray, gamma: float) -> ObjectiveGradient:
    """Closed-form J_γ(μ, log σ) = −(1/γ) log E exp(γ|θ|) and its gradient, elementwise."""
    gamma = check_gamma(gamma)
    mu, log_sigma = np.broadcast_arrays(
        np.asarray(mu, dtype=float), np.asarray(log_sigma, dtype=float)
    )
    sigma = np.exp(log_sigma)
    ratio = mu / sigma
    if gamma == 0.0:
        density = math.sqrt(2.0 / math.pi) * np.exp(-0.5 * ratio * ratio)
        mean_abs = sigma * density + mu * (1.0 - 2.0 * ndtr(-ratio))
        return ObjectiveGradient(-mean_abs, -(1.0 - 2.0 * ndtr(-ratio)), -sigma * density)
    t = gamma
    a = ratio + sigma * t
    b = -ratio + sigma * t
    log_a = mu * t + log_ndtr(a)
    log_b = -mu * t + log_ndtr(b)
    log_sum = np.logaddexp(log_a, log_b)
    weight_a = np.exp(log_a - log_sum)
    weight_b = 1.0 - weight_a
    mills_a = np.exp(_log_pdf(a) - log_ndtr(a))
    mills_b = np.exp(_log_pdf(b) - log_ndtr(b))
    log_mgf = 0.5 * sigma**2 * t**2 + log_sum
    d_mu = weight_a * (t + mills_a / sigma) + weight_b * (-t - mills_b / sigma)
    d_sigma = (
        sigma * t**2
        + weight_a * mills_a * (-mu / sigma**2 + t)
        + weight_b * mills_b * (mu / sigma**2 + t)
    )
    return ObjectiveGradient(-log_mgf / t, -d_mu / t, -sigma * d_sigma / t)


def fields(
    gammas: dict[str, float] | None = None,
    mu_grid: np.ndarray = MU_GRID,
    log_sigma_grid: np.ndarray = LOG_SIGMA_GRID,
) -> dict:
    """The gradient fields of the three panels on the grid; arrays indexed [log_sigma][mu]."""
    chosen = FIELDS if gammas is None else gammas
    mu, log_sigma = np.meshgrid(mu_grid, log_sigma_grid)
    out = {}
    for name, gamma in chosen.items():
        result = objective(mu, log_sigma, gamma)
        out[name] = {
            "gamma": gamma,
            "mu": np.asarray(mu_grid).tolist(),
            "log_sigma": np.asarray(log_sigma_grid).tolist(),
            "objective": result.value.tolist(),
            "grad_mu": result.d_mu.tolist(),
            "grad_log_sigma": result.d_log_sigma.tolist(),
            "fraction_sigma_shrinks": float(np.mean(result.d_log_sigma < 0.0)),
            "fraction_sigma_grows": float(np.mean(result.d_log_sigma > 0.0)),
        }
    return out


def run(out: Path, *, figure: bool = True) -> dict:
    """Write `out/exploration.json` (and .png); returns the JSON data."""
    data = {"fields": fields()}
    write_json(out / "exploration.json", data)
    if figure:
        from birdie.learning.experiments.figures import exploration_figure

        exploration_figure(data, out / "exploration.png")
    return data
