"""Where learning starts: the demonstrations, the shipped IK baseline, or a policy file.

- ``demo`` — what a lab has on day one: the stroke ProMP learned from the demonstrations
  (``control/demos/strokes.npz``: underhand lifts to a grid over the hitting area, 1.4 s,
  hit at phase 0.5), and θ = the demonstrations' mean hit via-point [q_hit, q̇_hit] for every context (M = 0): no context-dependent fit and
  no truth. The exploration standard deviation of each θ entry is ``std_scale`` times the
  demonstrations' spread of it (at least ``MIN_STD``). The random Fourier features (the
  paper's policy class, bandwidth by Rajeswaran et al.) are drawn for contexts surveyed
  beforehand: the estimator's predictions of serves of the survey seed stream, taken the
  moment the planner would commit.
- ``default`` — the shipped inverse-kinematics baseline (``control/demos/default_policy.json``
  with ``default_stroke.npz``, 1.4 s, hit at phase 0.5), its own features and covariance.
- a path — a policy file written by ``birdie learn`` (its stroke with it) or any policy file
  for the default stroke.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from birdie.control.default_policy import DEFAULT_POLICY_PATH, default_stroke
from birdie.control.demos import load_strokes, stroke_promp
from birdie.control.promp import ProMP
from birdie.control.stroke import StrokeConfig
from birdie.harness.episode import EpisodeConfig, EpisodeRunner
from birdie.harness.errors import HarnessError
from birdie.harness.policy_file import load_policy_file
from birdie.harness.rollouts import SURVEY, rollout_seed
from birdie.learning.features import RandomFourierFeatures
from birdie.learning.policy import ContextualGaussianPolicy, PolicyInfo

#: Smallest exploration standard deviation of a θ entry at the demo start [rad, rad/s].
MIN_STD = 0.05
#: The demonstrations' stroke timing (they are made with StrokeConfig's).
DEMO_TIMING = (StrokeConfig.duration_s, StrokeConfig.hit_phase)
#: The shipped baseline's stroke timing (StrokeConfig's defaults).
DEFAULT_TIMING = (StrokeConfig.duration_s, StrokeConfig.hit_phase)


@dataclass(frozen=True)
class StartPolicy:
    """A policy to learn from, with its stroke: the policy, the ProMP, the stroke timing
    (duration [s], hit phase) and a name for the provenance."""

    policy: ContextualGaussianPolicy
    promp: ProMP
    timing: tuple[float, float]
    name: str

    def stroke_config(self, base: StrokeConfig) -> StrokeConfig:
        """``base`` with this stroke's timing."""
        return replace(base, duration_s=self.timing[0], hit_phase=self.timing[1])


class _Surveyed(Exception):
    def __init__(self, context: np.ndarray) -> None:
        self.context = context


def survey_contexts(
    config: EpisodeConfig, promp: ProMP, theta: np.ndarray, *, seed: int, n: int
) -> np.ndarray:
    """The estimator's prediction at the planner's first commit for n serves of the survey
    stream of ``seed``, (≤ n, 6); the arm never moves (each serve ends at the commit)."""
    runner = EpisodeRunner(config, promp=promp)

    def commit(context: np.ndarray) -> np.ndarray:
        raise _Surveyed(np.array(context))

    contexts = []
    for index in range(n):
        try:
            runner.play(commit, seed=rollout_seed(seed, SURVEY, index))
        except _Surveyed as surveyed:
            contexts.append(surveyed.context)
    if len(contexts) < 2:
        raise HarnessError(f"the context survey found {len(contexts)} commits in {n} serves")
    return np.array(contexts)


def demo_start(
    config: EpisodeConfig,
    *,
    seed: int,
    n_features: int = 50,
    std_scale: float = 0.5,
    survey: int = 40,
) -> StartPolicy:
    """The demonstrations' start (module docstring); features drawn with ``seed``."""
    strokes = load_strokes()
    promp = stroke_promp()
    theta0 = np.concatenate([strokes.q_hit.mean(axis=0), strokes.qd_hit.mean(axis=0)])
    spread = np.concatenate([strokes.q_hit.std(axis=0), strokes.qd_hit.std(axis=0)])
    std = np.maximum(std_scale * spread, MIN_STD)
    timing = (float(strokes.times[-1]), strokes.hit_phase)
    if not np.allclose(timing, DEMO_TIMING):
        raise HarnessError(f"the demonstrations' timing {timing} is not {DEMO_TIMING}")
    episode = replace(
        config, stroke=replace(config.stroke, duration_s=timing[0], hit_phase=timing[1])
    )
    contexts = survey_contexts(episode, promp, theta0, seed=seed, n=survey)
    features = RandomFourierFeatures.from_contexts(
        contexts, n_features, np.random.default_rng([seed, 4])
    )
    policy = ContextualGaussianPolicy.initial(
        features,
        theta0,
        std,
        covariance_type="diagonal",
        info=PolicyInfo(name="demo", version=0, algorithm="demo-mean"),
    )
    return StartPolicy(policy, promp, DEMO_TIMING, "demo")


def default_start() -> StartPolicy:
    """The shipped IK baseline and its stroke."""
    start = file_start(DEFAULT_POLICY_PATH)
    return StartPolicy(start.policy, default_stroke(), DEFAULT_TIMING, "default")


def file_start(path: str | Path) -> StartPolicy:
    """A policy file (with its stroke if it names one, else the default stroke)."""
    loaded = load_policy_file(path)
    promp = loaded.promp if loaded.promp is not None else default_stroke()
    timing = loaded.stroke_timing if loaded.stroke_timing is not None else DEFAULT_TIMING
    return StartPolicy(loaded.policy, promp, timing, str(path))


def make_start(kind: str, config: EpisodeConfig, *, seed: int, **options: float) -> StartPolicy:
    """``demo``, ``default`` or a policy file path (see the module docstring)."""
    if kind == "demo":
        return demo_start(config, seed=seed, **options)
    if kind == "default":
        return default_start()
    return file_start(kind)
