"""A stranger on a lockstep rally's router puts empty, random and truncated payloads, with
the keys' own encodings, on every key it sees: the rally still plays every serve, without
a fault, and (slow) with the same outcomes serve by serve as the same seed's clean run."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from birdie.bus.fuzz import FuzzConfig, Fuzzer
from birdie.bus.session import SessionOptions, open_session
from tests.conftest import free_tcp_port, kill_group
from tests.integration.test_rally import start_fixed_rally


def fuzzed_rally(out: Path, *, serves: int, rate_hz: float) -> tuple[str, Fuzzer]:
    """Run a fixed lockstep rally with a fuzzer joined to its router from the first key it
    sees to the end; return the rally's log and the fuzzer."""
    router = f"tcp/127.0.0.1:{free_tcp_port()}"
    proc = start_fixed_rally(out, serves=serves, router=router)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")))
    reader.start()
    stop = threading.Event()
    try:
        deadline = time.monotonic() + 120
        while not any("all nodes started" in line for line in lines):
            assert time.monotonic() < deadline and proc.poll() is None, "".join(lines)[-3000:]
            time.sleep(0.1)
        options = SessionOptions(mode="client", connect=(router,))
        with open_session(options) as session:
            fuzzer = Fuzzer(session, FuzzConfig(router=router, rate_hz=rate_hz, duration_s=600))
            worker = threading.Thread(target=fuzzer.run, args=(stop,))
            worker.start()
            try:
                proc.wait(timeout=600)
            finally:
                stop.set()
                worker.join(timeout=10)
                fuzzer.close()
    finally:
        stop.set()
        kill_group(proc)
        reader.join(timeout=10)
    return "".join(lines), fuzzer


def check_played(out: Path, log: str, fuzzer: Fuzzer, serves: int) -> dict:
    """Every serve played, no lockstep or driver fault, and the fuzzer did its job."""
    assert "did not acknowledge" not in log, log[-3000:]
    result = json.loads((out / "rally.json").read_text())
    assert result["serves"] == serves and result["launch_exit_code"] == 0, result
    assert result["driver_faults"] == [], result
    assert len(fuzzer.keys_seen) >= 20, fuzzer.keys_seen
    assert sum(fuzzer.puts.values()) > 1000, fuzzer.puts
    for kind in ("empty+none", "random+random", "truncated+copied"):
        assert fuzzer.puts[kind] > 0, fuzzer.puts
    return result


@pytest.mark.integration
def test_a_fuzzed_lockstep_rally_plays_its_serve(tmp_path: Path) -> None:
    """One fixed serve with a fuzzer at 20 puts a second per key: the serve is played,
    no participant misses an acknowledgement, the driver never faults."""
    log, fuzzer = fuzzed_rally(tmp_path / "fuzzed", serves=1, rate_hz=20.0)
    check_played(tmp_path / "fuzzed", log, fuzzer, 1)


@pytest.mark.integration
@pytest.mark.slow
def test_a_fuzzed_lockstep_rally_matches_the_clean_one_serve_by_serve(tmp_path: Path) -> None:
    """Two fixed serves with a fuzzer at 100 puts a second per key give the same outcome,
    serve by serve, and the same racket speeds to the last bit, as the clean run: no
    garbage was acted on."""
    clean = tmp_path / "clean"
    proc = start_fixed_rally(clean, serves=2)
    try:
        log, _ = proc.communicate(timeout=600)
    finally:
        kill_group(proc)
    assert proc.returncode == 0, log[-3000:]
    log, fuzzer = fuzzed_rally(tmp_path / "fuzzed", serves=2, rate_hz=100.0)
    fuzzed = check_played(tmp_path / "fuzzed", log, fuzzer, 2)
    reference = json.loads((clean / "rally.json").read_text())
    assert fuzzed["per_serve"] == reference["per_serve"]
    assert fuzzed["racket_speed_at_hit"] == reference["racket_speed_at_hit"]
