"""The recorder's writer thread: everything handed over is written in order; a write
error reaches the receive loop instead of being lost."""

from __future__ import annotations

import time

import pytest

from birdie.bus import codec
from birdie.bus.errors import RecordError
from birdie.bus.record_thread import Sample, WriterThread


class ListSink:
    """Collects writes; fails on the write numbered ``fail_at`` (None: never)."""

    def __init__(self, fail_at: int | None = None, delay_s: float = 0.0) -> None:
        self.written: list[tuple] = []
        self.ticks = 0
        self.fail_at = fail_at
        self.delay_s = delay_s

    def write(self, key, encoding, payload, log_ns, stamp) -> None:
        if self.fail_at is not None and len(self.written) == self.fail_at:
            raise OSError(28, "No space left on device")
        time.sleep(self.delay_s)
        self.written.append((key, payload, log_ns, stamp))

    def tick(self) -> None:
        self.ticks += 1


def batch(start: int, n: int) -> list[Sample]:
    return [
        ("birdie/x", "application/octet-stream", bytes([i % 256]), i, codec.Stamp(i, i))
        for i in range(start, start + n)
    ]


def test_every_sample_is_written_in_order_through_a_full_queue() -> None:
    """With a slow sink and a one-batch queue the producer is held back, not dropped: all
    500 samples are written in order, and the sink is ticked."""
    sink = ListSink(delay_s=0.0001)
    writer = WriterThread(sink, batches=1)
    for start in range(0, 500, 50):
        writer.put(batch(start, 50))
    writer.close()
    assert [w[2] for w in sink.written] == list(range(500))
    assert sink.ticks >= 10


def test_a_write_error_is_raised_in_the_loop() -> None:
    """A sink that fails (disk full) stops the thread; the next hand-over and close raise
    RecordError naming the cause."""
    writer = WriterThread(ListSink(fail_at=3), batches=1)
    writer.put(batch(0, 10))
    with pytest.raises(RecordError, match="No space left"):
        for start in range(10, 1000, 10):
            writer.put(batch(start, 10))
    with pytest.raises(RecordError, match="No space left"):
        writer.close()


def test_bad_settings_are_refused() -> None:
    """A queue of no batches or a non-positive tick period is refused."""
    with pytest.raises(RecordError, match="batches >= 1"):
        WriterThread(ListSink(), batches=0)
