"""The learner node's parameters and the learner it starts with (new, or resumed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from birdie.learning.features import RandomFourierFeatures
from birdie.learning.learner_config import LearnerConfig, LearnerConfigError
from birdie.learning.learner_node import initial_learner
from birdie.learning.policy import ContextualGaussianPolicy, PolicyInfo


def _start_file(tmp_path: Path) -> str:
    rng = np.random.default_rng(0)
    features = RandomFourierFeatures.from_contexts(rng.normal(size=(50, 6)), 10, rng)
    policy = ContextualGaussianPolicy.initial(
        features, np.zeros(14), 0.1, info=PolicyInfo(version=2)
    )
    return str(policy.save(tmp_path / "start.json"))


def test_bad_parameters_are_refused_naming_the_allowed() -> None:
    """No `start`, an unknown algorithm, a batch of 0, a non-finite γ, a non-table `options`
    and an unknown parameter each raise LearnerConfigError saying what is allowed."""
    with pytest.raises(LearnerConfigError, match="`start` is required"):
        LearnerConfig()
    for params, message in (
        ({"algorithm": "sgd"}, r"`algorithm` must be one of \['npg', 'pg', 'ppo'"),
        ({"batch": 0}, "`batch` must be an integer >= 1"),
        ({"gamma": float("nan")}, "`gamma` must be a finite number"),
        ({"options": 3}, "`options` must be a table"),
        ({"batches": 3}, r"unknown learner parameter\(s\) \['batches'\]; allowed: \['algorithm'"),
    ):
        with pytest.raises(LearnerConfigError, match=message):
            LearnerConfig.from_params({"start": "p.json", **params})


def test_a_checkpoint_is_resumed_only_with_the_settings_it_was_made_with(tmp_path: Path) -> None:
    """Without a checkpoint file the learner starts from `start` at its version; with one it
    is resumed (even when `start` is gone); a checkpoint made with another batch or γ is a
    config error naming both values; an unreadable start policy is one too."""
    start = _start_file(tmp_path)
    checkpoint = tmp_path / "learner.ckpt"
    config = LearnerConfig(start=start, checkpoint=str(checkpoint), batch=4, gamma=1.0)
    learner, resumed = initial_learner(config)
    assert not resumed and learner.version == 2 and learner.batch == 4
    learner.save(checkpoint)
    Path(start).unlink()
    again, resumed = initial_learner(config)
    assert resumed and again.version == 2
    other = LearnerConfig(start=start, checkpoint=str(checkpoint), batch=5, gamma=2.0)
    with pytest.raises(
        LearnerConfigError, match=r"batch=4, gamma=1\.0; the parameters say batch=5, gamma=2\.0"
    ):
        initial_learner(other)
    with pytest.raises(LearnerConfigError, match="`start`: cannot load a policy"):
        initial_learner(LearnerConfig(start=start))
