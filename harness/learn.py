"""A learning run on the WAM in process: the ask/tell learners of ``birdie.learning`` on
in-process episodes (:mod:`birdie.harness.episode`), checkpointed every iteration.

Iteration i plays ``rollouts_per_iteration`` serves; rollout j's serve, system noise, sensor
noise and exploration noise come from the seed (seed, i, j) (:func:`~birdie.harness.rollouts.
rollout_seed`), θ = Mᵀφ(s) + θ₀ + L ε with s the estimator's prediction at the commit. The
learner is told the (θ, R, s) of every serve the planner committed on (a serve with no
commit has no θ; it still counts in the return rate and the returns' statistics). After
each iteration the whole state (learner with its optimiser and generator, the history) is
written atomically to ``DIR/checkpoint.pkl``, so a run killed at any point and resumed with
``--resume`` continues exactly: its ``learn.json`` and ``policy.json`` are bit for bit those
of an uninterrupted run, except each iteration's ``wall_s``.

Outputs: ``DIR/learn.json`` (settings, policy class, parameter count, reward hash, git
revision, one entry per iteration), ``DIR/policy.json`` (+ its stroke; loadable by
``birdie rally --policy``), ``DIR/learn.png``.
"""

from __future__ import annotations

import inspect
import json
import math
import os
import pickle
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from birdie.bus.outdir import output_dir_problem
from birdie.bus.provenance import git_revision
from birdie.control.reward import REWARD_KINDS, RefereeConfig, reward_hash
from birdie.harness.episode import EpisodeConfig, EpisodeResult
from birdie.harness.errors import HarnessError
from birdie.harness.policy_file import save_policy_file
from birdie.harness.rollouts import EVALUATION, RolloutPool, rollout_seed
from birdie.harness.start_policy import StartPolicy, make_start
from birdie.learning.algorithms import LEARNERS, Learner, make_learner
from birdie.learning.errors import LearningError
from birdie.learning.objectives import entropic_risk
from birdie.learning.policy import ContextualGaussianPolicy, PolicyInfo
from birdie.simrig.config import SERVE_MODES, RigConfig, ServeConfig, SystemNoise

#: Largest |γ| accepted (beyond it exp(−γR) over one batch is all in one sample).
MAX_GAMMA = 1000.0
CHECKPOINT = "checkpoint.pkl"

#: Each algorithm's settings for the WAM (the step sizes of its own ask/tell class).
ALGORITHM_OPTIONS: dict[str, dict[str, float]] = {
    "ppo": {"learning_rate": 0.03, "clip": 0.2},
    "pg": {"learning_rate": 0.03},
    "npg": {"kl_bound": 0.05},
    "reps": {"kl_bound": 0.5, "min_variance": 1e-4},
    "rwr": {},
}


@dataclass(frozen=True, kw_only=True)
class LearnSettings:
    """One learning run.

    algorithm: one of ppo, pg, npg, reps, rwr. gamma: risk factor γ, |γ| ≤ 1000.
    start: "demo", "default" or a policy file. rollouts_per_iteration: serves per update,
    ≥ 2. iterations: updates, ≥ 1. seed: the run's seed (features, every rollout).
    reward: "paper" or "tradeoff". serve_mode: "random" or "fixed". noise: the rig's
    unobservable system noise (:meth:`SystemNoise.unobservable`) on or off.
    n_features: random Fourier features of the demo start. jobs: worker processes, ≥ 1.
    eval_every: every this many iterations (and after the last), play the policy's mean
        action on ``eval_serves`` serves of the evaluation stream of ``seed``, which no
        rollout draws from; 0: never.
    """

    algorithm: str = "ppo"
    gamma: float = 0.0
    start: str = "demo"
    rollouts_per_iteration: int = 35
    iterations: int = 150
    seed: int = 0
    reward: str = "paper"
    serve_mode: str = "random"
    noise: bool = False
    n_features: int = 50
    jobs: int = 1
    options: dict[str, float] = field(default_factory=dict)
    eval_every: int = 0
    eval_serves: int = 50

    def __post_init__(self) -> None:
        if self.algorithm not in LEARNERS:
            raise HarnessError(
                f"unknown algorithm {self.algorithm!r}; choose one of {sorted(LEARNERS)}"
            )
        if not (math.isfinite(self.gamma) and abs(self.gamma) <= MAX_GAMMA):
            raise HarnessError(f"|gamma| must be at most {MAX_GAMMA:g}, got {self.gamma!r}")
        for name, low in (
            ("rollouts_per_iteration", 2), ("iterations", 1), ("jobs", 1),
            ("eval_every", 0), ("eval_serves", 1),
        ):  # fmt: skip
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise HarnessError(f"`{name}` must be an integer ≥ {low}, got {value!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise HarnessError(f"`seed` must be an integer ≥ 0, got {self.seed!r}")
        if self.reward not in REWARD_KINDS:
            raise HarnessError(f"`reward` must be one of {REWARD_KINDS}, got {self.reward!r}")
        if self.serve_mode not in SERVE_MODES:
            raise HarnessError(
                f"`serve_mode` must be one of {SERVE_MODES}, got {self.serve_mode!r}"
            )
        accepted = set(inspect.signature(LEARNERS[self.algorithm]).parameters) - {
            "distribution", "risk", "rng",
        }  # fmt: skip
        unknown = sorted(set(self.options) - accepted)
        if unknown:
            raise HarnessError(
                f"unknown option(s) {unknown} of {self.algorithm}; allowed: {sorted(accepted)}"
            )
        if self.start not in ("demo", "default") and not Path(self.start).is_file():
            raise HarnessError(
                f"`start` must be demo, default or an existing policy file, got {self.start!r}"
            )

    def episode_config(self) -> EpisodeConfig:
        """The episode every rollout of this run plays (before the start's stroke timing)."""
        rig = RigConfig(
            serve=ServeConfig(mode=self.serve_mode),
            noise=SystemNoise.unobservable() if self.noise else SystemNoise(),
        )
        return EpisodeConfig(rig=rig, referee=RefereeConfig(kind=self.reward))

    def learner_options(self) -> dict[str, float]:
        """The algorithm's options: its WAM defaults, overridden by ``options``."""
        return {**ALGORITHM_OPTIONS[self.algorithm], **self.options}


@dataclass
class _State:
    """What a checkpoint holds."""

    settings: LearnSettings
    start: StartPolicy
    learner: Learner
    iteration: int = 0
    rollouts: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)


def batch_figures(results: list[EpisodeResult], gamma: float, net_x: float) -> dict[str, Any]:
    """Return rate, mean, variance and entropic risk of R, racket speed over hits (with
    their count) and landing depth over returns, of one batch."""
    returns = np.array([r.reward for r in results])
    hits = [r.racket_speed_at_hit for r in results if r.hit]
    depths = [r.landing_depth_m(net_x) for r in results if r.returned]
    return {
        "return_rate": sum(r.returned for r in results) / len(results),
        "mean_return": float(returns.mean()),
        "var_return": float(returns.var()),
        "risk": float(entropic_risk(returns, gamma)),
        "racket_speed_at_hit": float(np.mean(hits)) if hits else 0.0,
        "hits": len(hits),
        "landing_depth_m": float(np.mean(depths)) if depths else None,
    }


class LearningRun:
    """One ``birdie learn`` run into ``out`` (see the module docstring).

    resume: continue from ``out/checkpoint.pkl`` if it exists (its settings win; a
    checkpoint of different settings is an error).
    """

    def __init__(self, settings: LearnSettings, out: Path, *, resume: bool = False) -> None:
        self.settings = settings
        self.out = Path(out)
        self.resume = resume
        check_writable(self.out)

    def run(self, *, progress: bool = True) -> dict[str, Any]:
        """Learn to the last iteration, write the outputs, return learn.json's content."""
        state = self._load() if self.resume else None
        if state is None:
            state = self._fresh()
        settings = state.settings
        config = self._episode(state)
        bar = _progress(settings.iterations, state.iteration, progress)
        with RolloutPool(config, state.start.promp, jobs=settings.jobs) as pool:
            while state.iteration < settings.iterations:
                self._iterate(state, pool, config)
                self._checkpoint(state)
                if bar is not None:
                    last = state.history[-1]
                    bar.set_postfix(
                        returned=f"{last['return_rate']:.2f}", R=f"{last['mean_return']:.3f}"
                    )
                    bar.update(1)
        if bar is not None:
            bar.close()
        return self._write(state)

    # --- state ---
    def _fresh(self) -> _State:
        settings = self.settings
        start = make_start(
            settings.start,
            settings.episode_config(),
            seed=settings.seed,
            **({"n_features": settings.n_features} if settings.start == "demo" else {}),
        )
        learner = make_learner(
            settings.algorithm,
            start.policy,
            gamma=settings.gamma,
            rng=np.random.default_rng([settings.seed, 5]),
            **settings.learner_options(),
        )
        return _State(settings=settings, start=start, learner=learner)

    def _load(self) -> _State | None:
        path = self.out / CHECKPOINT
        if not path.is_file():
            return None
        with path.open("rb") as handle:
            state: _State = pickle.load(handle)
        ours = replace(self.settings, jobs=state.settings.jobs)
        if ours != state.settings:
            raise HarnessError(
                f"{path} was written by a run with other settings ({state.settings}); "
                "use another --out or the same settings"
            )
        state.settings = replace(state.settings, jobs=self.settings.jobs)
        return state

    def _checkpoint(self, state: _State) -> None:
        path = self.out / CHECKPOINT
        tmp = path.with_name(path.name + ".tmp")
        with tmp.open("wb") as handle:
            pickle.dump(state, handle, protocol=pickle.HIGHEST_PROTOCOL)
            handle.flush()
            os.fsync(handle.fileno())
        tmp.replace(path)

    @staticmethod
    def _episode(state: _State) -> EpisodeConfig:
        config = state.settings.episode_config()
        return replace(config, stroke=state.start.stroke_config(config.stroke))

    # --- one iteration ---
    def _iterate(self, state: _State, pool: RolloutPool, config: EpisodeConfig) -> None:
        settings, learner = state.settings, state.learner
        began = time.perf_counter()
        seeds = [
            rollout_seed(settings.seed, state.iteration, j)
            for j in range(settings.rollouts_per_iteration)
        ]
        results = pool.play(learner.distribution, seeds)
        told = [r for r in results if r.committed]
        kl = 0.0
        if len(told) >= 2:
            try:
                update = learner.tell(
                    np.array([r.theta for r in told]),
                    np.array([r.reward for r in told]),
                    np.array([r.context for r in told]),
                )
                kl = update.kl
            except LearningError as error:
                raise HarnessError(f"iteration {state.iteration}: {error}") from error
        state.rollouts += len(results)
        entry = {
            "iteration": state.iteration,
            "rollouts": state.rollouts,
            **batch_figures(results, settings.gamma, config.referee.net_x),
            "committed": len(told),
            "kl": float(kl),
            "wall_s": time.perf_counter() - began,
        }
        state.iteration += 1
        every = settings.eval_every
        if every and (state.iteration % every == 0 or state.iteration == settings.iterations):
            entry["evaluation"] = self._evaluate(state, pool)
        state.history.append(entry)

    @staticmethod
    def _evaluate(state: _State, pool: RolloutPool) -> dict[str, float | int]:
        """The updated policy's mean action on the evaluation stream's first serves."""
        settings = state.settings
        seeds = [rollout_seed(settings.seed, EVALUATION, j) for j in range(settings.eval_serves)]
        results = pool.play(state.learner.distribution, seeds, mean_action=True)
        returned = sum(r.returned for r in results)
        return {
            "serves": len(results),
            "returned": returned,
            "return_rate": returned / len(results),
            "mean_return": float(np.mean([r.reward for r in results])),
        }

    # --- outputs ---
    def _write(self, state: _State) -> dict[str, Any]:
        settings = state.settings
        config = self._episode(state)
        policy: ContextualGaussianPolicy = state.learner.distribution
        policy = policy.with_info(
            PolicyInfo(
                name=f"learned-{settings.algorithm}",
                version=state.iteration,
                gamma=settings.gamma,
                algorithm=settings.algorithm,
                iteration=state.iteration,
            )
        )
        digest = reward_hash(config.referee)
        save_policy_file(
            self.out / "policy.json",
            policy,
            state.start.promp,
            duration_s=state.start.timing[0],
            hit_phase=state.start.timing[1],
            provenance={
                "algorithm": settings.algorithm,
                "gamma": settings.gamma,
                "rollouts": state.rollouts,
                "seed": settings.seed,
                "start": state.start.name,
                "reward": settings.reward,
                "reward_hash": digest,
                "noise": settings.noise,
                "serve_mode": settings.serve_mode,
            },
        )
        report = {
            "algorithm": settings.algorithm,
            "gamma": settings.gamma,
            "start": settings.start,
            "seed": settings.seed,
            "rollouts_per_iteration": settings.rollouts_per_iteration,
            "reward": settings.reward,
            "noise": settings.noise,
            "serve_mode": settings.serve_mode,
            "options": settings.learner_options(),
            "policy_class": policy_class(policy),
            "n_features": policy.features.n_features,
            "n_parameters": policy.n_params,
            "reward_hash": digest,
            "git_revision": git_revision(),
            "iterations": state.history,
        }
        (self.out / "learn.json").write_text(json.dumps(report, indent=1) + "\n")
        plot_learning(report, self.out / "learn.png")
        return report


def policy_class(policy: ContextualGaussianPolicy) -> str:
    """A one-line description of the policy class."""
    return (
        f"contextual linear-Gaussian N(θ | Mᵀφ(s) + θ₀, Σ), φ: {policy.features.n_features}"
        f" random Fourier features (+ bias) of s (6), θ (14), {policy.covariance_type} Σ"
    )


def plot_learning(report: dict[str, Any], path: Path) -> None:
    """Return rate and mean return per iteration (the learning curve) to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    history = report["iterations"]
    rollouts = [h["rollouts"] for h in history]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    top.plot(rollouts, [h["return_rate"] for h in history], label="exploring batch")
    evaluated = [h for h in history if "evaluation" in h]
    if evaluated:
        top.plot(
            [h["rollouts"] for h in evaluated],
            [h["evaluation"]["return_rate"] for h in evaluated],
            "o-",
            label=f"mean action, {evaluated[0]['evaluation']['serves']} evaluation serves",
        )
        top.legend(loc="lower right", fontsize="small")
    top.set_ylabel("return rate")
    top.set_ylim(-0.02, 1.02)
    bottom.plot(rollouts, [h["mean_return"] for h in history])
    bottom.set_ylabel("mean return R")
    bottom.set_xlabel("rollouts")
    top.set_title(
        f"{report['algorithm']}, γ = {report['gamma']:g}, start {report['start']}, "
        f"seed {report['seed']}"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def check_writable(out: Path) -> None:
    """Create ``out`` if need be; HarnessError when a file cannot be written in it."""
    problem = output_dir_problem(out)
    if problem is not None:
        raise HarnessError(problem)


def _progress(total: int, done: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit="it", desc="learn", dynamic_ncols=True)


def settings_dict(settings: LearnSettings) -> dict[str, Any]:
    """The settings as plain values."""
    return asdict(settings)
