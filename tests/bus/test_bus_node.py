"""Node runtime in real processes: liveliness, heartbeat, bounded exit on signals."""

from __future__ import annotations

import itertools
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from birdie.bus import keys
from birdie.bus.pubsub import Subscriber
from birdie.bus.schemas.birdie_pb2 import Heartbeat
from birdie.bus.session import RouterHost, SessionOptions, open_session
from tests.conftest import free_tcp_port, kill_group

FIXTURE = Path(__file__).with_name("node_fixture.py")


def _start(name: str, endpoint: str, mode: str = "normal") -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, str(FIXTURE), name, endpoint, mode],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )


def _alive(session, name: str) -> bool:
    replies = session.liveliness().get(keys.node_liveliness(name), timeout=1.0)
    return any(r.ok is not None for r in replies)


@pytest.mark.integration
def test_token_heartbeat_and_clean_sigint() -> None:
    """A node declares its token and heartbeats, and runs with the objects of its start-up
    frozen out of the collector; SIGINT ends it with code 0 and the token goes."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        beats = Subscriber(session, keys.node_heartbeat("fixture"), Heartbeat, queue_size=100)
        proc = _start("fixture", endpoint)
        try:
            deadline = time.monotonic() + 10
            while not _alive(session, "fixture") and time.monotonic() < deadline:
                time.sleep(0.1)
            assert _alive(session, "fixture")
            beat = beats.recv(timeout=3.0)
            assert (
                beat is not None and beat.message.node == "fixture" and beat.message.state == "run"
            )
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=5) == 0
            time.sleep(0.5)
            assert not _alive(session, "fixture")
            frozen = [line for line in proc.stdout.read().splitlines() if line.startswith("frozen")]
            assert len(frozen) == 1 and int(frozen[0].split()[1]) > 10_000, frozen
        finally:
            kill_group(proc)


@pytest.mark.integration
def test_hanging_shutdown_is_forced_within_bound() -> None:
    """A node whose shutdown hangs still exits (code 124) within its shutdown timeout."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint):
        proc = _start("hanger", endpoint, "hang")
        try:
            assert proc.stdout.readline().strip() == "configured"
            time.sleep(0.5)
            start = time.monotonic()
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(timeout=5) == 124
            assert time.monotonic() - start < 2.5
        finally:
            kill_group(proc)


@pytest.mark.integration
def test_gil_bound_node_keeps_token_but_heartbeat_stops() -> None:
    """Holding the GIL stops the heartbeat, while the liveliness token (Zenoh's threads) stays."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        stamps: list[int] = []
        Subscriber(
            session,
            keys.node_heartbeat("spinner"),
            Heartbeat,
            lambda r: stamps.append(time.monotonic_ns()),
        )
        proc = _start("spinner", endpoint, "gil")
        try:
            assert proc.stdout.readline().strip() == "configured"
            deadline = time.monotonic() + 15
            while len(stamps) < 2 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert len(stamps) >= 2, "no heartbeat before the GIL hold"
            proc.stdin.write("go\n")
            proc.stdin.flush()
            time.sleep(1.5)
            assert _alive(session, "spinner")
            time.sleep(2.5)
            gaps = [(b - a) / 1e9 for a, b in itertools.pairwise(stamps)]
            assert max(gaps) > 1.5
        finally:
            kill_group(proc)


def test_thread_switch_interval_is_validated_and_taken_from_the_environment(monkeypatch) -> None:
    """Nodes run with Python's 5 ms thread switch interval unless $BIRDIE_GIL_SWITCH_S
    says otherwise; a non-number or a non-positive value is refused with the name of the knob."""
    import argparse

    from birdie.bus.errors import BusConfigError
    from birdie.bus.node import (
        DEFAULT_GIL_SWITCH_S,
        NodeOptions,
        add_node_arguments,
        node_options_from_args,
    )

    parser = argparse.ArgumentParser()
    add_node_arguments(parser, "n")
    args = parser.parse_args([])
    monkeypatch.delenv("BIRDIE_GIL_SWITCH_S", raising=False)
    assert node_options_from_args(args).gil_switch_s == DEFAULT_GIL_SWITCH_S == 0.005
    monkeypatch.setenv("BIRDIE_GIL_SWITCH_S", "0.0005")
    assert node_options_from_args(args).gil_switch_s == 0.0005
    monkeypatch.setenv("BIRDIE_GIL_SWITCH_S", "fast")
    with pytest.raises(BusConfigError, match="BIRDIE_GIL_SWITCH_S"):
        node_options_from_args(args)
    with pytest.raises(BusConfigError, match="gil_switch_s"):
        NodeOptions(name="n", gil_switch_s=0.0)
