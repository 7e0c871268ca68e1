"""`birdie rally --learn --lockstep`: the live learner's policies do not depend on the load,
and `birdie learn --from` the run's log reproduces them bit for bit."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from birdie.bus import keys
from birdie.bus.schemas.birdie_pb2 import Policy
from birdie.control.policy import DEFAULT_POLICY_PATH
from tests.conftest import kill_group, run_birdie

RALLY = (
    "rally",
    "--learn",
    "--lockstep",
    "--serves",
    "6",
    "--batch",
    "2",
    "--start",
    "default",
    "--algorithm",
    "npg",
    "--seed",
    "3",
)


def published(path: Path) -> list[bytes]:
    """The payloads put on birdie/policy during the run, in log order."""
    with path.open("rb") as stream:
        reader = make_reader(stream)
        return [record.data for _, _, record in reader.iter_messages(topics=[keys.POLICY])]


def without_episode_ids(payloads: list[bytes]) -> list[bytes]:
    """The policies without ``last_episode_id``: episode ids carry the controller's random
    incarnation, so they differ between runs; everything else must not."""
    out = []
    for payload in payloads:
        message = Policy()
        message.ParseFromString(payload)
        message.ClearField("last_episode_id")
        out.append(message.SerializeToString())
    return out


def rally(out: Path, *, loaded: bool) -> list[bytes]:
    hogs = []
    if loaded:
        hogs = [
            subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
            for _ in range(2)
        ]
    try:
        done = run_birdie(*RALLY, "--out", str(out), timeout=900)
    finally:
        for hog in hogs:
            kill_group(hog)
    assert done.returncode == 0, done.stderr[-3000:]
    return published(out / "rally.mcap")


@pytest.mark.slow
@pytest.mark.integration
@pytest.mark.timeout(2400)
def test_live_learning_is_the_same_under_load_and_replays_from_the_log(tmp_path) -> None:
    """Two lockstep learning rallies, one next to two busy loops, publish the same policies
    (the start's and one per batch; episode ids aside), and `birdie learn --from` the first
    run's log gives its learned policies again, bit for bit."""
    quiet = rally(tmp_path / "quiet", loaded=False)
    busy = rally(tmp_path / "busy", loaded=True)
    assert len(quiet) >= 3 and without_episode_ids(quiet) == without_episode_ids(busy)
    done = run_birdie(
        "learn",
        "--from",
        str(tmp_path / "quiet" / "rally.mcap"),
        "--start",
        str(DEFAULT_POLICY_PATH),
        "--algorithm",
        "npg",
        "--batch",
        "2",
        "--seed",
        "3",
        "--out",
        str(tmp_path / "replay"),
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    replayed = sorted((tmp_path / "replay" / "policies").glob("v*.pb"))
    learned = {p.read_bytes() for p in replayed}
    assert learned and learned <= set(quiet)
