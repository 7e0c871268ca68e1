"""The paper's portfolio experiment: risk-sensitive policy search over softmax portfolios.

N = 30 assets with returns r ~ N(μ_r, diag σ_r²), μ_r evenly spaced 4 → 0.5 and σ_r
2 → 0.01. A portfolio is x = softmax(θ) with θ ~ N(μ_θ, diag σ_θ²) (the search
distribution); a learner sees only sampled returns R ~ N(μ_rᵀx, xᵀΣ_r x), 1000 per
iteration. For a fixed x the entropic risk is exactly μ_rᵀx − (γ/2) xᵀΣ_r x, which is what
is reported for the learned mean portfolio x = softmax(μ_θ), next to the true optimum of
the constrained problem (x ≥ 0, Σx = 1), found here by water-filling on the KKT conditions.

Every method gets the same budget: 1000 sampled returns per iteration, the same number of
iterations, the same initial distribution. The paper's plain method pools all returns, so
the risk it optimises includes the spread that exploration itself causes; the separated
methods spend the 1000 returns as 100 θ × 10 rollouts and charge risk only for the spread
of R at a fixed θ.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from birdie.learning.algorithms import LEARNERS, RiskConfig
from birdie.learning.distributions import Gaussian
from birdie.learning.errors import InvalidParameterError
from birdie.learning.experiments.common import check_count, run_trials, summary, write_json

GAMMAS = (0.1, 1.0, 5.0, 10.0)
N_ASSETS = 30
SAMPLES_PER_ITERATION = 1000
#: Initial θ ~ N(0, INITIAL_STD² I); it matters. The softmax gradient of an asset's θ is
#: proportional to its weight, so assets the optimum drops are pushed out at a rate set by
#: how far exploration reaches: σ₀ = 1 still leaves ~3 % of the mass on them after 1000
#: iterations at γ = 1 (a 0.9 % gap). But σ₀ ≥ 2 makes early samples nearly one-hot, which
#: favours the single best asset, and at γ = 0.1 one seed in five then commits to x₁ ≈ 1
#: before diversification pays (a 1.3 % gap). σ₀ = 1.5 avoided both in our runs.
INITIAL_STD = 1.5
DEFAULT_ITERATIONS = 2000


@dataclass(frozen=True, kw_only=True)
class Method:
    """How one method is run: the learner, its options, rollouts per θ, and sampling.

    rollouts_per_theta: k returns per θ (1000 / k θ per iteration). separate: estimate the
    risk of R given θ from its k returns (``RiskConfig.separate_exploration``).
    mirrored: antithetic θ pairs. common_scenarios: evaluate every θ of a batch on the same
    k market scenarios (common random numbers; see ``PortfolioProblem.sample_returns``).
    """

    learner: str
    options: dict
    rollouts_per_theta: int = 1
    separate: bool = False
    mirrored: bool = False
    common_scenarios: bool = False


#: The methods this experiment knows. "pg" is the paper's plain method. "npg-separated"
#: estimates the risk of R given θ from 10 rollouts each, so exploration noise is not
#: charged as risk, and takes KL-bounded natural steps; "npg-separated-crn" also evaluates
#: all θ of a batch on the same 10 market scenarios, the best here.
METHODS: dict[str, Method] = {
    "pg": Method(learner="pg", options={"learning_rate": 0.01}),
    "npg": Method(learner="npg", options={"kl_bound": 0.05}, mirrored=True),
    "ppo": Method(learner="ppo", options={"learning_rate": 0.02, "epochs": 5}),
    "reps": Method(learner="reps", options={"kl_bound": 0.1, "min_variance": 1e-4}),
    "rwr": Method(learner="rwr", options={"beta": 1.0, "min_variance": 1e-4}),
    "npg-separated": Method(
        learner="npg",
        options={"kl_bound": 0.05},
        rollouts_per_theta=10,
        separate=True,
        mirrored=True,
    ),
    "npg-separated-crn": Method(
        learner="npg",
        options={"kl_bound": 0.05},
        rollouts_per_theta=10,
        separate=True,
        mirrored=True,
        common_scenarios=True,
    ),
}
DEFAULT_METHODS = ("pg", "npg", "npg-separated", "npg-separated-crn")
BEST_METHOD = "npg-separated-crn"


@dataclass(frozen=True, kw_only=True)
class PortfolioProblem:
    """Asset return means μ_r (n,) and standard deviations σ_r (n,)."""

    means: np.ndarray
    stds: np.ndarray

    @classmethod
    def paper(cls) -> PortfolioProblem:
        """The paper's 30 assets."""
        return cls(means=np.linspace(4.0, 0.5, N_ASSETS), stds=np.linspace(2.0, 0.01, N_ASSETS))

    def sample_returns(
        self, theta: np.ndarray, k: int, rng: np.random.Generator, *, common: bool = False
    ) -> np.ndarray:
        """k sampled returns for each θ (n, N), x = softmax(θ); returns (n, k).

        Independent (default): R_ij ~ N(μ_rᵀx_i, x_iᵀΣ_r x_i), all draws independent.
        common: draw k asset-return vectors r_j ~ N(μ_r, Σ_r) once and set R_ij = x_iᵀ r_j —
        every portfolio of the batch is evaluated on the same k market scenarios, as a
        back-test evaluates candidates on the same days (or the paper's WAM runs served the
        same shuttle trajectory to every policy). Each R_ij has the same distribution as
        before; only the correlation across θ changes, which removes the scenario noise
        from comparisons between θ's.
        """
        x = softmax(theta)
        if common:
            scenarios = self.means + self.stds * rng.standard_normal((k, self.means.size))
            return x @ scenarios.T
        mean = x @ self.means
        std = np.sqrt((x * x) @ (self.stds**2))
        return mean[:, None] + std[:, None] * rng.standard_normal((theta.shape[0], k))

    def risk(self, x: np.ndarray, gamma: float) -> float:
        """Exact entropic risk μ_rᵀx − (γ/2) xᵀΣ_r x of a portfolio x (n,)."""
        return float(x @ self.means - 0.5 * gamma * (x * x) @ (self.stds**2))

    def optimum(self, gamma: float) -> np.ndarray:
        """argmax of the risk on the simplex for γ > 0, by bisection on the KKT multiplier λ.

        With a diagonal Σ_r the solution is x_i = max(μ_i − λ, 0) / (γ σ_i²), Σ x_i = 1.
        """
        if not gamma > 0.0:
            raise InvalidParameterError(f"the optimum needs `gamma` > 0, got {gamma}")
        curvature = gamma * self.stds**2
        low, high = float(self.means.min() - curvature.max()), float(self.means.max())
        for _ in range(200):
            multiplier = 0.5 * (low + high)
            if (np.maximum(self.means - multiplier, 0.0) / curvature).sum() > 1.0:
                low = multiplier
            else:
                high = multiplier
        x = np.maximum(self.means - 0.5 * (low + high), 0.0) / curvature
        return x / x.sum()


def softmax(theta: np.ndarray) -> np.ndarray:
    """Row-wise softmax of (n, N) or (N,) parameters."""
    shifted = np.exp(theta - theta.max(axis=-1, keepdims=True))
    return shifted / shifted.sum(axis=-1, keepdims=True)


def run_trial(*, gamma: float, method: str, seed: int, iterations: int) -> dict:
    """Learn one portfolio; returns the learned mean portfolio and its exact statistics."""
    started = time.process_time()
    spec = METHODS[method]
    problem = PortfolioProblem.paper()
    rng = np.random.default_rng(seed)
    risk = RiskConfig(gamma=gamma, separate_exploration=spec.separate)
    learner = LEARNERS[spec.learner](
        Gaussian.isotropic(np.zeros(N_ASSETS), INITIAL_STD), risk=risk, rng=rng, **spec.options
    )
    k = spec.rollouts_per_theta
    n_theta = SAMPLES_PER_ITERATION // k
    curve = []
    for _ in range(iterations):
        theta = learner.ask(n_theta, mirrored=spec.mirrored)
        returns = problem.sample_returns(theta, k, rng, common=spec.common_scenarios)
        learner.tell(theta, returns if k > 1 else returns[:, 0])
        curve.append(problem.risk(softmax(learner.distribution.mean), gamma))
    x = softmax(learner.distribution.mean)
    variance = float((x * x) @ (problem.stds**2))
    return {
        "gamma": gamma,
        "method": method,
        "seed": seed,
        "objective": problem.risk(x, gamma),
        "mean_return": float(x @ problem.means),
        "variance": variance,
        "weights": x.tolist(),
        "curve": curve,
        "cpu_s": time.process_time() - started,
    }


def run(
    out: Path,
    *,
    seeds: int = 10,
    jobs: int = 2,
    iterations: int = DEFAULT_ITERATIONS,
    methods: tuple[str, ...] = DEFAULT_METHODS,
    gammas: tuple[float, ...] = GAMMAS,
    progress: bool = True,
    figure: bool = True,
) -> dict:
    """Run every (γ, method, seed), write `out/portfolio.json` (and .png); returns the JSON data."""
    check_count(seeds, "seeds")
    check_count(iterations, "iterations")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InvalidParameterError(
            f"unknown portfolio method(s) {unknown}; choose from {sorted(METHODS)}"
        )
    tasks = [
        {"gamma": g, "method": m, "seed": s, "iterations": iterations}
        for g in gammas
        for m in methods
        for s in range(seeds)
    ]
    start = time.perf_counter()
    trials = run_trials(run_trial, tasks, jobs=jobs, description="portfolio", progress=progress)
    wall = time.perf_counter() - start
    data = summarize(trials, gammas=gammas, methods=methods)
    data.update(
        {
            "n_assets": N_ASSETS,
            "samples_per_iteration": SAMPLES_PER_ITERATION,
            "iterations": iterations,
            "seeds": seeds,
            "wall_s": wall,
            "trial_cpu_s": float(sum(t["cpu_s"] for t in trials)),
            "initial_std": INITIAL_STD,
            "methods": {m: _describe(METHODS[m]) for m in methods},
        }
    )
    write_json(out / "portfolio.json", data)
    if figure:
        from birdie.learning.experiments.figures import portfolio_figure

        portfolio_figure(data, out / "portfolio.png")
    return data


def summarize(trials: list[dict], *, gammas: tuple[float, ...], methods: tuple[str, ...]) -> dict:
    """Group trials by (γ, method): {mean, std} over seeds, gaps to the optimum, curves."""
    problem = PortfolioProblem.paper()
    results, optima = [], []
    for gamma in gammas:
        x_star = problem.optimum(gamma)
        best = problem.risk(x_star, gamma)
        optima.append(
            {
                "gamma": gamma,
                "objective": best,
                "mean_return": float(x_star @ problem.means),
                "variance": float((x_star * x_star) @ (problem.stds**2)),
                "weights": x_star.tolist(),
            }
        )
        for method in methods:
            group = [t for t in trials if t["gamma"] == gamma and t["method"] == method]
            weights = np.array([t["weights"] for t in group])
            gaps = [(best - t["objective"]) / abs(best) for t in group]
            l1 = [float(np.abs(np.array(t["weights"]) - x_star).sum()) for t in group]
            curves = np.array([t["curve"] for t in group])
            results.append(
                {
                    "gamma": gamma,
                    "method": method,
                    "objective": summary([t["objective"] for t in group]),
                    "mean_return": summary([t["mean_return"] for t in group]),
                    "variance": summary([t["variance"] for t in group]),
                    "weights": weights.mean(axis=0).tolist(),
                    "relative_gap": summary(gaps),
                    "relative_gap_max": float(max(gaps)),
                    "l1_to_optimum": summary(l1),
                    "curve_mean": curves.mean(axis=0)[:: max(1, curves.shape[1] // 200)].tolist(),
                }
            )
    return {"results": results, "optimum": optima}


def _describe(method: Method) -> dict:
    return {
        "learner": method.learner,
        "options": method.options,
        "rollouts_per_theta": method.rollouts_per_theta,
        "separate_exploration": method.separate,
        "mirrored": method.mirrored,
        "common_scenarios": method.common_scenarios,
    }
