"""The learner node as a real process on loopback: episodes in, versioned policies out,
refusals in its status, and a SIGKILL mid-batch that loses no episode and uses none twice."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from birdie.bus import keys
from birdie.bus.pubsub import Publisher, Subscriber
from birdie.bus.schemas.birdie_pb2 import DriverStatus, Episode, Policy
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.learning.episode_learner import EpisodeLearner
from birdie.learning.features import RandomFourierFeatures
from birdie.learning.policy import ContextualGaussianPolicy, PolicyInfo
from tests.conftest import free_tcp_port, kill_group, run_birdie, wait_alive

pytestmark = pytest.mark.integration

START_VERSION = 3
BATCH = 6
SETTINGS = {"algorithm": "ppo", "gamma": 0.5, "batch": BATCH, "seed": 3, "options": {"epochs": 3}}


def _start_policy(path: Path) -> ContextualGaussianPolicy:
    rng = np.random.default_rng(0)
    contexts = rng.normal([0.7, 0.0, 1.2, -1.3, 0.0, -6.0], 0.1, size=(100, 6))
    policy = ContextualGaussianPolicy.initial(
        RandomFourierFeatures.from_contexts(contexts, 24, rng),
        rng.normal(size=14),
        0.1,
        info=PolicyInfo(name="start", version=START_VERSION),
    )
    policy.save(path)
    return policy


def _episodes(policy: ContextualGaussianPolicy, n: int) -> list[Episode]:
    """Episodes as a controller in lockstep plays them: batch b has version START + b."""
    rng = np.random.default_rng(1)
    episodes = []
    for i in range(n):
        context = rng.normal([0.7, 0.0, 1.2, -1.3, 0.0, -6.0], 0.1)
        theta = policy.sample(context[None, :], rng)[0]
        episodes.append(
            Episode(
                stamp_ns=1_000_000 * (i + 1),
                episode_id=(0xC0FFEE << 32) | i,
                serve_id=i,
                policy_version=START_VERSION + i // BATCH,
                context=context.tolist(),
                theta=theta.tolist(),
                reward=float(-np.abs(theta - 0.2).sum()),
            )
        )
    return episodes


def _uninterrupted(start: ContextualGaussianPolicy, episodes: list[Episode]) -> list[bytes]:
    """The serialized policies an EpisodeLearner with SETTINGS makes of the episodes."""
    learner = EpisodeLearner(start, **SETTINGS)
    return [
        r.policy.SerializeToString() for r in map(learner.offer, episodes) if r.policy is not None
    ]


def _learner(endpoint: str, params: dict) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "birdie.launch.cli", "learner", "--params-json", json.dumps(params)],
        env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _policy(policies: Subscriber[Policy], version: int, timeout: float = 20.0) -> Policy:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        received = policies.recv(timeout=0.2)
        if received is not None and received.message.version == version:
            return received.message
    raise AssertionError(f"no policy of version {version} within {timeout} s")


def _status_until(status: Subscriber[DriverStatus], done, timeout: float = 20.0) -> dict:
    deadline = time.monotonic() + timeout
    counters: dict = {}
    while time.monotonic() < deadline:
        received = status.recv(timeout=0.2)
        if received is not None:
            counters = {c.name: c.value for c in received.message.counters}
            counters["_message"] = received.message.message
            counters["_last_rejection"] = received.message.last_rejection_reason
            if done(counters):
                return counters
    raise AssertionError(f"the learner's status never got there; last: {counters}")


def test_learner_publishes_its_start_policy_and_one_version_per_batch(tmp_path: Path) -> None:
    """The node publishes the start policy's version at start-up; a batch of episodes of
    that version gives version + 1 with the iteration and the last episode id; an
    evaluation episode, a duplicate and a payload of another type are counted in its status
    and not learned from (the policy is that of the batch alone)."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    start = _start_policy(tmp_path / "start.json")
    episodes = _episodes(start, BATCH)
    params = {**SETTINGS, "start": str(tmp_path / "start.json"), "status_hz": 10.0}
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        policies = Subscriber(session, keys.POLICY, Policy, queue_size=10)
        status = Subscriber(session, keys.LEARNER_STATUS, DriverStatus, queue_size=100)
        episode_pub = Publisher(session, keys.EPISODE, Episode, cache=64)
        proc = _learner(endpoint, params)
        try:
            wait_alive(session, "learner")
            first = _policy(policies, START_VERSION)
            evaluation = Episode.FromString(episodes[0].SerializeToString())
            evaluation.episode_id, evaluation.evaluation = 999, True
            episode_pub.put(evaluation)
            session.put(keys.EPISODE, b"\x01\x02", encoding=zenoh.Encoding("text/plain"))
            for episode in episodes[:3]:
                episode_pub.put(episode)
            episode_pub.put(episodes[1])
            for episode in episodes[3:]:
                episode_pub.put(episode)
            learned = _policy(policies, START_VERSION + 1)
            counters = _status_until(status, lambda c: c.get("updates") == 1)
        finally:
            kill_group(proc)
    assert proc.returncode == 0, proc.stderr.read()
    assert first.SerializeToString() == start.to_proto().SerializeToString()
    assert learned.iteration == 1 and learned.last_episode_id == episodes[-1].episode_id
    assert learned.algorithm == "ppo" and learned.gamma == 0.5
    assert learned.SerializeToString() == _uninterrupted(start, episodes)[0]
    assert counters["accepted"] == BATCH and counters["evaluation"] == 1
    assert counters["refused_duplicate"] == 1 and counters["refused_wrong_type"] == 1
    assert counters["version"] == START_VERSION + 1 and counters["pending"] == 0
    assert "was offered before" in counters["_last_rejection"]


def test_a_learner_killed_mid_batch_resumes_with_no_episode_lost_or_used_twice(
    tmp_path: Path,
) -> None:
    """SIGKILL after 4 of a batch of 6 episodes; 2 more are published while it is down
    (into the publisher's cache); restarted with the same checkpoint it resumes, takes the
    2 from the cache, refuses the 4 it had as duplicates, and the policies it publishes for
    this and the next batch are byte for byte those of an uninterrupted EpisodeLearner."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    start = _start_policy(tmp_path / "start.json")
    episodes = _episodes(start, 2 * BATCH)
    params = {
        **SETTINGS,
        "start": str(tmp_path / "start.json"),
        "checkpoint": str(tmp_path / "out" / "learner.ckpt"),
        "status_hz": 10.0,
    }
    (tmp_path / "out").mkdir()
    expected = _uninterrupted(start, episodes)
    assert len(expected) == 2
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        policies = Subscriber(session, keys.POLICY, Policy, queue_size=20)
        status = Subscriber(session, keys.LEARNER_STATUS, DriverStatus, queue_size=200)
        episode_pub = Publisher(session, keys.EPISODE, Episode, cache=64)
        first = _learner(endpoint, params)
        second = None
        try:
            wait_alive(session, "learner")
            _policy(policies, START_VERSION)
            for episode in episodes[:4]:
                episode_pub.put(episode)
            _status_until(status, lambda c: c.get("accepted") == 4)
            os.killpg(first.pid, signal.SIGKILL)
            first.wait(timeout=10)
            for episode in episodes[4:BATCH]:
                episode_pub.put(episode)
            second = _learner(endpoint, params)
            after_restart = _policy(policies, START_VERSION + 1, timeout=30.0)
            for episode in episodes[BATCH:]:
                episode_pub.put(episode)
            next_batch = _policy(policies, START_VERSION + 2)
            counters = _status_until(status, lambda c: c.get("updates") == 2)
        finally:
            kill_group(first)
            if second is not None:
                kill_group(second)
    assert first.returncode == -signal.SIGKILL
    assert second.returncode == 0, second.stderr.read()
    assert after_restart.SerializeToString() == expected[0]
    assert next_batch.SerializeToString() == expected[1]
    assert counters["accepted"] == 2 * BATCH and counters["refused_duplicate"] == 4
    assert "resumed from the checkpoint" in counters["_message"]


def test_a_missing_start_policy_is_a_one_line_config_error(tmp_path: Path) -> None:
    """`start` naming no file, or no `start` at all, stops the node at once with exit code 1
    and one line saying what is wrong."""
    missing = run_birdie(
        "learner", "--params-json", json.dumps({"start": str(tmp_path / "none.json")}), timeout=60
    )
    assert missing.returncode == 1
    lines = missing.stderr.strip().splitlines()
    assert len(lines) == 1 and "`start`: cannot load a policy from" in lines[0], missing.stderr
    absent = run_birdie("learner", timeout=60)
    assert absent.returncode == 1 and "`start` is required" in absent.stderr
