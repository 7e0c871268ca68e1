"""The controller node as a real process against fake intercept, joint-state and truth
publishers: it commits to a stroke, streams setpoints at ≈ 500 Hz within the limits and
publishes one Episode per serve."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from birdie.bus import keys
from birdie.bus.joint_states import to_joint_states
from birdie.bus.pubsub import Publisher, Subscriber
from birdie.bus.schemas.birdie_pb2 import (
    DriverStatus,
    Episode,
    Intercept,
    JointCommand,
    Outcome,
    ServeOutcome,
    ServeStart,
    Vec3,
)
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.control.default_policy import default_stroke
from birdie.control.stroke import StrokeConfig
from birdie.drivers.wam.limits import JointLimits
from tests.conftest import free_tcp_port, kill_group, wait_alive


def _intercept(now_ns: int, hit_in_s: float) -> Intercept:
    message = Intercept(
        stamp_ns=now_ns,
        track_id=1,
        valid=True,
        x_hit=0.7,
        time_to_plane_s=hit_in_s,
        hit_stamp_ns=now_ns + round(hit_in_s * 1e9),
        position=Vec3(x=0.7, y=0.05, z=1.1),
        velocity=Vec3(x=-1.3, y=0.0, z=-6.0),
        covariance=(np.eye(6) * 1e-4).ravel().tolist(),
        source_stamp_ns=now_ns - 5_000_000,
    )
    return message


@pytest.mark.integration
def test_controller_commits_streams_at_500_hz_within_limits_and_reports_the_episode() -> None:
    """With the rest posture as the arm's state and one valid intercept 0.9 s ahead: the
    node commits (a command carries the intercept's source stamp), its commands come at
    500 Hz ± 10 % and never exceed the driver's velocity or acceleration limits, and after
    the serve's outcome it publishes one Episode with the context, θ and the outcome."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    promp = default_stroke()
    config = StrokeConfig()
    rest = promp.trajectory(np.array([config.hit_phase * config.duration_s])).q[0]
    params = {"clock": "wall", "status_hz": 20.0}
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        commands = Subscriber(session, keys.WAM_COMMAND, JointCommand, queue_size=20000)
        episodes = Subscriber(session, keys.EPISODE, Episode, queue_size=10)
        status = Subscriber(session, keys.CONTROLLER_STATUS, DriverStatus, queue_size=100)
        state_pub = Publisher(session, keys.WAM_STATE, type(to_joint_states(0, rest, rest * 0)))
        intercept_pub = Publisher(session, keys.ESTIMATOR_INTERCEPT, Intercept)
        serve_pub = Publisher(session, keys.SIMRIG_TRUTH_SERVE, ServeStart)
        outcome_pub = Publisher(session, keys.SIMRIG_TRUTH_OUTCOME, ServeOutcome)
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "birdie.launch.cli",
                "controller",
                "--params-json",
                json.dumps(params),
            ],
            env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        try:
            wait_alive(session, "controller")
            for _ in range(50):
                state_pub.put(to_joint_states(time.time_ns(), rest, np.zeros(7)))
                time.sleep(0.01)
            serve_pub.put(ServeStart(stamp_ns=time.time_ns(), serve_id=0))
            commands.drain()
            window_start = time.monotonic()
            time.sleep(1.0)
            idle = commands.drain()
            rate = len(idle) / (time.monotonic() - window_start)
            now = time.time_ns()
            intercept_pub.put(_intercept(now, 0.9))
            streamed = []
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline:
                state_pub.put(to_joint_states(time.time_ns(), rest, np.zeros(7)))
                streamed.extend(r.message for r in commands.drain())
                time.sleep(0.01)
            outcome_pub.put(
                ServeOutcome(stamp_ns=time.time_ns(), serve_id=0, outcome=Outcome.OUTCOME_MISSED)
            )
            episode = episodes.recv(timeout=5.0)
            last_status = None
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline:
                received = status.recv(timeout=0.1)
                if received is not None:
                    last_status = received.message
                    if any(c.name == "episodes" and c.value == 1 for c in last_status.counters):
                        break
        finally:
            kill_group(proc)
    assert proc.returncode == 0, proc.stderr.read()
    assert 450 <= rate <= 550, rate
    assert any(c.source_stamp_ns == now - 5_000_000 for c in streamed), "never committed"
    limits = JointLimits().arrays()
    velocity = np.array([c.velocity for c in streamed])
    acceleration = np.array([c.acceleration for c in streamed])
    assert np.all(np.abs(velocity) <= limits.velocity)
    assert np.all(np.abs(acceleration) <= limits.acceleration)
    assert np.max(np.abs(velocity)) > 0.5, "the stroke never moved"
    seqs = [c.seq for c in streamed]
    assert seqs == sorted(seqs)
    assert episode is not None
    message = episode.message
    assert len(message.context) == 6 and len(message.theta) == 14
    assert message.context[2] == pytest.approx(1.1)
    assert message.outcome == Outcome.OUTCOME_MISSED and message.evaluation
    assert last_status is not None
    counters = {c.name: c.value for c in last_status.counters}
    assert counters["commits"] == 1 and counters["episodes"] == 1


@pytest.mark.integration
def test_controller_in_lockstep_commands_each_tick_before_acknowledging_it() -> None:
    """In lockstep the node waits for the upstream's acknowledgement of a tick, then
    publishes that tick's command (stamped with the tick's time) and only then acknowledges
    the tick; a tick the upstream has not acknowledged is not acknowledged."""
    from birdie.bus.schemas.birdie_pb2 import Clock, LockstepAck

    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    rest = np.array(default_stroke().trajectory(np.array([0.7])).q[0])
    params = {"lockstep": True, "participant": "controller", "upstream": "estimator"}
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        # Both handlers run on Zenoh's network thread (direct), so the list holds the
        # commands and the acknowledgements in their order of arrival.
        arrived: list[tuple[str, int]] = []
        listeners = [
            Subscriber(
                session,
                keys.WAM_COMMAND,
                JointCommand,
                lambda c: arrived.append(("command", c.message.stamp_ns // 2_000_000)),
                direct=True,
            ),
            Subscriber(
                session,
                keys.lockstep_ack("controller"),
                LockstepAck,
                lambda a: arrived.append(("ack", a.message.tick)),
                direct=True,
            ),
        ]
        clock_pub = Publisher(session, keys.SIMRIG_CLOCK, Clock)
        upstream = Publisher(session, keys.lockstep_ack("estimator"), LockstepAck)
        state_pub = Publisher(session, keys.WAM_STATE, type(to_joint_states(0, rest, rest * 0)))
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "birdie.launch.cli",
                "controller",
                "--params-json",
                json.dumps(params),
            ],
            env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        held_back = None
        try:
            wait_alive(session, "controller")
            state_pub.put(to_joint_states(0, rest, np.zeros(7)))
            time.sleep(0.3)
            for tick in range(1, 21):
                stamp = tick * 2_000_000
                state_pub.put(to_joint_states(stamp, rest, np.zeros(7)))
                clock_pub.put(Clock(tick=tick, stamp_ns=stamp, period_ns=2_000_000, lockstep=True))
                if tick == 20:
                    time.sleep(0.3)
                    held_back = ("ack", 20) not in arrived
                upstream.put(LockstepAck(participant="estimator", tick=tick))
                deadline = time.monotonic() + 5.0
                while ("ack", tick) not in arrived and time.monotonic() < deadline:
                    time.sleep(0.001)
                assert ("ack", tick) in arrived, f"tick {tick} never acknowledged"
        finally:
            kill_group(proc)
            for listener in listeners:
                listener.close()
    assert proc.returncode == 0, proc.stderr.read()
    assert held_back, "tick 20 acknowledged before its upstream acknowledged it"
    events = list(arrived)
    for tick in range(2, 21):
        ack_at = events.index(("ack", tick))
        assert ("command", tick) in events[:ack_at], (tick, events)
