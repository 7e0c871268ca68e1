"""The controller node in lockstep learning mode as a real process: after a batch of
learning episodes it holds its tick acknowledgement until the learner's next policy
version arrives, refuses a bad policy meanwhile, and swaps the good one in; without one it
reports a fault after ``policy_wait_s`` and plays on."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import pytest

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
from tests.conftest import free_tcp_port, kill_group, wait_alive

pytestmark = pytest.mark.integration
PERIOD_NS = 2_000_000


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


@dataclass
class Bench:
    """What a test drives the controller with and sees of it."""

    proc: subprocess.Popen
    tick: Callable[[int], None]
    policy_pub: Publisher
    episodes: Subscriber
    acks: list[int] = field(default_factory=list)
    statuses: list[DriverStatus] = field(default_factory=list)

    def status_with(self, predicate) -> DriverStatus | None:
        found = [s for s in list(self.statuses) if predicate(s)]
        return found[-1] if found else None

    def seen(self, predicate, timeout: float = 3.0) -> bool:
        return _wait(lambda: self.status_with(predicate) is not None, timeout)


@contextmanager
def _controller_after_one_serve(policy_wait_s: float) -> Iterator[Bench]:
    """A lockstep learning controller (learn_batch 1, no evaluations) driven tick by tick
    through one serve: a commit at tick 10, the outcome before tick 31, whose cycle then
    publishes the episode. Yields once tick 31 has been sent."""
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
            "policy_wait_s": policy_wait_s,
            "status_hz": 50.0,
        }
    )
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        clock_pub = Publisher(session, keys.SIMRIG_CLOCK, Clock)
        upstream = Publisher(session, keys.lockstep_ack("estimator"), LockstepAck)
        state_pub = Publisher(session, keys.WAM_STATE, type(to_joint_states(0, rest, rest * 0)))
        intercept_pub = Publisher(session, keys.ESTIMATOR_INTERCEPT, Intercept)
        serve_pub = Publisher(session, keys.SIMRIG_TRUTH_SERVE, ServeStart)
        outcome_pub = Publisher(session, keys.SIMRIG_TRUTH_OUTCOME, ServeOutcome)

        def tick(n: int) -> None:
            stamp = n * PERIOD_NS
            state_pub.put(to_joint_states(stamp, rest, np.zeros(7)))
            clock_pub.put(Clock(tick=n, stamp_ns=stamp, period_ns=PERIOD_NS, lockstep=True))
            published = {keys.ESTIMATOR_INTERCEPT: intercept_pub.next_seq}
            upstream.put(LockstepAck(participant="estimator", tick=n, published=published))

        bench = Bench(
            proc=subprocess.Popen(
                [sys.executable, "-m", "birdie.launch.cli", "controller", "--params-json", params],
                env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint},
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                start_new_session=True,
            ),
            tick=tick,
            policy_pub=Publisher(session, keys.POLICY, Policy),
            episodes=Subscriber(session, keys.EPISODE, Episode, queue_size=10),
        )
        listeners = [
            Subscriber(
                session,
                keys.lockstep_ack("controller"),
                LockstepAck,
                lambda a: bench.acks.append(a.message.tick),
                direct=True,
            ),
            Subscriber(
                session,
                keys.CONTROLLER_STATUS,
                DriverStatus,
                lambda s: bench.statuses.append(s.message),
            ),
        ]
        try:
            wait_alive(session, "controller")
            state_pub.put(to_joint_states(0, rest, np.zeros(7)))
            time.sleep(0.3)
            for n in range(1, 31):
                if n == 5:
                    serve_pub.put(ServeStart(stamp_ns=n * PERIOD_NS, serve_id=0))
                    time.sleep(0.1)
                if n == 10:
                    intercept_pub.put(_intercept(n * PERIOD_NS))
                tick(n)
                assert _wait(lambda n=n: n in bench.acks, 5.0), f"tick {n} never acknowledged"
            outcome_pub.put(
                ServeOutcome(stamp_ns=30 * PERIOD_NS, serve_id=0, outcome=Outcome.OUTCOME_MISSED)
            )
            time.sleep(0.2)
            tick(31)
            yield bench
        finally:
            kill_group(bench.proc)
            for listener in listeners:
                listener.close()
    assert bench.proc.returncode == 0, bench.proc.stderr.read()


def _counters(status: DriverStatus) -> dict[str, int]:
    return {c.name: c.value for c in status.counters}


def test_lockstep_learning_holds_the_tick_until_the_next_policy_version() -> None:
    """learn_batch = 1: the serve's episode (θ, version 1, not an evaluation) closes the
    gate, and the tick it was published in is not acknowledged while the status says it
    waits for v2; a v2 whose θ size is wrong is refused (reason in the status) and changes
    nothing; a good v2 is swapped in and the tick is acknowledged."""
    with _controller_after_one_serve(policy_wait_s=60.0) as bench:
        episode = bench.episodes.recv(timeout=5.0)
        held = not _wait(lambda: 31 in bench.acks, 1.5)
        waiting = bench.seen(lambda s: "waiting for policy v2" in s.message)
        bad = _default_policy_message(2)
        bad.theta_dim = 7
        bench.policy_pub.put(bad)
        still_held = not _wait(lambda: 31 in bench.acks, 1.0)
        refused = bench.seen(lambda s: "wrong_dimensions" in s.last_rejection_reason)
        bench.policy_pub.put(_default_policy_message(2))
        released = _wait(lambda: 31 in bench.acks, 5.0)
        swapped = bench.seen(lambda s: "policy v2 (learning)" in s.message)
        final = bench.statuses[-1]
    assert episode is not None, "no episode published"
    message = episode.message
    assert len(message.theta) == 14 and not message.evaluation
    assert message.policy_version == 1 and message.episode_id & 0xFFFFFFFF == 0
    assert held and waiting, "the tick of the batch's last episode was acknowledged"
    assert still_held and refused, "a policy of the wrong size released the gate"
    assert released and swapped
    counters = _counters(final)
    assert counters["policy_version"] == 2 and counters["policy_activations"] == 1
    assert counters["policy_refused_wrong_dimensions"] == 1 and counters["policy_waits"] == 1
    assert counters["learning_episodes"] == 1 and counters["policy_wait_timeouts"] == 0


def test_a_policy_that_never_comes_is_a_fault_after_policy_wait_s() -> None:
    """With no learner, the tick of the batch's last episode is acknowledged only after
    policy_wait_s (1 s); the status then carries the fault naming the version waited for
    and the wait, and the controller plays on with version 1."""
    with _controller_after_one_serve(policy_wait_s=1.0) as bench:
        sent = time.monotonic()
        acknowledged = _wait(lambda: 31 in bench.acks, 10.0)
        waited = time.monotonic() - sent
        faulted = bench.seen(lambda s: any("no policy v2" in f for f in s.faults))
        final = bench.statuses[-1]
    assert acknowledged and waited >= 0.9, waited
    assert faulted
    assert "waited policy_wait_s = 1 s" in final.faults[0]
    counters = _counters(final)
    assert counters["policy_wait_timeouts"] == 1 and counters["policy_version"] == 1
    assert "policy v1 (learning)" in final.message and "waiting" not in final.message
