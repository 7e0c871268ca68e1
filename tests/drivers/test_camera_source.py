"""Frame sources: RawImage decoding, the bounded queue, OpenCV video files, bad input."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from birdie.drivers.camera.errors import CameraConfigError, FrameFormatError, SourceError
from birdie.drivers.camera.source import (
    Frame,
    QueueSource,
    VideoCaptureSource,
    frame_from_raw_image,
    to_mono8,
)


def raw_image(image: np.ndarray, *, step: int | None = None, encoding: str = "mono8") -> RawImage:
    height, width = image.shape[:2]
    step = step or width
    padded = np.zeros((height, step), np.uint8)
    padded[:, :width] = image
    message = RawImage(
        frame_id="camera_left",
        width=width,
        height=height,
        encoding=encoding,
        step=step,
        data=padded.tobytes(),
    )
    message.timestamp.FromNanoseconds(1_234_567_890_123)
    return message


def frame(seq: int) -> Frame:
    return Frame(camera_id="0", stamp_ns=seq * 5_000_000, seq=seq, image=np.zeros((4, 4), np.uint8))


def test_raw_image_decodes_with_padding() -> None:
    """A mono8 RawImage with row padding decodes to the right pixels, id, stamp and seq."""
    image = np.arange(12 * 10, dtype=np.uint8).reshape(12, 10)
    decoded = frame_from_raw_image(raw_image(image, step=16), seq=42)
    assert decoded.camera_id == "left" and decoded.seq == 42
    assert decoded.stamp_ns == 1_234_567_890_123
    assert np.array_equal(decoded.image, image)
    override = frame_from_raw_image(raw_image(image), seq=1, camera_id="x", stamp_ns=5)
    assert (override.camera_id, override.stamp_ns) == ("x", 5)


def test_raw_image_bad_encoding_and_size_raise() -> None:
    """Non-mono8 encodings, a truncated buffer and a bad frame_id raise FrameFormatError saying why."""
    image = np.zeros((8, 8), np.uint8)
    with pytest.raises(FrameFormatError, match=r"encoding 'rgb8'.*allowed"):
        frame_from_raw_image(raw_image(image, encoding="rgb8"), seq=0)
    truncated = raw_image(image)
    truncated.data = truncated.data[:-1]
    with pytest.raises(FrameFormatError, match="63 bytes, expected"):
        frame_from_raw_image(truncated, seq=0)
    unnamed = raw_image(image)
    unnamed.frame_id = "left"
    with pytest.raises(FrameFormatError, match="camera_<id>"):
        frame_from_raw_image(unnamed, seq=0)


def test_frame_rejects_non_mono8() -> None:
    """A Frame refuses a colour or 16-bit image."""
    with pytest.raises(FrameFormatError, match="2-D uint8"):
        Frame(camera_id="0", stamp_ns=0, seq=0, image=np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(FrameFormatError, match="uint16"):
        Frame(camera_id="0", stamp_ns=0, seq=0, image=np.zeros((4, 4), np.uint16))


def test_to_mono8_converts_colour() -> None:
    """BGR and BGRA images become grey with OpenCV's weights; other shapes are rejected."""
    bgr = np.zeros((2, 2, 3), np.uint8)
    bgr[..., 2] = 200
    assert to_mono8(bgr)[0, 0] == round(0.299 * 200)
    assert to_mono8(np.dstack([bgr, np.full((2, 2), 255, np.uint8)]))[0, 0] == round(0.299 * 200)
    with pytest.raises(FrameFormatError):
        to_mono8(np.zeros((2, 2, 2), np.uint8))


def test_queue_keeps_newest_and_counts_drops() -> None:
    """A full queue drops its oldest frame, counts it, and reads back the newest in order."""
    with QueueSource(capacity=3) as source:
        kept = [source.put(frame(seq)) for seq in range(5)]
        assert kept == [True, True, True, False, False]
        assert (source.received, source.dropped, len(source)) == (5, 2, 3)
        assert [source.read(0.0).seq for _ in range(3)] == [2, 3, 4]
        assert source.read(0.0) is None


def test_queue_read_waits_for_a_producer() -> None:
    """read(timeout) returns a frame put by another thread while it waits, and None after the timeout."""
    with QueueSource(capacity=2) as source:
        threading.Timer(0.05, source.put, args=(frame(9),)).start()
        start = time.monotonic()
        assert source.read(2.0).seq == 9
        assert time.monotonic() - start < 1.0
        start = time.monotonic()
        assert source.read(0.05) is None
        assert time.monotonic() - start >= 0.04


def test_queue_closed_source() -> None:
    """A closed queue refuses reads and counts frames put into it as dropped."""
    source = QueueSource(capacity=2)
    assert source.put(frame(0)) is False and source.dropped == 1
    with pytest.raises(SourceError, match="closed"):
        source.read(0.0)
    with pytest.raises(CameraConfigError, match="capacity"):
        QueueSource(capacity=0)


def test_video_file_frames_are_mono8_in_order(tmp_path: Path) -> None:
    """Every frame of a colour video file comes out as mono8, numbered and stamped, then None."""
    path = str(tmp_path / "clip.avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (64, 48))
    assert writer.isOpened()
    for index in range(6):
        writer.write(np.full((48, 64, 3), 40 * index, np.uint8))
    writer.release()
    stamps = iter(range(100, 200, 10))
    with VideoCaptureSource(path, camera_id="file", clock=lambda: next(stamps)) as source:
        assert not source.is_live
        frames = []
        while (item := source.read(0.1)) is not None:
            frames.append(item)
    assert [f.seq for f in frames] == list(range(6))
    assert [f.stamp_ns for f in frames] == list(range(100, 160, 10))
    assert all(f.image.shape == (48, 64) and f.image.dtype == np.uint8 for f in frames)
    levels = np.array([np.median(f.image) for f in frames])
    assert np.all(np.abs(levels - 40 * np.arange(6)) <= 4), levels


def test_missing_video_raises(tmp_path: Path) -> None:
    """Opening a file that does not exist raises SourceError naming it; reading before open too."""
    source = VideoCaptureSource(str(tmp_path / "missing.avi"), camera_id="x")
    with pytest.raises(SourceError, match=r"missing\.avi"):
        source.open()
    with pytest.raises(SourceError, match="before open"):
        source.read(0.1)


def test_wake_returns_a_waiting_read_early() -> None:
    """wake() makes a blocked read return None at once instead of after its timeout."""
    import threading
    import time

    from birdie.drivers.camera.source import QueueSource

    source = QueueSource(capacity=2)
    source.open()
    threading.Timer(0.05, source.wake).start()
    start = time.monotonic()
    assert source.read(5.0) is None
    assert time.monotonic() - start < 1.0
