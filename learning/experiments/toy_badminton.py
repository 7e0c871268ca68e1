"""The paper's toy badminton: choose the racket velocity u so a parabolic shot lands at x_des.

The ball leaves (x₀, y₀) = (0, 0) with velocity v₀ = u + noise, noise ~ N(0, 0.6² I)
[m/s], and lands at x₁ = x₀ + v_x (v_y/g + sqrt(v_y²/g² + 2y₀/g)) (eq. obj_toy_badminton).
The return is R = −|x_des − x₁| and a Gaussian search distribution over u is learned to
maximise the entropic risk J_γ(R), i.e. to minimise (1/γ) log E exp(γ|x_des − x₁|), with
the paper's risk-sensitive NPG and 1000 samples per iteration. The paper does not give
x_des; here it is 5 m. A learned mean u is evaluated by its landing statistics under the
system noise alone.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from birdie.learning.algorithms import NaturalPolicyGradient, RiskConfig
from birdie.learning.distributions import Gaussian
from birdie.learning.experiments.common import (
    check_count,
    run_trials,
    spearman,
    summary,
    write_json,
)

GRAVITY = 9.81
TARGET_X = 5.0
VELOCITY_NOISE = 0.6
GAMMAS = tuple(
    sorted([s * g for g in (0.01, 0.1, 1.0, 5.0, 10.0, 100.0, 1000.0) for s in (-1.0, 1.0)])
)
SAMPLES_PER_ITERATION = 1000
INITIAL_MEAN = (4.0, 4.0)
INITIAL_STD = 1.0
KL_BOUND = 0.05
DEFAULT_ITERATIONS = 300
EVALUATION_SAMPLES = 100_000


def landing_x(velocity: np.ndarray, x0: float = 0.0, y0: float = 0.0) -> np.ndarray:
    """Landing abscissa x₁ [m] for launch velocities (n, 2) = (v_x, v_y) [m/s] from (x₀, y₀)."""
    vx, vy = velocity[:, 0], velocity[:, 1]
    flight_time = vy / GRAVITY + np.sqrt(vy * vy / GRAVITY**2 + 2.0 * y0 / GRAVITY)
    return x0 + vx * flight_time


def rollout(control: np.ndarray, rng: np.random.Generator, target: float = TARGET_X) -> np.ndarray:
    """Returns R = −|x_des − x₁| [m] of controls u (n, 2) under velocity noise; (n,)."""
    velocity = control + VELOCITY_NOISE * rng.standard_normal(control.shape)
    return -np.abs(target - landing_x(velocity))


def evaluate(control: np.ndarray, rng: np.random.Generator, target: float = TARGET_X) -> dict:
    """Landing statistics of one control u (2,) under the system noise alone."""
    velocity = control + VELOCITY_NOISE * rng.standard_normal((EVALUATION_SAMPLES, 2))
    landing = landing_x(velocity)
    error = target - landing
    return {
        "velocity": float(np.linalg.norm(control)),
        "error": float(error.mean()),
        "landing_std": float(landing.std()),
        "cost_std": float(np.abs(error).std()),
    }


def run_trial(*, gamma: float, seed: int, iterations: int) -> dict:
    """Learn u for one γ and seed with risk-sensitive NPG; returns the evaluated mean control."""
    started = time.process_time()
    rng = np.random.default_rng(seed)
    learner = NaturalPolicyGradient(
        Gaussian.isotropic(np.array(INITIAL_MEAN), INITIAL_STD),
        risk=RiskConfig(gamma=gamma),
        rng=rng,
        kl_bound=KL_BOUND,
    )
    for _ in range(iterations):
        control = learner.ask(SAMPLES_PER_ITERATION)
        learner.tell(control, rollout(control, rng))
    mean = learner.distribution.mean.copy()
    result = evaluate(mean, np.random.default_rng(10_000 + seed))
    result.update(
        {
            "gamma": gamma,
            "seed": seed,
            "control": mean.tolist(),
            "exploration_std": np.diag(learner.distribution.cholesky).tolist(),
            "cpu_s": time.process_time() - started,
        }
    )
    return result


def run(
    out: Path,
    *,
    seeds: int = 10,
    jobs: int = 2,
    iterations: int = DEFAULT_ITERATIONS,
    gammas: tuple[float, ...] = GAMMAS,
    progress: bool = True,
    figure: bool = True,
) -> dict:
    """Sweep γ × seeds, write `out/toy_badminton.json` (and .png); returns the JSON data."""
    check_count(seeds, "seeds")
    check_count(iterations, "iterations")
    tasks = [
        {"gamma": g, "seed": s, "iterations": iterations} for g in gammas for s in range(seeds)
    ]
    start = time.perf_counter()
    trials = run_trials(run_trial, tasks, jobs=jobs, description="toy-badminton", progress=progress)
    wall = time.perf_counter() - start
    results = []
    for gamma in gammas:
        group = [t for t in trials if t["gamma"] == gamma]
        entry = {"gamma": gamma}
        for key in ("velocity", "error", "landing_std", "cost_std"):
            entry[key] = summary([t[key] for t in group])
        entry["exploration_std"] = summary([math.hypot(*t["exploration_std"]) for t in group])
        results.append(entry)
    speeds = [r["velocity"]["mean"] for r in results]
    averse = [r["error"]["mean"] for r in results if r["gamma"] >= 10.0]
    data = {
        "x_des": TARGET_X,
        "velocity_noise": VELOCITY_NOISE,
        "samples_per_iteration": SAMPLES_PER_ITERATION,
        "iterations": iterations,
        "seeds": seeds,
        "algorithm": "npg",
        "kl_bound": KL_BOUND,
        "results": results,
        "spearman_velocity_gamma": spearman(list(gammas), speeds),
        "min_undershoot_gamma_ge_10": float(min(averse)) if averse else None,
        "wall_s": wall,
        "trial_cpu_s": float(sum(t["cpu_s"] for t in trials)),
    }
    write_json(out / "toy_badminton.json", data)
    if figure:
        from birdie.learning.experiments.figures import toy_badminton_figure

        toy_badminton_figure(data, out / "toy_badminton.png")
    return data
