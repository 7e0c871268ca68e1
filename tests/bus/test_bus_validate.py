"""Validation beyond parsing: empty, truncated and foreign-field payloads are refused."""

from __future__ import annotations

import math

import pytest

from birdie.bus import validate
from birdie.bus.joint_states import to_joint_states
from birdie.bus.schemas.birdie_pb2 import (
    BallObservation,
    Clock,
    Heartbeat,
    JointCommand,
    LockstepAck,
    Vec3,
    WamReset,
)


def _check(key: str, message, payload: bytes | None = None) -> str | None:
    data = message.SerializeToString() if payload is None else payload
    parsed = type(message)()
    parsed.ParseFromString(data)
    return validate.structure(parsed, data) or validate.content(key, parsed)


VALID = {
    "birdie/wam/command": JointCommand(
        stamp_ns=5, seq=1, position=[0.1] * 7, velocity=[0.0] * 7, source_stamp_ns=9
    ),
    "birdie/tracker/ball": BallObservation(
        stamp_ns=5,
        position=Vec3(x=1.0, y=2.0, z=3.0),
        covariance=[1e-6] * 9,
        reprojection_error_px=0.5,
        camera_ids=["0", "1"],
        source_stamp_ns=7,
    ),
    "birdie/simrig/clock": Clock(tick=3, stamp_ns=6_000_000, period_ns=2_000_000, lockstep=True),
    "birdie/lockstep/ack/tracker": LockstepAck(participant="tracker", tick=3),
    "birdie/heartbeat/wam": Heartbeat(node="wam", stamp_ns=1, state="run"),
    "birdie/wam/state": to_joint_states(5, [0.0] * 7, [0.0] * 7),
    "birdie/wam/reset": WamReset(stamp_ns=1, requester="operator", reason="cleared"),
}


@pytest.mark.parametrize("key", sorted(VALID))
def test_a_valid_message_passes_and_its_empty_payload_does_not(key: str) -> None:
    """Each message as its producer writes it passes; the empty payload of its type, which
    protobuf parses as a default message, is refused with a reason."""
    message = VALID[key]
    assert _check(key, message) is None
    assert _check(key, message, b"") is not None


@pytest.mark.parametrize("key", ["birdie/wam/command", "birdie/tracker/ball", "birdie/wam/state"])
def test_every_truncation_of_a_message_with_required_fields_is_refused(key: str) -> None:
    """Cut at any byte, a command, an observation or a joint state either fails to parse or
    is refused: its trailing required fields or sizes are then missing. (The last field of
    the command and the observation is the wall-clock source stamp, which only latency
    reports read, so its loss is not a content error: the cut stops before it.)"""
    data = VALID[key].SerializeToString()
    message = VALID[key]
    keep = len(data)
    if key != "birdie/wam/state":
        tail = type(message)(source_stamp_ns=message.source_stamp_ns).ByteSize()
        keep = len(data) - tail
    refused = 0
    for cut in range(keep):
        parsed = type(message)()
        try:
            parsed.ParseFromString(data[:cut])
        except Exception:
            refused += 1
            continue
        assert validate.structure(parsed, data[:cut]) or validate.content(key, parsed), cut
        refused += 1
    assert refused == keep > 10


def test_unknown_and_repeated_fields_are_refused() -> None:
    """Bytes that parse only as unknown fields, or a field written twice, are not the
    producer's encoding."""
    clock = VALID["birdie/simrig/clock"].SerializeToString()
    assert _check("birdie/simrig/clock", Clock(), clock + b"\xf8\x01\x07") is not None
    assert _check("birdie/simrig/clock", Clock(), clock + b"\x08\x04") is not None


def test_names_sizes_and_numbers_are_checked() -> None:
    """An acknowledgement or heartbeat on another participant's key, a command with six
    joints or a NaN, and a reset without reason or stamp are refused."""
    ack = LockstepAck(participant="estimator", tick=3)
    assert "participant" in _check("birdie/lockstep/ack/tracker", ack)
    beat = Heartbeat(node="tracker", stamp_ns=1, state="run")
    assert "node" in _check("birdie/heartbeat/wam", beat)
    short = JointCommand(stamp_ns=5, position=[0.0] * 6, velocity=[0.0] * 7)
    assert "position" in _check("birdie/wam/command", short)
    nan = JointCommand(stamp_ns=5, position=[math.nan] + [0.0] * 6, velocity=[0.0] * 7)
    assert "finite" in _check("birdie/wam/command", nan)
    assert "reason" in _check("birdie/wam/reset", WamReset(stamp_ns=1, requester="x"))
    assert "stamp_ns" in _check("birdie/wam/reset", WamReset(requester="x", reason="y"))
