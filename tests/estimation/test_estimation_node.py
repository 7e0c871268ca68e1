"""The estimator node as a real process: observations in, estimates and intercepts out."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from shuttle_truth import random_serve

from birdie.bus import keys
from birdie.bus.pubsub import Publisher, Subscriber
from birdie.bus.schemas.birdie_pb2 import (
    BallEstimate,
    BallObservation,
    Clock,
    DriverStatus,
    Intercept,
    LockstepAck,
)
from birdie.bus.session import RouterHost, SessionOptions, open_session
from tests.conftest import free_tcp_port, kill_group, wait_alive


def _start(endpoint: str, params: dict) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "birdie.launch.cli",
            "estimator",
            "--params-json",
            json.dumps(params),
        ],
        env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _observation(t: float, position: np.ndarray) -> BallObservation:
    msg = BallObservation(
        stamp_ns=round(t * 1e9),
        covariance=(np.eye(3) * 0.002**2).ravel().tolist(),
        source_stamp_ns=time.time_ns(),
    )
    msg.position.x, msg.position.y, msg.position.z = position.tolist()
    return msg


def _drain_until(sub: Subscriber, predicate, timeout: float) -> list:
    """Messages received until one satisfies predicate (included) or timeout [s]."""
    out = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        received = sub.recv(timeout=0.05)
        if received is not None:
            out.append(received.message)
            if predicate(received.message):
                break
    return out


@pytest.mark.integration
def test_estimator_node_predicts_reports_bad_input_and_drops_a_lost_track() -> None:
    """Observations of a serve give a confirmed track whose intercept is within 10 mm of the
    truth; a malformed observation is counted and reported while tracking continues; once
    observations stop, a TRACK_NONE estimate follows; SIGINT exits 0."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    rng = np.random.default_rng(0)
    serve = random_serve(rng)
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        intercepts = Subscriber(session, keys.ESTIMATOR_INTERCEPT, Intercept, queue_size=2000)
        estimates = Subscriber(session, keys.ESTIMATOR_BALL, BallEstimate, queue_size=2000)
        status = Subscriber(session, keys.ESTIMATOR_STATUS, DriverStatus, queue_size=100)
        ball = Publisher(session, keys.TRACKER_BALL, BallObservation)
        proc = _start(endpoint, {"status_hz": 20.0})
        try:
            wait_alive(session, "estimator", timeout=20.0)
            stamps = np.arange(0.0, serve.crossing_time_s - 0.3, 0.005)
            for i, t in enumerate(stamps):
                ball.put(_observation(t, serve.position(t) + rng.normal(0.0, 0.002, 3)))
                if i == 20:
                    broken = _observation(t + 0.001, serve.position(t))
                    del broken.covariance[4:]
                    ball.put(broken)
                time.sleep(0.002)
            received = _drain_until(
                intercepts, lambda m: m.stamp_ns == round(stamps[-1] * 1e9), 10.0
            )
            assert received, "no intercept received"
            last = received[-1]
            assert last.valid and last.track_id == 1
            position = np.array([last.position.x, last.position.y, last.position.z])
            assert np.linalg.norm(position - serve.crossing_state[0:3]) < 0.01
            after = _drain_until(
                estimates, lambda m: m.state == 0 and m.stamp_ns > round(stamps[-1] * 1e9), 5.0
            )
            assert after and after[-1].state == 0, "the lost track was not reported dropped"
            report = _drain_until(
                status,
                lambda m: any(c.name == "dropped_lost" and c.value == 1 for c in m.counters),
                5.0,
            )
            assert report, "no status"
            counters = {c.name: c.value for c in report[-1].counters}
            assert counters["malformed_observations"] == 1
            assert counters["tracks_confirmed"] == 1 and counters["dropped_lost"] == 1, report[-1]
        finally:
            kill_group(proc)
        assert proc.returncode == 0, proc.stderr.read()


@pytest.mark.integration
def test_estimator_node_acknowledges_a_tick_after_its_observations() -> None:
    """In lockstep the node acknowledges tick T only after the upstream acknowledged T, and
    only once the intercepts of every observation sent before that are published."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    rng = np.random.default_rng(1)
    serve = random_serve(rng)
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        intercepts = Subscriber(session, keys.ESTIMATOR_INTERCEPT, Intercept, queue_size=2000)
        acks = Subscriber(session, keys.lockstep_ack("estimator"), LockstepAck, queue_size=100)
        ball = Publisher(session, keys.TRACKER_BALL, BallObservation, express=True)
        clock = Publisher(session, keys.SIMRIG_CLOCK, Clock, express=True)
        upstream = Publisher(session, keys.lockstep_ack("tracker"), LockstepAck, express=True)
        proc = _start(endpoint, {"lockstep": True, "upstream": "tracker"})
        try:
            wait_alive(session, "estimator", timeout=20.0)
            time.sleep(0.3)
            for tick in range(1, 31):
                t = tick * 0.005
                clock.put(
                    Clock(tick=tick, stamp_ns=round(t * 1e9), period_ns=5_000_000, lockstep=True)
                )
                ball.put(_observation(t, serve.position(t)))
                assert acks.recv(timeout=0.05) is None, f"tick {tick} acked before the upstream"
                upstream.put(LockstepAck(participant="tracker", tick=tick))
                ack = acks.recv(timeout=5.0)
                assert ack is not None and ack.message.tick == tick
                got = intercepts.drain()
                assert len(got) == 1, f"tick {tick}: {len(got)} intercepts before the ack"
                assert got[0].message.stamp_ns == round(t * 1e9)
            time.sleep(0.2)
            assert acks.poll() is None, "an ack without the upstream's"
        finally:
            kill_group(proc)
        assert proc.returncode == 0, proc.stderr.read()
