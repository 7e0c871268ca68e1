"""The controller node in lockstep learning mode as a real process: after a batch of
learning episodes it holds its tick acknowledgement until the learner's next policy
version arrives, refuses a bad policy meanwhile, and swaps the good one in."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import zenoh

from birdie.bus import keys
from birdie.bus.joint_states import to_joint_states
from birdie.bus.pubsub import Publisher, Subscriber
from birdie.bus.schemas.birdie_pb2 import (
    Clock,
    DriverStatus,
    Episode,
    Intercept,
    LockstepAck,
    Outcome,
    Policy,
    ServeOutcome,
    ServeStart,
    Vec3,
)
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.control.default_policy import default_stroke
from birdie.control.policy import DEFAULT_POLICY_PATH
from birdie.learning.policy import ContextualGaussianPolicy
from tests.conftest import free_tcp_port, kill_group

pytestmark = pytest.mark.integration
PERIOD_NS = 2_000_000


def _wait_alive(session: zenoh.Session, name: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        replies = session.liveliness().get(keys.node_liveliness(name), timeout=0.5)
        if any(r.ok is not None for r in replies):
            return
        time.sleep(0.1)
    raise AssertionError(f"node {name} never became alive")


def _wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.005)
    return predicate()


def _intercept(now_ns: int) -> Intercept:
    return Intercept(
        stamp_ns=now_ns,
        track_id=1,
        valid=True,
        x_hit=0.7,
        time_to_plane_s=0.9,
        hit_stamp_ns=now_ns + 900_000_000,
        position=Vec3(x=0.7, y=0.05, z=1.1),
        velocity=Vec3(x=-1.3, y=0.0, z=-6.0),
        covariance=(np.eye(6) * 1e-4).ravel().tolist(),
        source_stamp_ns=now_ns,
    )


def _default_policy_message(version: int) -> Policy:
    policy = ContextualGaussianPolicy.load(DEFAULT_POLICY_PATH)
    return policy.with_info(dataclasses.replace(policy.info, version=version)).to_proto()


def test_lockstep_learning_holds_the_tick_until_the_next_policy_version() -> None:
    """learn_batch = 1: the serve's episode (θ, version 1, not an evaluation) closes the
    gate, and the tick it was published in is not acknowledged while the status says it
    waits for v2; a v2 whose θ size is wrong is refused (reason in the status) and changes
    nothing; a good v2 is swapped in and the tick is acknowledged."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    rest = np.array(default_stroke().trajectory(np.array([0.7])).q[0])
    params = json.dumps(
        {
            "lockstep": True,
            "participant": "controller",
            "upstream": "estimator",
            "mode": "learning",
            "learn_batch": 1,
            "eval_every": 0,
            "policy_wait_s": 60.0,
            "status_hz": 50.0,
        }
    )
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        acks: list[int] = []
        ack_sub = Subscriber(
            session,
            keys.lockstep_ack("controller"),
            LockstepAck,
            lambda a: acks.append(a.message.tick),
            direct=True,
        )
        episodes = Subscriber(session, keys.EPISODE, Episode, queue_size=10)
        statuses: list[DriverStatus] = []
        status_sub = Subscriber(
            session, keys.CONTROLLER_STATUS, DriverStatus, lambda s: statuses.append(s.message)
        )
        clock_pub = Publisher(session, keys.SIMRIG_CLOCK, Clock)
        upstream = Publisher(session, keys.lockstep_ack("estimator"), LockstepAck)
        state_pub = Publisher(session, keys.WAM_STATE, type(to_joint_states(0, rest, rest * 0)))
        intercept_pub = Publisher(session, keys.ESTIMATOR_INTERCEPT, Intercept)
        serve_pub = Publisher(session, keys.SIMRIG_TRUTH_SERVE, ServeStart)
        outcome_pub = Publisher(session, keys.SIMRIG_TRUTH_OUTCOME, ServeOutcome)
        policy_pub = Publisher(session, keys.POLICY, Policy)
        proc = subprocess.Popen(
            [sys.executable, "-m", "birdie.launch.cli", "controller", "--params-json", params],
            env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )

        def tick(n: int) -> None:
            stamp = n * PERIOD_NS
            state_pub.put(to_joint_states(stamp, rest, np.zeros(7)))
            clock_pub.put(Clock(tick=n, stamp_ns=stamp, period_ns=PERIOD_NS, lockstep=True))
            published = {keys.ESTIMATOR_INTERCEPT: intercept_pub.next_seq}
            upstream.put(LockstepAck(participant="estimator", tick=n, published=published))

        def status_with(predicate) -> DriverStatus | None:
            found = [s for s in list(statuses) if predicate(s)]
            return found[-1] if found else None

        try:
            _wait_alive(session, "controller")
            state_pub.put(to_joint_states(0, rest, np.zeros(7)))
            time.sleep(0.3)
            for n in range(1, 31):
                if n == 5:
                    serve_pub.put(ServeStart(stamp_ns=n * PERIOD_NS, serve_id=0))
                    time.sleep(0.1)
                if n == 10:
                    intercept_pub.put(_intercept(n * PERIOD_NS))
                tick(n)
                assert _wait(lambda n=n: n in acks, 5.0), f"tick {n} never acknowledged"
            outcome_pub.put(
                ServeOutcome(stamp_ns=30 * PERIOD_NS, serve_id=0, outcome=Outcome.OUTCOME_MISSED)
            )
            time.sleep(0.2)
            tick(31)
            episode = episodes.recv(timeout=5.0)
            held = not _wait(lambda: 31 in acks, 1.5)
            waiting = _wait(
                lambda: status_with(lambda s: "waiting for policy v2" in s.message) is not None,
                3.0,
            )
            bad = _default_policy_message(2)
            bad.theta_dim = 7
            policy_pub.put(bad)
            still_held = not _wait(lambda: 31 in acks, 1.0)
            refused = _wait(
                lambda: (
                    status_with(lambda s: "wrong_dimensions" in s.last_rejection_reason) is not None
                ),
                3.0,
            )
            policy_pub.put(_default_policy_message(2))
            released = _wait(lambda: 31 in acks, 5.0)
            tick(32)
            swapped = _wait(
                lambda: status_with(lambda s: "policy v2 (learning)" in s.message) is not None,
                3.0,
            )
            final = statuses[-1]
        finally:
            kill_group(proc)
            for subscriber in (ack_sub, status_sub):
                subscriber.close()
    assert proc.returncode == 0, proc.stderr.read()
    assert episode is not None, "no episode published"
    message = episode.message
    assert len(message.theta) == 14 and not message.evaluation
    assert message.policy_version == 1 and message.episode_id & 0xFFFFFFFF == 0
    assert held and waiting, "the tick of the batch's last episode was acknowledged"
    assert still_held and refused, "a policy of the wrong size released the gate"
    assert released and swapped
    counters = {c.name: c.value for c in final.counters}
    assert counters["policy_version"] == 2 and counters["policy_activations"] == 1
    assert counters["policy_refused_wrong_dimensions"] == 1 and counters["policy_waits"] == 1
    assert counters["learning_episodes"] == 1 and counters["policy_wait_timeouts"] == 0
