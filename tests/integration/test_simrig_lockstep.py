"""The rig node in lockstep as a real process, against a scripted participant in the test.

The participant plays the WAM driver's rig backend: on each Clock(k) it waits for the joint
state stamped for tick k, publishes a scripted command stamped with the tick's stamp, then
acknowledges k (the protocol of birdie.simrig.lockstep).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
import time
from collections import defaultdict

import pytest
import zenoh
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

from birdie.bus import keys
from birdie.bus.clock import LockstepParticipant, SimClock
from birdie.bus.pubsub import Publisher, Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import (
    DriverStatus,
    HitEvent,
    JointCommand,
    RacketTruth,
    ServeOutcome,
    ServeStart,
    ShuttleTruth,
)
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.simrig.config import HOME_POSITION
from tests.conftest import free_tcp_port, kill_group

TRUTH_TYPES = {
    keys.SIMRIG_TRUTH_SHUTTLE: ShuttleTruth,
    keys.SIMRIG_TRUTH_RACKET: RacketTruth,
    keys.SIMRIG_TRUTH_HIT: HitEvent,
    keys.SIMRIG_TRUTH_SERVE: ServeStart,
    keys.SIMRIG_TRUTH_OUTCOME: ServeOutcome,
    keys.SIMRIG_WAM_STATE: JointStates,
}


def scripted_command(tick: int, stamp_ns: int) -> JointCommand:
    """A slow sway of joint 1 about home (0.15 rad amplitude, 1 s period) with its velocity."""
    t = tick * 0.002
    position = list(HOME_POSITION)
    velocity = [0.0] * 7
    position[0] += 0.15 * math.sin(2 * math.pi * t)
    velocity[0] = 0.15 * 2 * math.pi * math.cos(2 * math.pi * t)
    return JointCommand(stamp_ns=stamp_ns, seq=tick, position=position, velocity=velocity)


class ScriptedWam:
    """Acknowledges every tick after sending its command (unless ``commands`` is False),
    until ``stop_after`` (None: never). ``joining``: start at the first tick seen, as a
    restarted driver does, instead of at tick 0."""

    def __init__(
        self,
        session: zenoh.Session,
        stop_after: int | None = None,
        commands: bool = True,
        joining: bool = False,
    ) -> None:
        self.stop_after = stop_after
        self.commands = commands
        self.joining = joining
        self.acked: list[int] = []
        self.states: set[int] = set()
        self._arrived = threading.Condition()
        self._state = Subscriber(session, keys.SIMRIG_WAM_STATE, JointStates, self._on_state)
        self.command = Publisher(
            session,
            keys.SIMRIG_WAM_COMMAND,
            JointCommand,
            express=True,
            priority=zenoh.Priority.REAL_TIME,
        )
        self.participant = LockstepParticipant(session, "wam")
        self.clock = SimClock(session)
        self.missing_state = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _on_state(self, received: Received[JointStates]) -> None:
        with self._arrived:
            self.states.add(received.message.timestamp.ToNanoseconds())
            self._arrived.notify_all()

    def _loop(self) -> None:
        last = -1
        while not self._stop.is_set():
            clock = self.clock.wait_for_tick(last, 0.1)
            if clock is None:
                continue
            if self.joining and last < 0:
                last = clock.tick - 1
            for tick in range(last + 1, clock.tick + 1):
                if self.stop_after is not None and tick > self.stop_after:
                    return
                stamp = clock.stamp_ns - (clock.tick - tick) * clock.period_ns
                with self._arrived:
                    if not self._arrived.wait_for(lambda s=stamp: s in self.states, 2.0):
                        self.missing_state += 1
                if self.commands:
                    self.command.put(scripted_command(tick, stamp))
                self.participant.ack(tick)
                self.acked.append(tick)
            last = clock.tick

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.clock.close()
        self.participant.close()
        self.command.close()
        self._state.close()


def collect_statuses(session: zenoh.Session) -> tuple[list[DriverStatus], Subscriber]:
    """The rig's DriverStatus messages as they arrive, and the subscriber to close."""
    statuses: list[DriverStatus] = []
    status = Subscriber(
        session, keys.SIMRIG_STATUS, DriverStatus, lambda r: statuses.append(r.message)
    )
    return statuses, status


def start_rig(endpoint: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "birdie.launch.cli", "simrig", *args],
        env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def lockstep_run(seed: int) -> tuple[dict[str, list[bytes]], int, str]:
    """One lockstep run of one random serve: every truth and state message, exit code, stderr."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    recorded: dict[str, list[bytes]] = defaultdict(list)
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        subscribers = [
            Subscriber(
                session,
                key,
                kind,
                lambda r, key=key: recorded[key].append(r.message.SerializeToString()),
            )
            for key, kind in TRUTH_TYPES.items()
        ]
        wam = ScriptedWam(session)
        proc = start_rig(
            endpoint,
            "--lockstep",
            "--participants",
            "wam",
            "--serves",
            "1",
            "--serve-mode",
            "random",
            "--seed",
            str(seed),
            "--no-cameras",
            "--params-json",
            '{"first_serve_s": 0.02, "scene_hz": 0}',
        )
        try:
            _, err = proc.communicate(timeout=60)
        finally:
            kill_group(proc)
            wam.close()
            for subscriber in subscribers:
                subscriber.close()
    assert wam.missing_state == 0, "a tick's joint state never arrived"
    return recorded, proc.returncode, err


@pytest.mark.integration
def test_lockstep_runs_with_the_same_seed_and_commands_give_identical_truth() -> None:
    """Two lockstep runs (same seed, same scripted command stream from a participant that
    acknowledges every tick) publish byte-identical shuttle, racket, hit, serve and outcome
    truth and joint states; the rig exits 0 after the last serve's outcome, and the
    commands moved the arm (joint 1 sways by more than 0.1 rad)."""
    first, code_1, err_1 = lockstep_run(seed=11)
    second, code_2, err_2 = lockstep_run(seed=11)
    assert code_1 == 0, err_1
    assert code_2 == 0, err_2
    assert len(first[keys.SIMRIG_TRUTH_OUTCOME]) == 1
    assert len(first[keys.SIMRIG_TRUTH_SHUTTLE]) > 200
    for key in TRUTH_TYPES:
        assert first[key] == second[key], f"{key} differs between the runs"
    states = [JointStates.FromString(b) for b in first[keys.SIMRIG_WAM_STATE]]
    sway = [s.joints[0].position - HOME_POSITION[0] for s in states]
    assert max(sway) > 0.1 and min(sway) < -0.1
    stamps = [s.timestamp.ToNanoseconds() for s in states]
    assert stamps == [2_000_000 * k for k in range(len(stamps))], "a tick was skipped"


@pytest.mark.integration
def test_a_missed_acknowledgement_is_a_reported_fault() -> None:
    """A participant that stops acknowledging after tick 40 stops the rig at tick 41 with
    exit status 3; the fault names the participant and the tick in a DriverStatus and on
    stderr, and no later tick is published."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        statuses, status = collect_statuses(session)
        wam = ScriptedWam(session, stop_after=40)
        proc = start_rig(
            endpoint,
            "--lockstep",
            "--participants",
            "wam",
            "--no-cameras",
            "--ack-timeout",
            "0.5",
        )
        try:
            _, err = proc.communicate(timeout=45)
            time.sleep(0.2)
        finally:
            kill_group(proc)
            last_tick = wam.clock.tick
            wam.close()
            status.close()
    assert proc.returncode == 3, err
    assert "wam did not acknowledge tick 41" in err
    assert last_tick == 41
    faults = [f for s in statuses for f in s.faults]
    assert any("wam did not acknowledge tick 41" in f for f in faults), faults
    counters = {c.name: c.value for c in statuses[-1].counters}
    assert counters["lockstep_missed_acks"] == 1


@pytest.mark.integration
def test_an_acknowledgement_without_its_command_is_a_reported_fault() -> None:
    """When the command participant acknowledges tick 0 without a command stamped for it,
    the rig does not step: it reports the missing command and exits with status 3."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        wam = ScriptedWam(session, commands=False)
        proc = start_rig(
            endpoint, "--lockstep", "--participants", "wam", "--no-cameras", "--ack-timeout", "0.5"
        )
        try:
            _, err = proc.communicate(timeout=45)
        finally:
            kill_group(proc)
            last_tick = wam.clock.tick
            wam.close()
    assert proc.returncode == 3, err
    assert "wam acknowledged tick 0 but its command stamped 0 ns did not arrive" in err
    assert last_tick == 0


@pytest.mark.integration
def test_a_restarted_participant_rejoins_the_waiting_tick() -> None:
    """A participant that dies after tick 40 and comes back in a new session half a second
    later (as the launcher restarts a killed driver) sees the waiting tick's Clock and joint
    state again (the rig re-sends them while it waits), acknowledges it, and the run goes on
    to the serve's outcome with no missed acknowledgement."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        statuses, status = collect_statuses(session)
        first = ScriptedWam(session, stop_after=40)
        proc = start_rig(
            endpoint,
            "--lockstep",
            "--participants",
            "wam",
            "--serves",
            "1",
            "--serve-mode",
            "fixed",
            "--no-cameras",
            "--ack-timeout",
            "5",
            "--params-json",
            '{"first_serve_s": 0.02, "scene_hz": 0, "status_hz": 20}',
        )
        second = None
        try:
            deadline = time.monotonic() + 30
            while (not first.acked or first.acked[-1] < 40) and time.monotonic() < deadline:
                time.sleep(0.01)
            first.close()
            time.sleep(0.5)
            with open_session(SessionOptions(connect=(endpoint,))) as restarted:
                second = ScriptedWam(restarted, joining=True)
                _, err = proc.communicate(timeout=60)
                second.close()
            time.sleep(0.2)
        finally:
            kill_group(proc)
            status.close()
    assert proc.returncode == 0, err
    assert first.acked[-1] == 40 and second is not None and second.acked[0] == 41
    assert second.missing_state == 0
    counters = {c.name: c.value for c in statuses[-1].counters}
    assert counters["lockstep_missed_acks"] == 0 and counters["lockstep_resends"] >= 1
