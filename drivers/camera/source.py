"""The frame-source seam: where the tracker's mono8 frames come from.

Three worlds feed the tracker through one interface, :class:`FrameSource`:

* the rig's (or any camera driver's) image stream on the bus: the tracker node decodes
  each ``foxglove.RawImage`` with :func:`frame_from_raw_image` and puts it into a
  :class:`QueueSource`, which keeps the newest frames and counts the ones it drops;
* an OpenCV ``VideoCapture`` device or video file: :class:`VideoCaptureSource`;
* recorded MCAP files: ``birdie replay`` puts the recorded images back onto the bus, so
  they arrive through the same :class:`QueueSource` and no separate MCAP source exists.
"""

from __future__ import annotations

import abc
import collections
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

import cv2
import numpy as np

from birdie.bus.frames import camera_frame
from birdie.drivers.camera.errors import CameraConfigError, FrameFormatError, SourceError

#: RawImage encodings accepted as 8-bit single-channel images.
MONO8_ENCODINGS = ("mono8", "8UC1")


@dataclass(frozen=True, slots=True)
class Frame:
    """One mono8 camera image.

    camera_id: the camera's id (its TF frame is ``camera_{camera_id}``).
    stamp_ns: mid-exposure time [ns] on the producer's clock.
    seq: per-camera sequence number (gaps are dropped frames, repeats are duplicates).
    image: (H, W) uint8 grey levels; may be a read-only view.
    received_ns: wall-clock time the frame reached the tracker [ns] (0: not known), for
        latency measurements across processes.
    """

    camera_id: str
    stamp_ns: int
    seq: int
    image: np.ndarray
    received_ns: int = 0

    def __post_init__(self) -> None:
        image = self.image
        if not isinstance(image, np.ndarray) or image.ndim != 2 or image.dtype != np.uint8:
            shape = getattr(image, "shape", None)
            dtype = getattr(image, "dtype", type(image).__name__)
            raise FrameFormatError(
                f"camera {self.camera_id!r}: image must be a 2-D uint8 array (mono8), "
                f"got shape {shape} dtype {dtype}"
            )


def frame_from_raw_image(
    message: object,
    *,
    seq: int,
    camera_id: str | None = None,
    stamp_ns: int | None = None,
    received_ns: int = 0,
) -> Frame:
    """Decode a ``foxglove.RawImage`` (mono8) into a :class:`Frame` without copying.

    message: the decoded RawImage protobuf.
    seq: the put's sequence number (from the bus attachment).
    camera_id: defaults to the id in ``frame_id`` (``camera_{id}``).
    stamp_ns: defaults to the message's ``timestamp`` [ns].
    received_ns: wall-clock arrival time [ns], carried for latency measurements.
    Raises FrameFormatError on an encoding other than mono8, or a data length that does
    not match width, height and step.
    """
    frame_id = message.frame_id
    if camera_id is None:
        prefix = camera_frame("")
        if not frame_id.startswith(prefix) or len(frame_id) == len(prefix):
            raise FrameFormatError(
                f"RawImage frame_id {frame_id!r} is not of the form 'camera_<id>'"
            )
        camera_id = frame_id[len(prefix) :]
    if message.encoding not in MONO8_ENCODINGS:
        raise FrameFormatError(
            f"camera {camera_id!r}: RawImage encoding {message.encoding!r} is not supported; "
            f"allowed: {list(MONO8_ENCODINGS)}"
        )
    width, height = int(message.width), int(message.height)
    step = int(message.step) or width
    if width <= 0 or height <= 0 or step < width:
        raise FrameFormatError(
            f"camera {camera_id!r}: RawImage width {width}, height {height}, step {step}: "
            "width and height must be > 0 and step >= width"
        )
    data = message.data
    if len(data) != step * height:
        raise FrameFormatError(
            f"camera {camera_id!r}: RawImage data has {len(data)} bytes, "
            f"expected step*height = {step}*{height} = {step * height}"
        )
    image = np.frombuffer(data, dtype=np.uint8).reshape(height, step)[:, :width]
    if stamp_ns is None:
        stamp_ns = int(message.timestamp.seconds) * 1_000_000_000 + int(message.timestamp.nanos)
    return Frame(
        camera_id=camera_id,
        stamp_ns=int(stamp_ns),
        seq=int(seq),
        image=image,
        received_ns=int(received_ns),
    )


class FrameSource(abc.ABC):
    """A device seam that yields :class:`Frame` objects.

    Use as a context manager (``with source: frame = source.read(0.1)``) or call
    :meth:`open` and :meth:`close` explicitly.
    """

    @abc.abstractmethod
    def open(self) -> None:
        """Acquire the device; raises SourceError if it cannot be opened."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the device; idempotent."""

    @abc.abstractmethod
    def read(self, timeout: float) -> Frame | None:
        """The next frame, or None if none arrived within ``timeout`` [s] or the stream ended."""

    def __enter__(self) -> FrameSource:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()


class QueueSource(FrameSource):
    """A bounded, thread-safe frame queue fed by a producer (the node's image subscriber).

    When full, :meth:`put` drops the oldest frame and counts it in :attr:`dropped`: the
    tracker always works on the newest frames and memory stays bounded.
    capacity: maximum frames held (>= 1). on_drop: called with each dropped frame (under
    the queue's lock: keep it short).
    """

    def __init__(
        self, *, capacity: int = 4, on_drop: Callable[[Frame], None] | None = None
    ) -> None:
        if capacity < 1:
            raise CameraConfigError(f"QueueSource capacity must be >= 1, got {capacity}")
        self._frames: collections.deque[Frame] = collections.deque()
        self._capacity = capacity
        self._ready = threading.Condition()
        self._open = False
        self._woken = False
        self._on_drop = on_drop
        self.received = 0
        self.dropped = 0

    def open(self) -> None:
        """Start accepting frames."""
        with self._ready:
            self._open = True

    def close(self) -> None:
        """Stop accepting frames, discard the queue and wake any waiting reader."""
        with self._ready:
            self._open = False
            self._frames.clear()
            self._ready.notify_all()

    def put(self, frame: Frame) -> bool:
        """Enqueue a frame; returns False if an older frame was dropped to make room.

        Frames put while the source is closed are counted as dropped.
        """
        with self._ready:
            self.received += 1
            if not self._open:
                self.dropped += 1
                return False
            kept_all = True
            if len(self._frames) >= self._capacity:
                dropped = self._frames.popleft()
                self.dropped += 1
                kept_all = False
                if self._on_drop is not None:
                    self._on_drop(dropped)
            self._frames.append(frame)
            self._ready.notify()
            return kept_all

    def wake(self) -> None:
        """Make a waiting :meth:`read` return now (with None if no frame is queued)."""
        with self._ready:
            self._woken = True
            self._ready.notify_all()

    def read(self, timeout: float) -> Frame | None:
        """The oldest queued frame, waiting up to ``timeout`` [s]; None on timeout, close or
        :meth:`wake`."""
        deadline = time.monotonic() + max(0.0, timeout)
        with self._ready:
            if not self._open:
                raise SourceError("QueueSource.read() called on a closed source; call open()")
            while not self._frames:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not self._open or self._woken:
                    self._woken = False
                    return None
                self._ready.wait(remaining)
            self._woken = False
            return self._frames.popleft()

    def __len__(self) -> int:
        with self._ready:
            return len(self._frames)


class VideoCaptureSource(FrameSource):
    """Frames from an OpenCV ``VideoCapture`` device index or video file, as mono8.

    A device (int index) is read by a background thread into a :class:`QueueSource` of
    ``buffer_frames`` so a slow consumer gets the newest frames and the drops are counted
    (:attr:`dropped`); a file is read synchronously, every frame, in order.
    Frames are stamped with ``clock()`` [ns] (default: the wall clock) when grabbed and
    numbered from 0.
    """

    def __init__(
        self,
        device: int | str,
        *,
        camera_id: str,
        buffer_frames: int = 2,
        clock: Callable[[], int] = time.time_ns,
    ) -> None:
        self._device = device
        self._camera_id = camera_id
        self._clock = clock
        self._capture: cv2.VideoCapture | None = None
        self._queue = QueueSource(capacity=buffer_frames)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._seq = 0
        self.error: SourceError | None = None

    @property
    def is_live(self) -> bool:
        """True for a device index (threaded, may drop), False for a file (every frame)."""
        return isinstance(self._device, int)

    @property
    def dropped(self) -> int:
        """Frames grabbed from a live device but dropped because the reader was behind."""
        return self._queue.dropped

    def open(self) -> None:
        """Open the device or file; raises SourceError if OpenCV cannot."""
        if self._capture is not None:
            return
        capture = cv2.VideoCapture(self._device)
        if not capture.isOpened():
            capture.release()
            raise SourceError(
                f"camera {self._camera_id!r}: cannot open video source {self._device!r}"
            )
        self._capture = capture
        self._seq = 0
        self.error = None
        if self.is_live:
            self._queue.open()
            self._stop.clear()
            self._thread = threading.Thread(
                target=self._grab_loop, name=f"camera-{self._camera_id}", daemon=True
            )
            self._thread.start()

    def close(self) -> None:
        """Stop the grab thread and release the device."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._queue.close()
        if self._capture is not None:
            self._capture.release()
            self._capture = None

    def read(self, timeout: float) -> Frame | None:
        """The next frame; None on timeout (device) or end of file (file).

        Raises SourceError if the source is not open or a live device failed.
        """
        if self._capture is None:
            raise SourceError(f"camera {self._camera_id!r}: read() before open()")
        if self.is_live:
            frame = self._queue.read(timeout)
            if frame is None and self.error is not None:
                raise self.error
            return frame
        return self._grab()

    def _grab(self) -> Frame | None:
        ok, image = self._capture.read()
        if not ok:
            return None
        stamp_ns = self._clock()
        frame = Frame(
            camera_id=self._camera_id,
            stamp_ns=stamp_ns,
            seq=self._seq,
            image=to_mono8(image),
            received_ns=time.time_ns(),
        )
        self._seq += 1
        return frame

    def _grab_loop(self) -> None:
        while not self._stop.is_set():
            frame = self._grab()
            if frame is None:
                self.error = SourceError(
                    f"camera {self._camera_id!r}: device {self._device!r} stopped delivering frames"
                )
                return
            self._queue.put(frame)


def to_mono8(image: np.ndarray) -> np.ndarray:
    """Convert an 8-bit grey, BGR or BGRA image (H, W[, C]) to mono8 (H, W).

    Raises FrameFormatError for other dtypes or channel counts.
    """
    if image.dtype != np.uint8:
        raise FrameFormatError(f"image dtype must be uint8, got {image.dtype}")
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY)
    raise FrameFormatError(
        f"image shape {image.shape} is not grey (H, W), BGR (H, W, 3) or BGRA (H, W, 4)"
    )
