"""MCAP chunks compressed by what they hold: the recorder's per-channel compression.

Noisy camera frames gain nothing from lz4 (the sensor noise leaves it no repeats to find)
and compressing them is the recorder's bottleneck: here lz4 takes ≈ 1.7 ms per 1 MiB chunk
of 640×480 mono8 noise, so a writer manages ≈ 780 such frames/s with lz4 and ≈ 2,900 with
them stored as they are. Channels of types that do not compress (raw and already
compressed images, :data:`STORED_TYPES`) are therefore *stored*: a chunk whose bytes are
mostly messages of stored channels is written uncompressed, every other chunk with the
configured compression. MCAP records the compression of each chunk, so every reader
handles the mix.

The mcap library's :class:`~mcap.writer.Writer` applies one compression to every chunk.
:class:`ChunkedWriter` closes the chunks itself — the Writer's own chunk limit is set out of
reach and :meth:`~mcap.writer.Writer.flush` ends a chunk — and sets the Writer's compression
(its private attribute ``_Writer__compression``, checked at construction so that a library
change fails loudly instead of compressing everything) just before each chunk ends.
"""

from __future__ import annotations

from pathlib import Path

from mcap.writer import CompressionType, Writer

from birdie.bus.errors import RecordError

#: Message types whose payloads do not compress: recorded in uncompressed chunks.
STORED_TYPES = frozenset({"foxglove.RawImage", "foxglove.CompressedImage"})

#: Bytes of an MCAP Message record besides its payload (opcode, length, channel id,
#: sequence, log time, publish time).
MESSAGE_OVERHEAD = 31

#: The mcap Writer's chunk limit here: never reached, the chunks are closed by this class.
_NEVER = 1 << 62

_COMPRESSION_ATTRIBUTE = "_Writer__compression"


class ChunkedWriter(Writer):
    """An mcap Writer that closes its chunks at ``chunk_size`` bytes and compresses each one
    unless it is mostly (by bytes) messages of channels marked with :meth:`store_channel`.

    output: the file to write. chunk_size: chunk size [bytes] before a chunk is closed, > 0.
    compression: the compression of every chunk that is not mostly stored messages.
    """

    def __init__(self, output: Path | str, *, chunk_size: int, compression: CompressionType):
        if chunk_size <= 0:
            raise RecordError(f"`chunk_size` must be > 0 bytes, got {chunk_size}")
        super().__init__(str(output), chunk_size=_NEVER, compression=compression)
        if getattr(self, _COMPRESSION_ATTRIBUTE, None) is not compression:
            raise RecordError(
                "this mcap version keeps its chunk compression elsewhere; birdie's per-channel "
                "compression needs mcap 1.x with Writer._Writer__compression"
            )
        self._compression = compression
        self._chunk_size = chunk_size
        self._stored: set[int] = set()
        self._chunk_bytes = 0
        self._stored_bytes = 0
        self.stored_chunks = 0
        self.compressed_chunks = 0

    def store_channel(self, channel_id: int) -> None:
        """Mark a channel's messages as incompressible (see the module docstring)."""
        self._stored.add(channel_id)

    def add_message(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int, sequence: int = 0
    ) -> None:
        """Add one message (as :meth:`mcap.writer.Writer.add_message`); closes the chunk when
        it reaches ``chunk_size``."""
        super().add_message(channel_id, log_time, data, publish_time, sequence)
        size = len(data) + MESSAGE_OVERHEAD
        self._chunk_bytes += size
        if channel_id in self._stored:
            self._stored_bytes += size
        if self._chunk_bytes >= self._chunk_size:
            self.flush()

    def flush(self) -> None:
        """End the chunk in progress (with its compression chosen) and flush the stream."""
        self._choose_compression()
        super().flush()

    def finish(self) -> None:
        """End the last chunk and write the summary (see :meth:`mcap.writer.Writer.finish`)."""
        self._choose_compression()
        super().finish()

    def _choose_compression(self) -> None:
        if self._chunk_bytes == 0:
            return
        stored = 2 * self._stored_bytes >= self._chunk_bytes
        setattr(self, _COMPRESSION_ATTRIBUTE, CompressionType.NONE if stored else self._compression)
        if stored:
            self.stored_chunks += 1
        else:
            self.compressed_chunks += 1
        self._chunk_bytes = self._stored_bytes = 0
