"""The recorder's writer thread: MCAP writing overlapped with receiving.

The recorder's loop takes samples from Zenoh and hands them over in batches; this thread
writes them. Chunk compression, CRCs and file writes release the GIL, so on two cores
they overlap with the next batch being received. The hand-over queue is bounded (in
batches, each bounded in bytes), so when the disk or the compressor falls behind the loop
blocks, Zenoh's FIFO channels fill and reliable publishers are held back: nothing is lost.
A write error (disk full, permission) stops the thread and is raised in the loop at its
next hand-over.
"""

from __future__ import annotations

import queue
import threading
from typing import Protocol

from birdie.bus import codec
from birdie.bus.errors import RecordError

#: One sample to write: key, Zenoh encoding, payload, receive time [ns], stamp (a plain
#: tuple: the receive loop builds one per sample, and a NamedTuple costs more).
Sample = tuple[str, str, bytes, int, "codec.Stamp | None"]


class Sink(Protocol):
    """What the thread writes to (:class:`~birdie.bus.record.McapSink`)."""

    def write(
        self, key: str, encoding: str, payload: bytes, log_ns: int, stamp: codec.Stamp | None
    ) -> None: ...

    def tick(self) -> None: ...


class WriterThread:
    """Writes batches of samples to ``sink`` on its own thread.

    sink: the file writer. batches: hand-over queue length, >= 1 (each batch is what the
    loop gathered in one pass, at most ``batch_bytes`` of payload). tick_s: how often the
    sink's ``tick`` (flush, split) runs when no batch comes [s], > 0.
    """

    def __init__(self, sink: Sink, *, batches: int = 8, tick_s: float = 0.1) -> None:
        if batches < 1 or not tick_s > 0:
            raise RecordError(
                f"WriterThread needs batches >= 1 and tick_s > 0, got {batches}, {tick_s}"
            )
        self.sink = sink
        self._queue: queue.Queue[list[Sample] | None] = queue.Queue(maxsize=batches)
        self._tick_s = tick_s
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="record-writer", daemon=True)
        self._thread.start()

    def put(self, batch: list[Sample]) -> None:
        """Hand a batch over, waiting while the queue is full; raises the thread's error."""
        while True:
            self._raise_if_failed()
            try:
                self._queue.put(batch, timeout=0.1)
                return
            except queue.Full:
                continue

    def close(self) -> None:
        """Write what is queued and stop the thread; raises the thread's error, if any."""
        while self._thread.is_alive():
            try:
                self._queue.put(None, timeout=0.1)
                break
            except queue.Full:
                continue
        self._thread.join()
        self._raise_if_failed()

    @property
    def error(self) -> BaseException | None:
        """What stopped the thread's writing (None while it writes)."""
        return self._error

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise RecordError(f"the recorder's writer failed: {self._error}") from self._error

    def _run(self) -> None:
        sink = self.sink
        try:
            while True:
                try:
                    batch = self._queue.get(timeout=self._tick_s)
                except queue.Empty:
                    sink.tick()
                    continue
                if batch is None:
                    return
                for sample in batch:
                    sink.write(*sample)
                sink.tick()
        except BaseException as exc:  # handed to the loop, which raises it
            self._error = exc
