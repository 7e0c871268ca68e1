"""Record → replay → record through real processes; truncated, unwritable and foreign files."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

from birdie.bus import keys
from birdie.bus.errors import RecordError, ReplayError
from birdie.bus.info import summarize
from birdie.bus.joint_states import to_joint_states
from birdie.bus.mcap_read import iter_messages
from birdie.bus.pubsub import Publisher
from birdie.bus.record import RecordConfig
from birdie.bus.replay import ReplayConfig
from birdie.bus.schemas.birdie_pb2 import Clock
from birdie.bus.session import RouterHost, SessionOptions, open_session
from tests.conftest import free_tcp_port, kill_group

pytestmark = pytest.mark.integration


def _birdie(*argv: str, endpoint: str) -> subprocess.Popen:
    env = {**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint}
    return subprocess.Popen(
        [sys.executable, "-m", "birdie.launch.cli", *argv],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _wait_alive(session: zenoh.Session, name: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if any(
            r.ok is not None
            for r in session.liveliness().get(keys.node_liveliness(name), timeout=0.5)
        ):
            return
        time.sleep(0.1)
    raise AssertionError(f"node {name} never became alive")


def _messages(path: Path, prefix: str = "birdie/test") -> list[tuple[str, bytes, int, int]]:
    return [
        (c.topic, m.data, m.publish_time, m.sequence)
        for _, c, m in iter_messages(path)
        if c.topic.startswith(prefix)
    ]


def _stop(proc: subprocess.Popen) -> str:
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    return err


def test_record_replay_record_round_trip(tmp_path: Path) -> None:
    """Replaying a recording and recording it again gives the same keys, bytes, stamps and order."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    first, second = tmp_path / "first.mcap", tmp_path / "second.mcap"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        rec = _birdie(
            "record", "-o", str(first), "birdie/test/**", "--name", "rec1", endpoint=endpoint
        )
        try:
            _wait_alive(session, "rec1")
            joints = Publisher(session, "birdie/test/joints", JointStates)
            clock = Publisher(session, "birdie/test/clock", Clock)
            time.sleep(0.3)
            for i in range(300):
                joints.put(to_joint_states(i, [0.01 * i] * 7, [0.0] * 7), stamp_ns=10_000 + i)
                if i % 10 == 0:
                    clock.put(Clock(tick=i), stamp_ns=10_000 + i)
                time.sleep(0.001)
            session.put(
                "birdie/test/opaque", b"not protobuf", encoding=zenoh.Encoding("text/plain")
            )
            time.sleep(0.5)
            err = _stop(rec)
            assert "received 331, written 331" in err
            assert "schema-less" in err
        finally:
            kill_group(rec)

        rec2 = _birdie(
            "record", "-o", str(second), "birdie/test/**", "--name", "rec2", endpoint=endpoint
        )
        try:
            _wait_alive(session, "rec2")
            play = _birdie("replay", str(first), "--rate", "0", "--name", "play", endpoint=endpoint)
            assert play.wait(timeout=20) == 0, play.stderr.read()
            time.sleep(0.5)
            _stop(rec2)
        finally:
            kill_group(rec2)
    original, again = _messages(first), _messages(second)
    assert len(original) == 331
    assert again == original
    summary = summarize(str(first))
    types = {c.key: c.type for c in summary.channels}
    assert types["birdie/test/joints"] == "foxglove.JointStates"
    assert types["birdie/test/opaque"].startswith("(schema-less) text/plain")
    assert "birdie.provenance" in summary.metadata and "birdie.record_summary" in summary.metadata


def test_sigkilled_recorder_leaves_a_readable_file(tmp_path: Path) -> None:
    """After SIGKILL the file reads up to its last flushed chunk and says it was truncated."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    out = tmp_path / "killed.mcap"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        rec = _birdie(
            "record", "-o", str(out), "birdie/test/**", "--name", "rec3", endpoint=endpoint
        )
        try:
            _wait_alive(session, "rec3")
            pub = Publisher(session, "birdie/test/joints", JointStates)
            time.sleep(0.3)
            for i in range(200):
                pub.put(to_joint_states(i, [0.0] * 7, [0.0] * 7))
            time.sleep(2.5)
            os.killpg(rec.pid, signal.SIGKILL)
            rec.wait(timeout=5)
        finally:
            kill_group(rec)
    summary = summarize(str(out))
    assert summary.truncated
    assert summary.messages == 200


def test_unwritable_output_is_refused_at_start(tmp_path: Path) -> None:
    """Recording into a path that cannot be created is a clear error before anything runs."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    from birdie.bus.record import McapSink

    with pytest.raises(RecordError, match="cannot write"):
        McapSink(RecordConfig(output=blocker / "sub" / "out.mcap"))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "birdie.launch.cli",
            "record",
            "-o",
            str(blocker / "x.mcap"),
            "--connect",
            f"tcp/127.0.0.1:{free_tcp_port()}",
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 1 and "cannot write" in proc.stderr


def test_replay_refuses_non_mcap_and_plays_truncated(tmp_path: Path) -> None:
    """A non-MCAP file is refused by name; a truncated file yields its complete messages."""
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello world, not an mcap")
    with pytest.raises(ReplayError, match="not an MCAP file"):
        ReplayConfig(path=str(junk))
    with pytest.raises(ReplayError, match="cannot read"):
        ReplayConfig(path=str(tmp_path / "missing.mcap"))
    with pytest.raises(ReplayError, match="--rate"):
        ReplayConfig(path=str(junk), rate=-1)

    from birdie.bus.record import McapSink

    full = tmp_path / "full.mcap"
    sink = McapSink(RecordConfig(output=full, chunk_size=2000))
    payload = to_joint_states(0, [0.0] * 7, [0.0] * 7).SerializeToString()
    for i in range(100):
        sink.write(
            "birdie/test/joints",
            "application/protobuf;foxglove.JointStates",
            payload,
            1000 + i,
            None,
        )
    sink.close()
    cut = tmp_path / "cut.mcap"
    data = full.read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    summary = summarize(str(cut))
    assert summary.truncated
    assert 0 < summary.messages < 100
