"""EpisodeLearner: which episodes it learns from, its batches and versions, its checkpoint,
and learning again from an MCAP log."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from birdie.bus import codec, keys
from birdie.bus.record import McapSink, RecordConfig
from birdie.bus.schemas.birdie_pb2 import Episode, Policy
from birdie.learning.episode_learner import (
    REFUSALS,
    EpisodeLearner,
    policies_from_log,
)
from birdie.learning.errors import CheckpointError, InvalidParameterError
from birdie.learning.features import RandomFourierFeatures
from birdie.learning.policy import ContextualGaussianPolicy, PolicyInfo

START_VERSION = 3
INCARNATION = 0x5EED << 32


def _start(seed: int = 0) -> ContextualGaussianPolicy:
    rng = np.random.default_rng(seed)
    contexts = rng.normal([0.7, 0.0, 1.2, -1.3, 0.0, -6.0], 0.1, size=(100, 6))
    features = RandomFourierFeatures.from_contexts(contexts, 24, rng)
    return ContextualGaussianPolicy.initial(
        features,
        rng.normal(size=14),
        0.1,
        info=PolicyInfo(name="start", version=START_VERSION, algorithm="ik-rff-fit"),
    )


def _episode(
    index: int, rng: np.random.Generator, policy: ContextualGaussianPolicy, version: int, **fields
) -> Episode:
    context = rng.normal([0.7, 0.0, 1.2, -1.3, 0.0, -6.0], 0.1)
    theta = policy.sample(context[None, :], rng)[0]
    values = {
        "stamp_ns": 1_000_000 * (index + 1),
        "episode_id": INCARNATION | index,
        "serve_id": index,
        "policy_version": version,
        "context": context.tolist(),
        "theta": theta.tolist(),
        "reward": float(-np.abs(theta - 0.2).sum()),
        "evaluation": False,
    }
    values.update(fields)
    return Episode(**values)


def _lockstep_episodes(n: int, batch: int, seed: int = 1) -> list[Episode]:
    """Episodes as a controller in lockstep plays them: batch b with version START + b."""
    rng = np.random.default_rng(seed)
    policy = _start()
    return [_episode(i, rng, policy, START_VERSION + i // batch) for i in range(n)]


def _learner(batch: int, algorithm: str = "ppo", **options) -> EpisodeLearner:
    return EpisodeLearner(
        _start(), algorithm=algorithm, gamma=0.5, batch=batch, seed=11, options=options
    )


def _feed(learner: EpisodeLearner, episodes: list[Episode]) -> list[bytes]:
    return [
        r.policy.SerializeToString() for r in map(learner.offer, episodes) if r.policy is not None
    ]


def test_every_refusal_is_counted_and_never_learned_from() -> None:
    """Each refusal reason, an evaluation and a stale episode are counted once under their
    own name and do not join the batch: the policy after three good episodes equals the one
    from those three alone."""
    rng = np.random.default_rng(2)
    policy = _start()
    good = [_episode(i, rng, policy, START_VERSION) for i in range(3)]
    bad = [
        "not an episode",
        Episode.FromString(good[0].SerializeToString()),
        _episode(10, rng, policy, START_VERSION + 1),
        _episode(11, rng, policy, START_VERSION, context=[], theta=[]),
        _episode(12, rng, policy, START_VERSION, context=[0.0] * 5),
        _episode(13, rng, policy, START_VERSION, theta=[float("nan")] * 14),
        _episode(14, rng, policy, START_VERSION, reward=float("-inf")),
        _episode(15, rng, policy, START_VERSION, evaluation=True),
        _episode(16, rng, policy, START_VERSION - 1),
    ]
    learner = _learner(batch=3)
    first = learner.offer(good[0])
    results = [learner.offer(item) for item in bad]
    statuses = [r.status for r in results]
    assert first.accepted and first.policy is None
    assert statuses == [
        "wrong_type",
        "duplicate",
        "future_version",
        "no_stroke",
        "wrong_dimensions",
        "wrong_dimensions",
        "non_finite_reward",
        "evaluation",
        "stale",
    ]
    assert all(r.policy is None and r.detail for r in results)
    assert all(r.refused for r in results[:7]) and not any(r.refused for r in results[7:])
    assert learner.pending == 1 and learner.version == START_VERSION
    counts = learner.counts
    assert {k: counts[k] for k in REFUSALS} == {
        "wrong_type": 1,
        "duplicate": 1,
        "future_version": 1,
        "no_stroke": 1,
        "wrong_dimensions": 2,
        "non_finite_reward": 1,
    }
    assert counts["evaluation"] == 1 and counts["stale"] == 1 and counts["accepted"] == 1
    mixed = _feed(learner, good[1:])
    clean = _feed(_learner(batch=3), good)
    assert len(mixed) == 1 and mixed == clean


def test_a_full_batch_gives_the_next_version_with_its_provenance() -> None:
    """Every `batch` accepted episodes give one birdie.Policy: version + 1, the learner's
    iteration, the batch's last episode id and stamp, the algorithm and γ; its parameters
    are what the algorithm makes of the batch. Episodes of the old version are then stale."""
    episodes = _lockstep_episodes(8, batch=4)
    learner = _learner(batch=4, algorithm="npg", kl_bound=0.05)
    results = [learner.offer(e) for e in episodes]
    policies = [r.policy for r in results if r.policy is not None]
    assert [results.index(r) for r in results if r.policy is not None] == [3, 7]
    first, second = policies
    assert (first.version, first.iteration, first.last_episode_id) == (
        START_VERSION + 1,
        1,
        episodes[3].episode_id,
    )
    assert (second.version, second.iteration, second.last_episode_id) == (
        START_VERSION + 2,
        2,
        episodes[7].episode_id,
    )
    assert first.stamp_ns == episodes[3].stamp_ns and first.name == "start"
    assert first.algorithm == "npg" and first.gamma == 0.5
    assert learner.version == START_VERSION + 2
    assert learner.policy_message().SerializeToString() == second.SerializeToString()
    from birdie.learning.algorithms import make_learner

    reference = make_learner(
        "npg", _start(), gamma=0.5, rng=np.random.default_rng(11), kl_bound=0.05
    )
    batch = episodes[:4]
    reference.tell(
        np.array([e.theta for e in batch]),
        np.array([e.reward for e in batch]),
        np.array([e.context for e in batch]),
    )
    got = ContextualGaussianPolicy.from_proto(first)
    np.testing.assert_array_equal(got.mean_weights, reference.distribution.mean_weights)
    np.testing.assert_array_equal(got.cholesky, reference.distribution.cholesky)
    assert not np.array_equal(got.mean_weights, _start().mean_weights)
    late = _episode(99, np.random.default_rng(3), _start(), START_VERSION + 1)
    assert learner.offer(late).status == "stale"


@pytest.mark.parametrize(
    ("algorithm", "options"),
    [
        ("pg", {}),
        ("npg", {}),
        ("ppo", {}),
        ("reps", {"min_variance": 1e-4}),
        ("rwr", {"min_variance": 1e-4}),
    ],
)
def test_a_checkpoint_continues_bit_for_bit(tmp_path: Path, algorithm: str, options) -> None:
    """Episodes 1..N fed straight, and 1..k fed, saved (mid-batch), loaded into a new
    object and k+1..N fed, publish byte-identical policies; the loaded learner refuses the
    episodes it had seen as duplicates."""
    n, batch, k = 15, 5, 7
    episodes = _lockstep_episodes(n, batch)
    straight = _feed(_learner(batch, algorithm, **options), episodes)
    assert len(straight) == n // batch
    first = _learner(batch, algorithm, **options)
    before = _feed(first, episodes[:k])
    path = first.save(tmp_path / "learner.ckpt")
    assert not (tmp_path / "learner.ckpt.tmp").exists()
    del first
    resumed = EpisodeLearner.load(path)
    assert resumed.pending == k % batch
    after = _feed(resumed, episodes[k:])
    assert before + after == straight
    assert resumed.offer(episodes[0]).status == "duplicate"


def test_a_failed_update_drops_the_batch_and_keeps_the_version() -> None:
    """RWR without a variance floor cannot fit a 14-dim covariance to 3 samples: the update
    fails, is counted and described, the batch is dropped, the version and the algorithm's
    state stay, and the next batch of the same version is taken."""
    learner = _learner(batch=3, algorithm="rwr")
    results = [learner.offer(e) for e in _lockstep_episodes(3, batch=100)]
    assert all(r.accepted and r.policy is None for r in results)
    assert learner.counts["update_failed"] == 1 and learner.counts["updates"] == 0
    assert "failed" in learner.last_failure and learner.version == START_VERSION
    assert learner.pending == 0 and learner._learner.iteration == 0
    again = _lockstep_episodes(6, batch=100, seed=5)[3:]
    assert [learner.offer(e).status for e in again] == ["accepted"] * 3


def test_bad_settings_and_bad_checkpoints_are_refused(tmp_path: Path) -> None:
    """A batch below 1, a negative seed, an unknown algorithm or an option it does not take
    raise InvalidParameterError naming what is allowed; a missing file, a file that is no
    pickle and a pickle of something else raise CheckpointError."""
    with pytest.raises(InvalidParameterError, match="`batch` must be an integer ≥ 1"):
        _learner(batch=0)
    with pytest.raises(InvalidParameterError, match="`seed`"):
        EpisodeLearner(_start(), algorithm="pg", gamma=0.0, batch=1, seed=-1)
    with pytest.raises(InvalidParameterError, match="choose one of"):
        _learner(batch=1, algorithm="sgd")
    with pytest.raises(InvalidParameterError, match="do not fit algorithm 'pg'"):
        _learner(batch=1, algorithm="pg", kl_bound=0.1)
    with pytest.raises(CheckpointError, match="cannot read"):
        EpisodeLearner.load(tmp_path / "missing.ckpt")
    garbage = tmp_path / "garbage.ckpt"
    garbage.write_bytes(b"not a pickle")
    with pytest.raises(CheckpointError, match="not a learner checkpoint"):
        EpisodeLearner.load(garbage)
    other = tmp_path / "other.ckpt"
    other.write_bytes(pickle.dumps({"format": "something else"}))
    with pytest.raises(CheckpointError, match=r"not a birdie\.EpisodeLearner/1"):
        EpisodeLearner.load(other)


def test_policies_from_a_log_are_those_of_the_episodes_fed_directly(tmp_path: Path) -> None:
    """An MCAP written by the recorder's sink — episodes on birdie/episode among other
    keys, one of them twice, and a policy on birdie/policy — learned from again gives the
    same policies, byte for byte, as feeding its episodes directly."""
    episodes = _lockstep_episodes(12, batch=4)
    sink = McapSink(RecordConfig(output=tmp_path / "run.mcap"))
    episode_encoding = codec.encoding_for(Episode)
    for i, episode in enumerate(episodes):
        sink.write(keys.EPISODE, episode_encoding, episode.SerializeToString(), 10 * i, None)
        sink.write(
            keys.POLICY,
            codec.encoding_for(Policy),
            _start().to_proto().SerializeToString(),
            10 * i + 1,
            None,
        )
    sink.write(keys.EPISODE, episode_encoding, episodes[2].SerializeToString(), 1000, None)
    sink.close()
    from_log = policies_from_log(
        tmp_path / "run.mcap", _start(), "ppo", 0.5, 4, 11, options={"epochs": 3}
    )
    direct = _feed(_learner(4, "ppo", epochs=3), episodes)
    assert len(direct) == 3
    assert [p.SerializeToString() for p in from_log] == direct
    path = _start().save(tmp_path / "start.json")
    again = policies_from_log(tmp_path / "run.mcap", path, "ppo", 0.5, 4, 11, options={"epochs": 3})
    assert [p.SerializeToString() for p in again] == direct


def test_policies_do_not_depend_on_the_blas_thread_count(tmp_path: Path) -> None:
    """With the shipped 501-feature policy, where a multi-threaded BLAS sums differently
    from a single-threaded one, the policies learned from a log in this process with two
    BLAS threads and in a child process limited to one are byte for byte the same."""
    shipped = Path(__file__).resolve().parents[2] / "control" / "demos" / "default_policy.json"
    start = ContextualGaussianPolicy.load(shipped)
    rng = np.random.default_rng(4)
    version = start.info.version
    episodes = [_episode(i, rng, start, version + i // 2) for i in range(4)]
    sink = McapSink(RecordConfig(output=tmp_path / "run.mcap"))
    for i, episode in enumerate(episodes):
        sink.write(keys.EPISODE, codec.encoding_for(Episode), episode.SerializeToString(), i, None)
    sink.close()
    with threadpool_limits(limits=2, user_api="blas"):
        here = policies_from_log(tmp_path / "run.mcap", shipped, "npg", 1.0, 2, 0)
    script = (
        "import sys; from birdie.learning.episode_learner import policies_from_log; "
        f"p = policies_from_log({str(tmp_path / 'run.mcap')!r}, {str(shipped)!r}, 'npg', 1.0, 2, 0); "
        "sys.stdout.write(','.join(x.SerializeToString().hex() for x in p))"
    )
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    child = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120
    )
    assert child.returncode == 0, child.stderr
    assert len(here) == 2
    assert child.stdout.split(",") == [p.SerializeToString().hex() for p in here]
