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

Writes go to the OS unbuffered (the Writer hands over whole records, a chunk at a time), so
after a failed write (a full disk, a file-size limit) the writer knows the end of the last
complete chunk: :meth:`ChunkedWriter.salvage` cuts the file back to it and ends the file
there, which every MCAP reader then reads to that point.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer, Metadata
from mcap.writer import MCAP0_MAGIC, CompressionType, Writer

from birdie.bus.errors import RecordError

#: Message types whose payloads do not compress: recorded in uncompressed chunks.
STORED_TYPES = frozenset({"foxglove.RawImage", "foxglove.CompressedImage"})

#: Bytes of an MCAP Message record besides its payload (opcode, length, channel id,
#: sequence, log time, publish time).
MESSAGE_OVERHEAD = 31

#: The mcap Writer's chunk limit here: never reached, the chunks are closed by this class.
_NEVER = 1 << 62

_COMPRESSION_ATTRIBUTE = "_Writer__compression"


class _UnbufferedFile:
    """The Writer's output stream: each write goes to the OS in full or raises."""

    def __init__(self, path: Path | str) -> None:
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.position = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self.fd, view)
            view = view[written:]
            self.position += written
        return len(data)

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        """Nothing is buffered here."""

    def close(self) -> None:
        os.close(self.fd)


class Salvaged(NamedTuple):
    """What :meth:`ChunkedWriter.salvage` left: the file's size [bytes], the messages in it,
    and whether it ends with a footer (else it stops after its last complete chunk)."""

    size: int
    messages: int
    ended: bool


class ChunkedWriter(Writer):
    """An mcap Writer that closes its chunks at ``chunk_size`` bytes and compresses each one
    unless it is mostly (by bytes) messages of channels marked with :meth:`store_channel`.

    output: the file to write. chunk_size: chunk size [bytes] before a chunk is closed, > 0.
    compression: the compression of every chunk that is not mostly stored messages.
    """

    def __init__(self, output: Path | str, *, chunk_size: int, compression: CompressionType):
        if chunk_size <= 0:
            raise RecordError(f"`chunk_size` must be > 0 bytes, got {chunk_size}")
        self._file = _UnbufferedFile(output)
        super().__init__(self._file, chunk_size=_NEVER, compression=compression)
        if getattr(self, _COMPRESSION_ATTRIBUTE, None) is not compression:
            self._file.close()
            raise RecordError(
                "this mcap version keeps its chunk compression elsewhere; birdie's per-channel "
                "compression needs mcap 1.x with Writer._Writer__compression"
            )
        self._closed = False
        #: Messages added, and those in complete chunks of the file.
        self.messages_added = 0
        self.messages_kept = 0
        #: The file's size after its last complete chunk (or header, or metadata) [bytes].
        self.complete_size = 0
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
        self.messages_added += 1
        size = len(data) + MESSAGE_OVERHEAD
        self._chunk_bytes += size
        if channel_id in self._stored:
            self._stored_bytes += size
        if self._chunk_bytes >= self._chunk_size:
            self.flush()

    def start(self, profile: str = "", library: str = "") -> None:
        """Write the magic and header (see :meth:`mcap.writer.Writer.start`)."""
        super().start(profile=profile, library=library)
        self.complete_size = self._file.position

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a metadata record (see :meth:`mcap.writer.Writer.add_metadata`)."""
        super().add_metadata(name, data)
        self.complete_size = self._file.position

    def flush(self) -> None:
        """End the chunk in progress (with its compression chosen) and flush the stream."""
        self._choose_compression()
        super().flush()
        self._mark_complete()

    def finish(self) -> None:
        """End the last chunk, write the summary (see :meth:`mcap.writer.Writer.finish`) and
        close the file."""
        self._choose_compression()
        super().finish()
        self._mark_complete()
        self._close()

    def salvage(self, metadata: Mapping[str, str] | None = None) -> Salvaged:
        """After a failed write: cut the file back to its last complete chunk and end it there
        (``metadata`` as a ``birdie.record_summary`` record, a data end, a footer without a
        summary section, the magic), then close it. If even that ending does not fit, the
        file stops after the chunk, which readers that stream the file still read."""
        size = self.complete_size
        ending = RecordBuilder()
        if metadata:
            Metadata(name="birdie.record_summary", metadata=dict(metadata)).write(ending)
        DataEnd(data_section_crc=0).write(ending)
        Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(ending)
        tail = ending.end() + MCAP0_MAGIC
        ended = False
        try:
            os.ftruncate(self._file.fd, size)
            if size:
                written = 0
                while written < len(tail):
                    written += os.pwrite(self._file.fd, tail[written:], size + written)
                ended = True
        except OSError:
            os.ftruncate(self._file.fd, size)
        finally:
            self._close()
        return Salvaged(size + len(tail) if ended else size, self.messages_kept, ended)

    def _mark_complete(self) -> None:
        self.complete_size = self._file.position
        self.messages_kept = self.messages_added

    def _close(self) -> None:
        if not self._closed:
            self._closed = True
            self._file.close()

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
