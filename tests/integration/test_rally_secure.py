"""A whole rally in secure mode: `birdie rally --secure DIR` plays the fixed serves as the
plain rally does, while a stranger cannot connect and a certified non-controller's 10,000
commands reach nobody."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from birdie.bus import keys, pki
from birdie.bus.errors import BusConfigError
from birdie.bus.pubsub import Publisher
from birdie.bus.schemas.birdie_pb2 import JointCommand
from birdie.bus.security import Security
from birdie.bus.session import SessionOptions, open_session
from tests.conftest import free_tcp_port, kill_group
from tests.integration.golden import check_golden, serve_outcomes

FORGED_SOURCE_STAMP_NS = 4242
FORGED_PUTS = 10_000


def listening_inodes() -> set[str]:
    """Socket inodes of every listening TCP socket of the machine (/proc/net/tcp{,6})."""
    inodes = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as lines:
            for line in list(lines)[1:]:
                fields = line.split()
                if fields[3] == "0A":  # TCP_LISTEN
                    inodes.add(fields[9])
    return inodes


def listeners_of(pid: int) -> int:
    """How many listening TCP sockets process ``pid`` holds."""
    listening = listening_inodes()
    count = 0
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in fd_dir.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:[") and target[8:-1] in listening:
            count += 1
    return count


@pytest.mark.integration
@pytest.mark.slow
def test_a_secure_lockstep_rally_plays_the_plain_rallys_serves(tmp_path: Path) -> None:
    """`birdie rally --secure DIR --lockstep` over the two fixed serves of the plain rally
    fixture: the same golden outcomes, rally.json names the tls router endpoint. While it
    runs, no node holds a listening socket (only the router, in the rally process, does),
    plain TCP and certificate-less TLS are refused at the router, and the `viewer`
    identity's 10,000 well-formed JointCommands on birdie/wam/command reach neither the
    recorder nor the driver (its accepted and rejected counts are the controller's
    commands alone)."""
    keys_dir = tmp_path / "keys"
    pki.init_keys(keys_dir)
    port = free_tcp_port()
    endpoint = f"tls/127.0.0.1:{port}"
    out = tmp_path / "rally"
    argv = [
        sys.executable, "-m", "birdie.launch.cli", "rally", "--serves", "2", "--lockstep",
        "--serve-mode", "fixed", "--out", str(out), "--router", f"tcp/127.0.0.1:{port}",
        "--secure", str(keys_dir), "--timeout", "900",
    ]  # fmt: skip
    proc = subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")))
    reader.start()
    try:
        deadline = time.monotonic() + 240
        while not any("all nodes started" in line for line in lines):
            assert time.monotonic() < deadline and proc.poll() is None, "".join(lines)[-3000:]
            time.sleep(0.2)
        pids = {
            m.group(1): int(m.group(2))
            for line in list(lines)
            if (m := re.search(r"\] (\w+): started pid (\d+)", line))
        }
        assert set(pids) == {"record", "tracker", "estimator", "controller", "simrig", "wam"}
        assert {name: listeners_of(pid) for name, pid in pids.items()} == dict.fromkeys(pids, 0)
        assert listeners_of(proc.pid) == 1
        with pytest.raises(BusConfigError):
            open_session(SessionOptions(mode="client", connect=(f"tcp/127.0.0.1:{port}",)))
        with pytest.raises(BusConfigError):
            open_session(SessionOptions(mode="client", connect=(endpoint,)))
        viewer = Security(keys_dir=keys_dir, identity="viewer")
        with open_session(SessionOptions(connect=(endpoint,), security=viewer)) as session:
            forged = Publisher(session, keys.WAM_COMMAND, JointCommand)
            for _ in range(FORGED_PUTS):
                forged.put(
                    JointCommand(
                        stamp_ns=time.time_ns(),
                        position=[0.0] * 7,
                        velocity=[0.0] * 7,
                        source_stamp_ns=FORGED_SOURCE_STAMP_NS,
                    )
                )
            forged.close()
        proc.wait(timeout=900)
    finally:
        kill_group(proc)
        reader.join(timeout=10)
    log = "".join(lines)
    assert proc.returncode == 0, log[-3000:]
    result = json.loads((out / "rally.json").read_text())
    assert result["serves"] == 2 and result["returned"] == 2, result
    assert result["router_endpoint"] == endpoint and result["security"] == "mtls"
    check_golden("rally_fixed_2", serve_outcomes(out / "rally.mcap"))
    commands = forged_seen = 0
    with (out / "rally.mcap").open("rb") as stream:
        for _, _, record in make_reader(stream).iter_messages(topics=[keys.WAM_COMMAND]):
            message = JointCommand()
            message.ParseFromString(record.data)
            commands += 1
            forged_seen += message.source_stamp_ns == FORGED_SOURCE_STAMP_NS
    assert commands > 1000 and forged_seen == 0
    driver = re.search(r"(\d+) commands accepted, (\d+) rejected", log)
    assert driver is not None, log[-3000:]
    assert int(driver.group(1)) + int(driver.group(2)) == commands, driver.group(0)
