"""Many in-process episodes of one policy, on a local process pool, each from its own seed.

A rollout is one serve played by an :class:`~birdie.harness.episode.EpisodeRunner` from a
seed that alone decides the serve, the system noise, the sensor noise and the exploration
noise ε (θ = Mᵀφ(s) + θ₀ + L ε, ε drawn once per serve; ``mean_action``: ε = 0). So the same
seeds give the same results whatever the number of worker processes and in whatever order
they run; the results come back in the seeds' order.

Seeds of a learning run come from (seed, iteration, index) (:func:`rollout_seed`);
evaluation serves from (seed, ``EVALUATION``, index), a stream no training run draws from.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from birdie.control.promp import ProMP
from birdie.harness.episode import EpisodeConfig, EpisodeResult, EpisodeRunner
from birdie.harness.errors import HarnessError
from birdie.learning.policy import ContextualGaussianPolicy

#: The iteration slot of evaluation serves: no learning iteration reaches it.
EVALUATION = 2**31 - 1
#: The iteration slot of the contexts surveyed before learning (the features' normalisation).
SURVEY = 2**31 - 2


def rollout_seed(seed: int, iteration: int, index: int) -> int:
    """The serve seed of rollout ``index`` of ``iteration`` in the run seeded ``seed``."""
    return int(np.random.SeedSequence([seed, iteration, index]).generate_state(1, np.uint32)[0])


@dataclass(frozen=True)
class PolicyActor:
    """θ for a context: the policy's mean plus L ε with ε (14,) fixed for one serve."""

    policy: ContextualGaussianPolicy
    noise: np.ndarray | None

    def __call__(self, context: np.ndarray) -> np.ndarray:
        mean = self.policy.mean(np.asarray(context, dtype=float))
        return mean if self.noise is None else mean + self.policy.cholesky @ self.noise


def play_one(
    runner: EpisodeRunner, policy: ContextualGaussianPolicy, seed: int, *, mean_action: bool
) -> EpisodeResult:
    """One rollout of ``policy`` from serve seed ``seed`` (see the module docstring)."""
    noise = (
        None if mean_action else np.random.default_rng([seed, 3]).standard_normal(policy.theta_dim)
    )
    return runner.play(PolicyActor(policy, noise), seed=seed)


_RUNNER: EpisodeRunner | None = None


def _init_worker(config: EpisodeConfig, promp: ProMP) -> None:
    global _RUNNER
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _RUNNER = EpisodeRunner(config, promp=promp)


def _play_chunk(
    policy: ContextualGaussianPolicy, seeds: Sequence[int], mean_action: bool
) -> list[EpisodeResult]:
    assert _RUNNER is not None
    return [play_one(_RUNNER, policy, s, mean_action=mean_action) for s in seeds]


class RolloutPool:
    """Plays batches of rollouts in this process (jobs = 1) or on ``jobs`` worker processes.

    config: the episode. promp: the stroke ProMP. jobs: worker processes, ≥ 1.
    Use as a context manager (the workers stop on exit).
    """

    def __init__(self, config: EpisodeConfig, promp: ProMP, *, jobs: int = 1) -> None:
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise HarnessError(f"`jobs` must be an integer ≥ 1, got {jobs!r}")
        self.config = config
        self.promp = promp
        self.jobs = jobs
        self._runner = EpisodeRunner(config, promp=promp) if jobs == 1 else None
        self._pool: concurrent.futures.ProcessPoolExecutor | None = None
        if jobs > 1:
            self._pool = concurrent.futures.ProcessPoolExecutor(
                max_workers=jobs,
                mp_context=multiprocessing.get_context("forkserver"),
                initializer=_init_worker,
                initargs=(config, promp),
            )

    def play(
        self, policy: ContextualGaussianPolicy, seeds: Sequence[int], *, mean_action: bool = False
    ) -> list[EpisodeResult]:
        """The rollouts of ``policy`` from ``seeds``, in their order."""
        seeds = [int(s) for s in seeds]
        if self._pool is None:
            return [play_one(self._runner, policy, s, mean_action=mean_action) for s in seeds]
        futures = {
            i: self._pool.submit(_play_chunk, policy, seeds[i :: self.jobs], mean_action)
            for i in range(min(self.jobs, len(seeds)))
        }
        results: list[EpisodeResult] = [None] * len(seeds)  # type: ignore[list-item]
        for i, future in futures.items():
            results[i :: self.jobs] = future.result()
        return results

    def close(self) -> None:
        """Stop the worker processes."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> RolloutPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
