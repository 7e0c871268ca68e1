"""``birdie record`` on a full disk: a file-size limit (``RLIMIT_FSIZE``, set in the child)
stands in for it. The recorder stops by itself with one line, and its file is readable by
the official mcap reader up to its last complete chunk."""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from mcap.reader import make_reader

from birdie.bus.pubsub import Publisher
from birdie.bus.session import RouterHost, SessionOptions, open_session
from tests.conftest import free_tcp_port, kill_group, wait_alive

pytestmark = pytest.mark.integration

LIMIT = 64 * 1024


def _limit_file_size() -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


def test_a_full_disk_stops_the_recorder_with_a_readable_file_and_one_line(
    tmp_path: Path,
) -> None:
    """JointStates published until the recorder's file reaches the limit: the recorder
    exits 1 by itself with one line naming the file and the counts; the official reader
    reads exactly the messages it says it kept, a gapless run of the published sequence,
    each a valid JointStates."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    out = tmp_path / "full.mcap"
    argv = ["record", "-o", str(out), "birdie/test/**", "--name", "rec_full"]
    argv += ["--compression", "none", "--chunk-size", "0.004"]
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        rec = subprocess.Popen(
            [sys.executable, "-m", "birdie.launch.cli", *argv],
            env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            preexec_fn=_limit_file_size,
        )
        try:
            wait_alive(session, "rec_full", timeout=20)
            pub = Publisher(session, "birdie/test/joints", JointStates)
            message = JointStates(joints=[])
            deadline = time.monotonic() + 20
            while rec.poll() is None and time.monotonic() < deadline:
                pub.put(message)
                time.sleep(0.0005)
            _, stderr = rec.communicate(timeout=10)
        finally:
            kill_group(rec)
    assert rec.returncode == 1, stderr
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    found = re.fullmatch(
        rf"birdie record: error: recording stopped: cannot write {re.escape(str(out))}: "
        r"File too large; kept (\d+) messages \((\d+) bytes, ended after its last complete "
        r"chunk\), lost (\d+) received after that",
        lines[0],
    )
    assert found, lines[0]
    kept, size, lost = (int(g) for g in found.groups())
    assert out.stat().st_size == size <= LIMIT and kept > 100 and lost > 0
    with out.open("rb") as stream:
        messages = [m for _, _, m in make_reader(stream).iter_messages()]
    assert len(messages) == kept
    sequences = [m.sequence for m in messages]
    assert sequences == list(range(sequences[0], sequences[0] + kept))
    for m in messages:
        JointStates.FromString(m.data)
