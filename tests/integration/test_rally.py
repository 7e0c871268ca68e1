"""The main job end to end: a short lockstep rally through real processes returns shuttles,
and gives the same command stream on a loaded machine as on a quiet one."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from birdie.bus import keys
from birdie.bus.info import summarize
from birdie.bus.pubsub import Subscriber
from birdie.bus.schemas.birdie_pb2 import DriverState, DriverStatus, Intercept, JointCommand
from birdie.bus.session import SessionOptions, open_session
from tests.conftest import free_tcp_port, kill_group
from tests.integration.golden import check_golden, serve_outcomes

#: Streams that must not depend on the load, with the wall-clock field each carries.
STREAMS = {
    "birdie/estimator/intercept": Intercept,
    "birdie/wam/command": JointCommand,
    "birdie/wam/sent": JointCommand,
}


def run_rally(out: Path, *, loaded: bool) -> str:
    """Run a two-serve fixed lockstep rally into ``out``; with ``loaded``, next to two
    busy-looping processes (more than the machine's two cores can give everyone)."""
    hogs = []
    if loaded:
        for _ in range(2):
            hogs.append(
                subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
            )
    try:
        return _rally(out)
    finally:
        for hog in hogs:
            kill_group(hog)


def stream_digests(path: Path) -> dict[str, tuple[int, str]]:
    """Per stream: message count and a digest of the messages without their wall-clock
    ``source_stamp_ns`` (arrival times differ between runs by nature)."""
    digests = {key: hashlib.sha256() for key in STREAMS}
    counts = dict.fromkeys(STREAMS, 0)
    with path.open("rb") as stream:
        for _, channel, record in make_reader(stream).iter_messages(topics=list(STREAMS)):
            message = STREAMS[channel.topic]()
            message.ParseFromString(record.data)
            message.ClearField("source_stamp_ns")
            digests[channel.topic].update(message.SerializeToString())
            counts[channel.topic] += 1
    return {key: (counts[key], digests[key].hexdigest()) for key in STREAMS}


@pytest.fixture(scope="module")
def rallies(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, Path]:
    base = tmp_path_factory.mktemp("rally")
    quiet, loaded = base / "quiet", base / "loaded"
    log = run_rally(quiet, loaded=False)
    run_rally(loaded, loaded=True)
    return quiet, log, loaded


@pytest.mark.integration
def test_short_lockstep_rally_returns_fixed_serves(rallies: tuple[Path, str, Path]) -> None:
    """`birdie rally --lockstep` over two fixed serves (rig, tracker, estimator, controller,
    WAM driver, recorder as separate processes) returns both shuttles over the net, writes
    rally.json with the issue's fields and a readable rally.mcap, and exits 0."""
    out, log, _ = rallies
    result = json.loads((out / "rally.json").read_text())
    assert result["serves"] == 2, log[-3000:]
    assert result["returned"] == 2, result
    assert result["return_rate"] == 1.0
    for field in ("in_target", "racket_speed_at_hit", "latency_ms"):
        assert field in result
    assert result["racket_speed_at_hit"]["mean"] > 1.0
    assert result["latency_ms"]["camera_to_command"]["n"] > 0
    summary = summarize(str(out / "rally.mcap"))
    keys = {c.key for c in summary.channels}
    assert {
        "birdie/wam/command",
        "birdie/estimator/intercept",
        "birdie/simrig/truth/outcome",
    } <= keys
    assert not summary.truncated
    audit = result["audit"]  # birdie audit on rally.mcap, against the driver's recorded limits
    assert audit["verdict"] == "pass" and audit["setpoints"] > 1000, audit


@pytest.mark.integration
def test_lockstep_rally_is_the_same_under_load(rallies: tuple[Path, str, Path]) -> None:
    """Lockstep matches every tick's data by stamp and sequence number, never by arrival
    order or wall time: with two busy loops competing for the cores, the intercepts, the
    controller's commands and what the driver sent are message for message the same."""
    quiet, _, loaded = rallies
    a, b = stream_digests(quiet / "rally.mcap"), stream_digests(loaded / "rally.mcap")
    assert all(n > 1000 for n, _ in a.values()), a
    assert a == b
    quiet_result = json.loads((quiet / "rally.json").read_text())
    loaded_result = json.loads((loaded / "rally.json").read_text())
    assert quiet_result["racket_speed_at_hit"] == loaded_result["racket_speed_at_hit"]


@pytest.mark.integration
def test_fixed_rally_matches_its_golden_outcomes(rallies: tuple[Path, str, Path]) -> None:
    """The quiet rally's serves give the outcomes, landing points, closest approaches,
    racket speeds, rewards and hit times of tests/golden/rally_fixed_2.json (floats within
    tests.integration.golden's tolerance). After an intended change of behaviour,
    re-baseline with ``BIRDIE_REBASELINE=1`` (see tests/integration/golden.py)."""
    quiet, _, _ = rallies
    check_golden("rally_fixed_2", serve_outcomes(quiet / "rally.mcap"))


def start_fixed_rally(out: Path, *, serves: int, router: str | None = None) -> subprocess.Popen:
    """Start ``birdie rally --lockstep --serve-mode fixed`` in its own process group (its
    router on ``router``, default a free loopback port)."""
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "birdie.launch.cli",
            "rally",
            "--serves",
            str(serves),
            "--lockstep",
            "--serve-mode",
            "fixed",
            "--out",
            str(out),
            "--router",
            router or f"tcp/127.0.0.1:{free_tcp_port()}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def _rally(out: Path) -> str:
    """``birdie rally --lockstep --serves 2 --serve-mode fixed``; returns its log."""
    proc = start_fixed_rally(out, serves=2)
    try:
        log, _ = proc.communicate(timeout=300)
    finally:
        kill_group(proc)
    assert proc.returncode == 0, log[-3000:]
    return log


@pytest.mark.integration
@pytest.mark.slow
def test_a_driver_killed_mid_stroke_is_restarted_and_the_rally_goes_on(tmp_path: Path) -> None:
    """SIGKILL the WAM driver of a lockstep rally in the middle of a stroke: the launcher
    restarts it, the rig re-sends the waiting tick so the new driver rejoins, the driver
    catches the coasting arm and homes, the controller gives up the stroke its arm no longer
    follows and restarts from the measured arm, whose stream the driver then takes — no
    fault, the rally plays every serve to the end and returns shuttles after the restart."""
    out = tmp_path / "rally"
    router = f"tcp/127.0.0.1:{free_tcp_port()}"
    proc = start_fixed_rally(out, serves=3, router=router)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")))
    reader.start()
    try:
        deadline = time.monotonic() + 120
        while not any("wam: ready after" in line for line in lines):
            assert time.monotonic() < deadline and proc.poll() is None, "".join(lines)[-3000:]
            time.sleep(0.1)
        deadline = time.monotonic() + 300  # the first stroke: ≈ 4.5 s of sim, however slow
        with open_session(SessionOptions(connect=(router,))) as session:
            status = Subscriber(session, keys.CONTROLLER_STATUS, DriverStatus, queue_size=16)
            while True:
                received = status.recv(timeout=max(0.0, deadline - time.monotonic()))
                assert received is not None and proc.poll() is None, "".join(lines)[-3000:]
                if received.message.state == DriverState.DRIVER_STREAMING:
                    break
            status.close()
        started = next(line for line in lines if "wam: started pid" in line)
        os.kill(int(started.split("pid ")[1].split(":")[0]), signal.SIGKILL)
        proc.wait(timeout=400)
    finally:
        kill_group(proc)
        reader.join(timeout=10)
    log = "".join(lines)
    assert proc.returncode == 0, log[-3000:]
    assert "wam: restart 1/3" in log and "wam: fault" not in log, log[-3000:]
    assert "did not acknowledge" not in log
    result = json.loads((out / "rally.json").read_text())
    assert result["serves"] == 3 and result["returned"] >= 1, result
    controller = last_status(out / "rally.mcap", keys.CONTROLLER_STATUS)
    driver = last_status(out / "rally.mcap", keys.WAM_STATUS)
    assert controller["aborted_strokes"] == 1, controller
    assert driver.get("faults", 0) == 0, driver


def last_status(path: Path, key: str) -> dict[str, int]:
    """The counters of the last DriverStatus recorded on ``key``."""
    last = None
    with path.open("rb") as stream:
        for _, _, record in make_reader(stream).iter_messages(topics=[key]):
            last = record.data
    assert last is not None, f"no status on {key}"
    status = DriverStatus()
    status.ParseFromString(last)
    return {c.name: c.value for c in status.counters}
