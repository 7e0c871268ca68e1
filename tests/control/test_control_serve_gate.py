"""The serve gate: a policy changes only between serves, an episode carries the version its
stroke was committed with, and in lockstep learning the gate waits for each batch's policy."""

from __future__ import annotations

import numpy as np

from birdie.bus.schemas.birdie_pb2 import Episode
from birdie.control.policy import HitPolicy
from birdie.control.serve_gate import ServeGate
from tests.control.test_control_policy import _policy


def _episode(version: int, *, evaluation: bool = False, stroke: bool = True) -> Episode:
    return Episode(
        policy_version=version,
        evaluation=evaluation,
        context=[0.7, 0.0, 1.2, -1.3, 0.0, -6.0] if stroke else [],
        theta=[0.1] * 14 if stroke else [],
        reward=-0.5,
    )


def _learning(version: int = 3, eval_every: int = 0) -> HitPolicy:
    return HitPolicy(
        _policy(version=version),
        mode="learning",
        rng=np.random.default_rng(0),
        eval_every=eval_every,
    )


def test_a_policy_arriving_mid_serve_waits_for_the_serve_boundary() -> None:
    """A policy that arrives after the commit is not used by the serve's re-plans: the
    version stays until the serve's episode — stamped with the commit's version — is
    published, and is swapped in then; one arriving between serves is swapped in before
    the next commit; a serve without a stroke is stamped with the version in use."""
    policy = _learning()
    gate = ServeGate(policy)
    assert gate.before_offer()
    gate.committed()
    assert policy.update(_policy(version=4, seed=4).to_proto()).status == "pending"
    for _ in range(3):  # the cycles of the open serve
        assert gate.before_offer() and policy.version == 3
    assert gate.episode_version(True) == 3
    gate.serve_over(_episode(gate.episode_version(True)))
    assert policy.version == 4 and gate.counts["policy_activations"] == 1
    assert policy.update(_policy(version=5, seed=5).to_proto()).status == "pending"
    assert policy.version == 4
    assert gate.before_offer() and policy.version == 5
    gate.committed()
    assert gate.episode_version(True) == 5
    gate.serve_over(_episode(5))
    assert policy.update(_policy(version=6, seed=6).to_proto()).status == "pending"
    assert gate.episode_version(False) == 5


def test_lockstep_learning_closes_after_a_batch_until_the_next_version() -> None:
    """With learn_batch = 2 and every 3rd serve an evaluation: evaluations and serves
    without a stroke are not counted; after 2 learning episodes of v3 the gate closes (no
    stroke may start, release fails) until v4 is pending, then it opens with v4 in use and
    counts afresh; giving up opens it with v4 still in use and says why."""
    policy = _learning(eval_every=3)
    gate = ServeGate(policy, learn_batch=2, wait=True)
    policy.new_serve()
    gate.serve_over(_episode(3))
    gate.serve_over(_episode(3, stroke=False))
    assert policy.evaluation
    gate.serve_over(_episode(3, evaluation=True))
    assert not gate.closed and gate.version_episodes == 1
    gate.serve_over(_episode(3))
    assert gate.closed and gate.awaiting == 4
    assert not gate.before_offer() and not gate.release()
    assert policy.update(_policy(version=4, seed=4).to_proto()).status == "pending"
    assert gate.release() and not gate.closed and policy.version == 4
    assert gate.version_episodes == 0 and gate.before_offer()
    gate.serve_over(_episode(4))
    gate.serve_over(_episode(4))
    assert gate.closed
    reason = gate.give_up()
    assert "no policy v5 after 2 learning episodes of v4; playing on with v4" in reason
    assert not gate.closed and gate.version_episodes == 0 and policy.version == 4
    assert gate.counts == {
        "evaluation_episodes": 1,
        "learning_episodes": 4,
        "policy_activations": 1,
    }


def test_a_policy_already_there_at_the_batch_end_keeps_the_gate_open() -> None:
    """When the next version is pending by the time the batch's last episode is published
    it is swapped in at once and the gate does not close; in real time (no waiting) the
    gate never closes however many episodes of a version are played."""
    policy = _learning()
    gate = ServeGate(policy, learn_batch=1, wait=True)
    gate.committed()
    policy.update(_policy(version=4, seed=4).to_proto())
    gate.serve_over(_episode(gate.episode_version(True)))
    assert not gate.closed and policy.version == 4
    realtime = ServeGate(_learning(), learn_batch=1, wait=False)
    for _ in range(3):
        realtime.serve_over(_episode(3))
    assert not realtime.closed and realtime.version_episodes == 3
