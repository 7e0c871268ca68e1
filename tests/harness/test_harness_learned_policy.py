"""The shipped policy learned from the demonstrations (``control/demos/learned_policy.json``):
its file says how it was learned, its stroke is the demonstrations' ProMP, and (slow) its
mean action returns what docs/results.md reports on the evaluation serves."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from birdie.control.demos import stroke_promp
from birdie.control.reward import RefereeConfig, reward_hash
from birdie.harness.compare import returned
from birdie.harness.policy_file import check_policy_file
from birdie.harness.rollouts import EVALUATION, rollout_seed
from birdie.harness.start_policy import DEMO_TIMING, file_start

LEARNED = Path(__file__).resolve().parents[2] / "control" / "demos" / "learned_policy.json"
#: docs/results.md: the mean action returns 173 of the first 200 serves of the evaluation
#: stream of seed 21 (in process, the estimator's context); the IK baseline 174.
RETURNED_OF_200 = 173


def test_the_learned_policy_says_how_it_was_learned() -> None:
    loaded = check_policy_file(LEARNED)
    provenance = loaded.provenance
    assert provenance["start"] == "demo" and provenance["algorithm"] == "reps"
    assert provenance["gamma"] == 0.0 and provenance["seed"] == 1
    assert provenance["rollouts"] == 6000 == 50 * provenance["iterations"]
    assert provenance["reward_hash"] == reward_hash(RefereeConfig())
    assert loaded.stroke_timing == DEMO_TIMING
    demos = stroke_promp()
    np.testing.assert_array_equal(loaded.promp.weight_mean, demos.weight_mean)
    np.testing.assert_array_equal(loaded.promp.weight_cov, demos.weight_cov)
    assert loaded.policy.features.n_features == provenance["n_features"] == 10


@pytest.mark.slow
def test_the_learned_policy_returns_what_the_results_say() -> None:
    """The first 200 evaluation serves of seed 21 (which no rollout of the run drew), mean
    action: within 3 serves of the reported count (the episode is deterministic; the slack
    is for a BLAS that rounds differently)."""
    seeds = [rollout_seed(21, EVALUATION, i) for i in range(200)]
    count = sum(returned(file_start(LEARNED), seeds, noise=False, jobs=2))
    assert abs(count - RETURNED_OF_200) <= 3, count
