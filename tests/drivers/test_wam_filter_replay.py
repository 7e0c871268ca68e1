"""The offline filter replay reproduces a recorded driver stream exactly, notices a filter
that differs, and says what is missing from a recording without the driver's keys."""

from pathlib import Path

import pytest
from mcap.writer import Writer

from birdie.benchmarks.safety_filter import READY, reference
from birdie.bus import keys
from birdie.bus.schemas.birdie_pb2 import JointCommand
from birdie.drivers.wam.filter_replay import FilterReplayError, load, replay
from birdie.drivers.wam.limits import JointLimits
from birdie.drivers.wam.safety import JointTarget, SafetyConfig, SafetyFilter

DT_NS = 2_000_000


def _record(path: Path, cycles: int, *, with_driver: bool = True) -> None:
    """Run the default filter on a stroke-like stream, as the driver does in lockstep, and
    write its commands and sent setpoints (stamped with the cycle) to an MCAP."""
    q, qd, qdd = reference(cycles)
    filt = SafetyFilter(READY, SafetyConfig())
    with path.open("wb") as handle:
        writer = Writer(handle)
        writer.start()
        topics = (keys.WAM_COMMAND, keys.WAM_SENT) if with_driver else ("birdie/other",)
        channel = {t: writer.register_channel(t, "protobuf", 0) for t in topics}
        for k in range(cycles):
            now = (k + 1) * DT_NS
            command = JointCommand(
                stamp_ns=now, seq=k, position=q[k], velocity=qd[k], acceleration=qdd[k]
            )
            step = filt.step(now, JointTarget(q[k], qd[k], now, k, qdd[k]))
            sent = JointCommand(
                stamp_ns=now,
                seq=k,
                position=step.setpoint.position,
                velocity=step.setpoint.velocity,
                acceleration=step.setpoint.acceleration,
            )
            for topic, message in ((keys.WAM_COMMAND, command), (keys.WAM_SENT, sent)):
                if topic in channel:
                    data = message.SerializeToString()
                    writer.add_message(channel[topic], now, data, now)
        writer.finish()


def test_replay_reproduces_the_recorded_setpoints_exactly(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _record(path, 600)
    result = replay(load(str(path)))
    assert result["cycles"] == 599 and result["commands"] == 599
    assert result["max_error_rad"] == 0.0
    assert result["counters"]["accepted"] == 599
    assert result["replay_max_lag"] == result["recorded_max_lag"]


def test_replay_with_another_filter_shows_the_difference(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _record(path, 600)
    slower = SafetyConfig(limits=JointLimits.wam(scale=0.5))
    result = replay(load(str(path)), slower)
    assert result["max_error_rad"] > 1e-3
    assert result["replay_max_lag"]["rad"] > result["recorded_max_lag"]["rad"]


def test_a_window_limits_the_replay(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _record(path, 600)
    result = replay(load(str(path), 200 * DT_NS, 300 * DT_NS))
    assert result["cycles"] == 100 and result["max_error_rad"] == 0.0


def test_a_recording_without_the_driver_keys_is_refused_with_the_keys_named(
    tmp_path: Path,
) -> None:
    path = tmp_path / "other.mcap"
    _record(path, 10, with_driver=False)
    with pytest.raises(FilterReplayError, match="birdie/wam/sent"):
        load(str(path))
