"""``birdie experiment wam-badminton``: the paper's robot-badminton sweep in the rig.

One independent learning run (:mod:`birdie.harness.learn`) per (γ, seed), each in its own
directory ``DIR/runs/gamma<γ>_seed<s>/`` with its checkpoint, so ``--resume`` continues a
sweep where it stopped. The runs go to a local process pool (``--jobs``) or, with ``--ray
ADDRESS``, to a Ray cluster (``local`` starts a Ray instance on this machine) — the same
function either way. Each run's final policy is then evaluated with the mean action on
``eval_serves`` serves of the evaluation seed stream, which no run trains on.

``DIR/wam_badminton.json`` holds every number behind the figure: the reward hash, and per
(γ, seed) the learning curve (mean return per iteration) and the final figures
(``mean_return``, ``var_return``, ``racket_speed_at_hit``, ``return_rate``,
``landing_depth_m``), plus the across-γ statistics: the Spearman correlation of the final
landing depth with γ and its permutation p-value, and Var[R] for γ > 0 against γ < 0.
``DIR/wam_badminton.png`` draws the paper's four panels (convergence per γ; final E[R],
Var[R] and v_hit against γ), with the return rate beside E[R].
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import multiprocessing
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from birdie.control.reward import reward_hash
from birdie.harness.errors import HarnessError
from birdie.harness.learn import LearningRun, LearnSettings, batch_figures
from birdie.harness.rollouts import EVALUATION, RolloutPool, rollout_seed
from birdie.harness.start_policy import file_start

#: The paper's γ of the fixed-serve sweep (it shows γ ≥ 0; we add the risk-seeking −1).
PAPER_GAMMAS = (-1.0, 0.0, 0.5, 1.0, 2.0, 5.0)
#: The evaluation stream's seed: shared by every run, so their finals are paired.
EVAL_SEED = 1_000_003


@dataclass(frozen=True, kw_only=True)
class SweepSettings:
    """A sweep: γ values, seeds per γ, the learning settings every run shares, the
    evaluation serves per run (≥ 1), worker processes, and a Ray address (None: local)."""

    gammas: tuple[float, ...] = PAPER_GAMMAS
    seeds: int = 3
    base: LearnSettings = field(default_factory=lambda: LearnSettings(serve_mode="fixed"))
    eval_serves: int = 500
    jobs: int = 2
    ray: str | None = None

    def __post_init__(self) -> None:
        if not self.gammas:
            raise HarnessError("--gammas must name at least one γ")
        for name in ("seeds", "eval_serves", "jobs"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise HarnessError(f"`{name}` must be an integer ≥ 1, got {value!r}")
        for gamma in self.gammas:
            replace(self.base, gamma=gamma)  # validates |γ|


def quick_settings(base: LearnSettings) -> SweepSettings:
    """A sweep small enough for the default tests (well under a minute)."""
    return SweepSettings(
        gammas=(0.0, 1.0),
        seeds=1,
        base=replace(base, iterations=2, rollouts_per_iteration=3, start="default"),
        eval_serves=4,
        jobs=1,
    )


def run_one(settings: LearnSettings, out: Path, eval_serves: int, resume: bool) -> dict[str, Any]:
    """One (γ, seed) run and its evaluation (module docstring); a plain dict."""
    report = LearningRun(settings, out, resume=resume).run(progress=False)
    start = file_start(out / "policy.json")
    config = replace(
        settings.episode_config(), stroke=start.stroke_config(settings.episode_config().stroke)
    )
    seeds = [rollout_seed(EVAL_SEED, EVALUATION, i) for i in range(eval_serves)]
    with RolloutPool(config, start.promp) as pool:
        results = pool.play(start.policy, seeds, mean_action=True)
    final = batch_figures(results, settings.gamma, config.referee.net_x)
    final["serves"] = len(results)
    return {
        "gamma": settings.gamma,
        "seed": settings.seed,
        "curve": [entry["mean_return"] for entry in report["iterations"]],
        "return_rate_curve": [entry["return_rate"] for entry in report["iterations"]],
        "rollouts": report["iterations"][-1]["rollouts"],
        "final": final,
        "returned": [bool(r.returned) for r in results],
        "reward_hash": report["reward_hash"],
    }


def run_sweep(
    sweep: SweepSettings, out: Path, *, resume: bool = False, progress: bool = True
) -> dict[str, Any]:
    """Every (γ, seed) run, evaluated; writes and returns ``wam_badminton.json``'s content."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    began = time.perf_counter()
    jobs = [
        (
            replace(sweep.base, gamma=float(gamma), seed=seed, jobs=1),
            out / "runs" / f"gamma{gamma:g}_seed{seed}",
        )
        for gamma in sweep.gammas
        for seed in range(sweep.seeds)
    ]
    if sweep.ray is not None:
        results = _on_ray(sweep, jobs, resume)
    else:
        results = _on_pool(sweep, jobs, resume, progress)
    hashes = {r.pop("reward_hash") for r in results}
    if len(hashes) != 1:
        raise HarnessError(f"the runs used different rewards: {sorted(hashes)}")
    digest = hashes.pop()
    if digest != reward_hash(sweep.base.episode_config().referee):
        raise HarnessError("a run's reward differs from this sweep's (resumed with other code?)")
    data = {
        "experiment": "wam-badminton",
        "reward": sweep.base.reward,
        "reward_hash": digest,
        "algorithm": sweep.base.algorithm,
        "start": sweep.base.start,
        "serve_mode": sweep.base.serve_mode,
        "noise": sweep.base.noise,
        "rollouts_per_iteration": sweep.base.rollouts_per_iteration,
        "iterations": sweep.base.iterations,
        "gammas": list(sweep.gammas),
        "seeds": sweep.seeds,
        "eval_serves": sweep.eval_serves,
        "results": results,
        "statistics": sweep_statistics(results),
        "wall_s": time.perf_counter() - began,
    }
    (out / "wam_badminton.json").write_text(json.dumps(data, indent=1) + "\n")
    plot_sweep(data, out / "wam_badminton.png")
    return data


def _on_pool(sweep: SweepSettings, jobs: list, resume: bool, progress: bool) -> list[dict]:
    if sweep.jobs == 1 or len(jobs) == 1:
        return [run_one(s, path, sweep.eval_serves, resume) for s, path in jobs]
    context = multiprocessing.get_context("forkserver")
    with concurrent.futures.ProcessPoolExecutor(sweep.jobs, mp_context=context) as pool:
        futures = [pool.submit(run_one, s, p, sweep.eval_serves, resume) for s, p in jobs]
        return [f.result() for f in futures]


def _on_ray(sweep: SweepSettings, jobs: list, resume: bool) -> list[dict]:
    try:
        import ray
    except ImportError as error:
        raise HarnessError("--ray needs the ray package (pip install 'birdie[ray]')") from error
    if not ray.is_initialized():
        if sweep.ray == "local":
            ray.init(num_cpus=sweep.jobs, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=sweep.ray, log_to_driver=False)
    remote = ray.remote(num_cpus=1)(run_one)
    return ray.get([remote.remote(s, p, sweep.eval_serves, resume) for s, p in jobs])


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's rank correlation of x and y (n,), average ranks for ties."""
    from scipy.stats import spearmanr

    return float(spearmanr(x, y).statistic)


def permutation_p(x: np.ndarray, y: np.ndarray, *, n: int = 10_000, seed: int = 0) -> float:
    """Two-sided permutation p-value of Spearman's ρ(x, y) (y permuted ``n`` times)."""
    observed = abs(spearman(x, y))
    rng = np.random.default_rng(seed)
    hits = sum(abs(spearman(x, rng.permutation(y))) >= observed - 1e-12 for _ in range(n))
    return (hits + 1) / (n + 1)


def sweep_statistics(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Landing depth against γ (Spearman ρ, permutation p over the runs that returned any
    serve) and the mean Var[R] of γ > 0 and of γ < 0."""
    depth = [(r["gamma"], r["final"]["landing_depth_m"]) for r in results]
    depth = [(g, d) for g, d in depth if d is not None]
    out: dict[str, Any] = {"runs_with_returns": len(depth)}
    if len(depth) >= 3 and len({g for g, _ in depth}) >= 2:
        g, d = (np.array(v, dtype=float) for v in zip(*depth, strict=True))
        out["depth_spearman"] = spearman(g, d)
        out["depth_spearman_p"] = permutation_p(g, d, n=2000)
    for name, keep in (
        ("var_return_averse", lambda g: g > 0),
        ("var_return_seeking", lambda g: g < 0),
    ):
        values = [r["final"]["var_return"] for r in results if keep(r["gamma"])]
        out[name] = float(np.mean(values)) if values else None
    return out


def plot_sweep(data: dict[str, Any], path: Path) -> None:
    """The paper's four panels (convergence per γ; final E[R] with the return rate, Var[R]
    and v_hit against γ) to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = data["results"]
    gammas = sorted({r["gamma"] for r in results})
    fig, axes = plt.subplots(2, 2, figsize=(9, 6.5))
    curves, mean_r, var_r, speed = axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1]
    for gamma in gammas:
        runs = [np.array(r["curve"]) for r in results if r["gamma"] == gamma]
        length = min(len(c) for c in runs)
        curves.plot(np.mean([c[:length] for c in runs], axis=0), label=f"γ={gamma:g}")
    curves.set_xlabel("iteration")
    curves.set_ylabel("mean return (exploring)")
    curves.legend(fontsize=7)

    def per_gamma(key: str) -> tuple[np.ndarray, np.ndarray]:
        values = [[r["final"][key] for r in results if r["gamma"] == g] for g in gammas]
        return np.array([np.mean(v) for v in values]), np.array([np.std(v) for v in values])

    for axis, key, label in (
        (mean_r, "mean_return", "E[R] (mean action)"),
        (var_r, "var_return", "Var[R] (mean action)"),
        (speed, "racket_speed_at_hit", "v_hit [m/s]"),
    ):
        mean, std = per_gamma(key)
        axis.errorbar(gammas, mean, yerr=std, marker="o", capsize=3)
        axis.set_xlabel("γ")
        axis.set_ylabel(label)
    rate, _ = per_gamma("return_rate")
    twin = mean_r.twinx()
    twin.plot(gammas, rate, "s--", color="tab:green")
    twin.set_ylabel("return rate", color="tab:green")
    twin.set_ylim(-0.02, 1.02)
    fig.suptitle(
        f"wam-badminton: {data['algorithm']}, {data['rollouts_per_iteration']} × "
        f"{data['iterations']}, {data['seeds']} seeds, {data['serve_mode']} serve, "
        f"reward {data['reward']}"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def finite_or_none(value: float) -> float | None:
    """value, or None where it is not finite (JSON has no nan)."""
    return value if math.isfinite(value) else None
