"""``birdie hil``'s parts without the graph: what its replay publishes (and with which
stamps), which logs it refuses, how it compares observations and intercepts, and how it
reads the driver's windows and the tracker's dropped frames."""

from __future__ import annotations

import json
import os
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from birdie.bus import codec, keys
from birdie.bus.record import McapSink, RecordConfig
from birdie.bus.schemas.birdie_pb2 import (
    BallObservation,
    Counter,
    DriverStatus,
    Intercept,
)
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.launch.hil import HIL_LAUNCH, REPLAY_NODE, hil_spec
from birdie.launch.hil_log import HilError, check_hil_log
from birdie.launch.hil_regression import LATE_NS, compare
from birdie.launch.hil_report import driver_windows, frame_accounting, latency_summary
from birdie.launch.spec import load_launch_file
from tests.conftest import free_tcp_port, kill_group

FRAME_NS = 5_000_000


def _put(sink: McapSink, key: str, message, stamp_ns: int, seq: int, log_ns: int) -> None:
    sink.write(
        key,
        codec.encoding_for(type(message)),
        message.SerializeToString(),
        log_ns,
        codec.Stamp(stamp_ns, seq),
    )


def _image(camera: str, stamp_ns: int) -> RawImage:
    image = RawImage(frame_id=f"camera_{camera}", width=4, height=2, encoding="mono8", step=4)
    image.timestamp.FromNanoseconds(stamp_ns)
    image.data = bytes(range(8))
    return image


def _observation(stamp_ns: int, source_ns: int, x: float = 1.0) -> BallObservation:
    message = BallObservation(stamp_ns=stamp_ns, source_stamp_ns=source_ns, covariance=[1e-6] * 9)
    message.position.x, message.position.y, message.position.z = x, 0.5, 1.5
    return message


def write_log(
    path: Path, *, cameras=("0", "1"), calibration=True, tf=True, frames: int = 20
) -> list[BallObservation]:
    """A small log of a rally recorded with images: frames of ``cameras`` every 5 ms, the
    rig's latched calibrations and TF at stamp 0 (again and again), and the tracker's and
    estimator's outputs — which HIL must never replay. Returns the observations."""
    sink = McapSink(RecordConfig(output=path))
    log = 1_000_000_000
    for seq in range(3):
        for camera in cameras:
            if calibration:
                cal = CameraCalibration(frame_id=f"camera_{camera}", width=4, height=2)
                _put(sink, keys.camera_calibration(camera), cal, 0, seq, log)
        if tf:
            transforms = FrameTransforms()
            for camera in cameras:
                transforms.transforms.add(
                    parent_frame_id="world", child_frame_id=f"camera_{camera}"
                )
            _put(sink, keys.TF, transforms, 0, seq, log)
        log += 1_000_000
    observations = []
    for i in range(frames):
        stamp = 500_000 + i * FRAME_NS
        for camera in cameras:
            _put(sink, keys.camera_image(camera), _image(camera, stamp), stamp, i, log)
            log += 100_000
        observation = _observation(stamp, log)
        observations.append(observation)
        _put(sink, keys.TRACKER_BALL, observation, stamp, i, log)
        intercept = Intercept(stamp_ns=stamp, source_stamp_ns=log, valid=False, reason="no track")
        _put(sink, keys.ESTIMATOR_INTERCEPT, intercept, stamp, i, log)
        log += 20_000_000  # a lockstep run: far slower than the stamps
    sink.close()
    return observations


def test_replay_publishes_only_images_calibrations_and_tf_restamped(tmp_path: Path) -> None:
    """The replay node exactly as ``birdie hil`` starts it (hil.toml's argv plus the log,
    rate and keys) puts only camera images, calibrations and TF on the bus, never the log's
    observations or intercepts; each frame's RawImage timestamp and attachment stamp are its
    recorded stamp plus the one offset of its report, and the frames go out at the stamps'
    pace (100 ms of frames in ≥ 90 ms), not at the recorder's (400 ms)."""
    log = tmp_path / "rally.mcap"
    write_log(log)
    spec = hil_spec(load_launch_file(HIL_LAUNCH), log, tmp_path, rate=1.0)
    argv = spec.node(REPLAY_NODE).argv
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    seen: list[tuple[str, int, int]] = []
    lock = threading.Lock()

    def on_sample(sample) -> None:
        attachment = sample.attachment
        stamp = codec.unpack_attachment(attachment.to_bytes() if attachment else None)
        inner = 0
        if str(sample.key_expr).endswith("/image"):
            inner = RawImage.FromString(sample.payload.to_bytes()).timestamp.ToNanoseconds()
        with lock:
            seen.append((str(sample.key_expr), stamp.stamp_ns if stamp else -1, inner))

    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        subscriber = session.declare_subscriber(keys.ALL, on_sample)
        proc = subprocess.Popen(
            argv,
            env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint, "BIRDIE_NODE_NAME": "replay"},
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
        )
        try:
            output, _ = proc.communicate(timeout=60)
        finally:
            kill_group(proc)
        subscriber.undeclare()
    assert proc.returncode == 0, output
    report = json.loads((tmp_path / "replay.json").read_text())
    data = [entry for entry in seen if not entry[0].startswith(f"{keys.ROOT}/node/")]
    published = {key for key, _, _ in data if "/heartbeat/" not in key}
    assert published == {
        keys.camera_image("0"),
        keys.camera_image("1"),
        keys.camera_calibration("0"),
        keys.camera_calibration("1"),
        keys.TF,
    }
    frames = [(key, stamp, inner) for key, stamp, inner in data if key.endswith("/image")]
    assert len(frames) == 40 and report["sent_per_key"][keys.camera_image("0")] == 20
    offset = report["offset_ns"]
    recorded = sorted(500_000 + i * FRAME_NS + offset for i in range(20))
    for camera in ("0", "1"):
        mine = [f for f in frames if f[0] == keys.camera_image(camera)]
        assert [stamp for _, stamp, _ in mine] == recorded
        assert [inner for _, _, inner in mine] == recorded
    assert report["skipped"] == {}
    assert report["lateness_us"]["n"] == 40
    assert report["lateness_us"]["p50"] < 50_000


def test_logs_hil_cannot_play_are_refused_in_one_line(tmp_path: Path) -> None:
    """No images, one camera, no calibration, no TF: each a HilError naming what is missing;
    a good log gives its cameras."""
    cases = {
        "noimages": ({"cameras": ("0", "1"), "frames": 0}, "no camera images"),
        "onecamera": ({"cameras": ("0",)}, "camera 0 only"),
        "nocalibration": ({"calibration": False}, "no CameraCalibration for camera"),
        "notf": ({"tf": False}, "birdie/tf"),
    }
    for name, (options, message) in cases.items():
        path = tmp_path / f"{name}.mcap"
        write_log(path, **options)
        with pytest.raises(HilError, match=message) as raised:
            check_hil_log(path)
        assert "\n" not in str(raised.value)
    good = tmp_path / "good.mcap"
    write_log(good)
    assert check_hil_log(good).cameras == ("0", "1")
    (tmp_path / "text.mcap").write_text("not a log")
    with pytest.raises(HilError, match="not an MCAP file"):
        check_hil_log(tmp_path / "text.mcap")


def _intercepts(observations: list[BallObservation]) -> list[Intercept]:
    return [
        Intercept(stamp_ns=o.stamp_ns, source_stamp_ns=o.source_stamp_ns, valid=True, x_hit=0.7)
        for o in observations
    ]


def test_regression_is_bit_for_bit_after_the_offset_and_explains_drops() -> None:
    """The same outputs shifted by the offset (new arrival times) compare equal; one bit of
    a position changed is a difference, unexplained; the same change after a dropped frame
    is explained by it; a missing observation is counted; time-rule intercepts are counted,
    not compared; an observation that arrives late explains its serve's later differences."""
    offset = 1_800_000_000_000_000_000
    recorded = [_observation(4_000_000_000 + i * FRAME_NS, 10 + i) for i in range(10)]
    shifted = [
        _observation(o.stamp_ns + offset, 7 + 5 * FRAME_NS * i) for i, o in enumerate(recorded)
    ]
    rec = (recorded, _intercepts(recorded))
    same = compare(rec, (shifted, _intercepts(shifted)), offset_ns=offset)
    assert same.counts()["observation_differences"] == 0 and not same.differences
    assert same.intercepts_compared == 10

    changed = [BallObservation() for _ in shifted]
    for new, old in zip(changed, shifted, strict=True):
        new.CopyFrom(old)
    changed[6].position.x = float(np.nextafter(changed[6].position.x, 2.0))
    regression = compare(rec, (changed, _intercepts(changed)), offset_ns=offset)
    assert regression.counts()["observation_differences"] == 1
    assert regression.counts()["unexplained"] == 1
    drop = recorded[4].stamp_ns
    explained = compare(
        rec, (changed, _intercepts(changed)), offset_ns=offset, dropped_stamps_ns=[drop]
    )
    assert explained.counts()["unexplained"] == 0
    assert explained.counts()["explained_by_dropped_frames"] == 1

    missing = changed[:3] + changed[4:]
    with_rule = [*_intercepts(missing), Intercept(stamp_ns=offset, source_stamp_ns=0)]
    gap = compare(rec, (missing, with_rule), offset_ns=offset)
    kinds = sorted((d["stream"], d["kind"]) for d in gap.differences)
    assert ("observation", "missing") in kinds and ("intercept", "missing") in kinds
    assert gap.time_rule_intercepts == {"recorded": 0, "hil": 1}

    late = [BallObservation() for _ in changed]
    for new, old in zip(late, changed, strict=True):
        new.CopyFrom(old)
    for message in late[5:]:
        message.source_stamp_ns += LATE_NS + 1
    serve = [recorded[0].stamp_ns]
    timing = compare(rec, (late, _intercepts(late)), offset_ns=offset, serve_stamps_ns=serve)
    assert timing.counts()["explained_by_late_frames"] == 1
    next_serve = compare(
        rec,
        (late, _intercepts(late)),
        offset_ns=offset,
        serve_stamps_ns=[*serve, recorded[6].stamp_ns],
    )
    assert next_serve.counts()["unexplained"] == 1


def _status(cycles: int, p99: int, missed: int) -> DriverStatus:
    names = {"cycles": cycles, "lateness_p99_us": p99, "missed_deadlines": missed}
    return DriverStatus(counters=[Counter(name=k, value=v) for k, v in names.items()])


def test_driver_windows_take_one_status_per_10_s_and_frames_say_why_they_dropped() -> None:
    """Statuses at 20 Hz: the one at each 5000-cycle boundary gives that window's p99, the
    last (partial) window counts, the worst is their maximum; the frames the recorded run
    processed and HIL did not are dropped, with the tracker's reasons; latency summaries
    carry p50/p99/max/n and a histogram that counts every value."""
    statuses = [
        _status(c, 10 if c < 5000 else 900 if c < 10_000 else 30, c // 4000)
        for c in range(0, 12_001, 25)
    ]
    loop = driver_windows(statuses)
    assert loop["window_p99_us"] == [900, 30, 30]
    assert loop["worst_window_p99_us"] == 900 and loop["missed_deadlines"] == 3
    recorded = [("0", s) for s in range(0, 100, 5)] + [("1", s) for s in range(0, 100, 5)]
    hil = [(camera, stamp + 1000) for camera, stamp in recorded if stamp not in (20, 45)]
    tracker = DriverStatus(counters=[Counter(name="queue_dropped", value=4)])
    block, dropped = frame_accounting(
        recorded, hil, offset_ns=1000, replayed=40, replay_skipped={}, tracker_status=tracker
    )
    assert block == {
        "replayed": 40,
        "processed": 36,
        "dropped": 4,
        "dropped_reasons": {"queue_full": 4},
        "unattributed": 0,
    }
    assert dropped == [20, 20, 45, 45]
    summary = latency_summary([0.2, 1.5, 4.0, 250.0])
    assert summary["n"] == 4 and summary["max"] == 250.0
    assert sum(summary["histogram"]["counts"]) == 4 and summary["histogram"]["counts"][-1] == 1
