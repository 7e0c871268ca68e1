"""Per-channel chunk compression of the recorder's MCAP writer."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType

from birdie.bus import codec, mcap_chunks
from birdie.bus.errors import RecordError
from birdie.bus.joint_states import to_joint_states
from birdie.bus.mcap_chunks import ChunkedWriter
from birdie.bus.record import McapSink, RecordConfig


def _image(rng: np.random.Generator) -> bytes:
    noise = rng.normal(90, 6, (480, 640)).clip(0, 255).astype(np.uint8)
    return RawImage(
        width=640, height=480, encoding="mono8", step=640, data=noise.tobytes()
    ).SerializeToString()


def _chunks(path: Path) -> list[Chunk]:
    with path.open("rb") as stream:
        return [r for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk)]


def test_image_chunks_are_stored_and_the_rest_compressed(tmp_path: Path) -> None:
    """A recording of camera frames and joint states: chunks that are mostly frames are
    written uncompressed, joint-state chunks with lz4, and the official reader returns every
    message, byte for byte, in order."""
    rng = np.random.default_rng(0)
    sink = McapSink(RecordConfig(output=tmp_path / "mix.mcap", compression="lz4"))
    image_enc = codec.encoding_for(RawImage)
    joints_enc = codec.encoding_for(JointStates)
    written: list[tuple[str, bytes]] = []
    for i in range(12):
        payload = _image(rng)
        sink.write("birdie/camera/0/image", image_enc, payload, 1000 + i, None)
        written.append(("birdie/camera/0/image", payload))
    for i in range(40_000):
        payload = to_joint_states(i, np.full(7, i * 1e-3), np.zeros(7)).SerializeToString()
        sink.write("birdie/wam/joint_states", joints_enc, payload, 2000 + i, None)
        written.append(("birdie/wam/joint_states", payload))
    sink.close()
    chunks = _chunks(tmp_path / "mix.mcap")
    compressions = [c.compression for c in chunks]
    assert compressions.count("") >= 3, compressions  # 12 frames of 307 kB in 1 MiB chunks
    assert "lz4" in compressions, compressions
    for chunk in chunks:
        if chunk.compression == "lz4":
            assert len(chunk.data) < 0.5 * chunk.uncompressed_size  # joint states compress
    with (tmp_path / "mix.mcap").open("rb") as stream:
        read = [(ch.topic, msg.data) for _, ch, msg in make_reader(stream).iter_messages()]
    assert read == written


def test_chunks_close_at_the_configured_size(tmp_path: Path) -> None:
    """With a 64 KiB chunk size, every chunk but the last holds 64–65 KiB of messages."""
    writer = ChunkedWriter(
        tmp_path / "c.mcap", chunk_size=64 << 10, compression=CompressionType.LZ4
    )
    writer.start()
    channel = writer.register_channel("k", "application/octet-stream", 0)
    for i in range(100):
        writer.add_message(channel, i, bytes(1000), i, i)
    writer.finish()
    sizes = [c.uncompressed_size for c in _chunks(tmp_path / "c.mcap")]
    assert len(sizes) == 2
    assert 64 << 10 <= sizes[0] <= (64 << 10) + 1100
    assert writer.compressed_chunks == 2 and writer.stored_chunks == 0


def test_bad_chunk_size_is_refused(tmp_path: Path) -> None:
    """A chunk size of 0 bytes is refused with the field named."""
    with pytest.raises(RecordError, match="chunk_size"):
        ChunkedWriter(tmp_path / "x.mcap", chunk_size=0, compression=CompressionType.LZ4)


def test_an_mcap_without_the_private_compression_attribute_fails_loudly(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """If a new mcap keeps its chunk compression under another name, the writer refuses to
    start (rather than compressing every chunk, or none, without a word)."""
    import birdie.bus.mcap_chunks as mcap_chunks

    monkeypatch.setattr(mcap_chunks, "_COMPRESSION_ATTRIBUTE", "_Writer__gone")
    with pytest.raises(RecordError, match="keeps its chunk compression elsewhere"):
        ChunkedWriter(tmp_path / "x.mcap", chunk_size=1024, compression=CompressionType.LZ4)


class _FullDisk:
    """``os`` as the writer sees it, on a disk with ``budget`` bytes left: writes take what
    fits (a short write), then fail with ENOSPC; ``pwrite`` fails too unless
    ``room_for_ending``. Everything else is the real ``os``."""

    def __init__(self, budget: int, *, room_for_ending: bool) -> None:
        self.left = budget
        self.room_for_ending = room_for_ending

    def __getattr__(self, name: str) -> object:
        return getattr(os, name)

    def write(self, fd: int, data: memoryview) -> int:
        if self.left <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        taken = min(len(data), self.left)
        self.left -= taken
        return os.write(fd, data[:taken])

    def pwrite(self, fd: int, data: bytes, offset: int) -> int:
        if not self.room_for_ending:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return os.pwrite(fd, data, offset)


def _write_until_full(path: Path, n_chunks: int) -> ChunkedWriter:
    """Chunks of 10 messages of 300 bytes each until a write fails; returns the writer."""
    writer = ChunkedWriter(path, chunk_size=10 * 300, compression=CompressionType.NONE)
    writer.start()
    schema = writer.register_schema(
        "foxglove.JointStates", "protobuf", codec.file_descriptor_set(JointStates)
    )
    channel = writer.register_channel("birdie/test/joints", "protobuf", schema)
    payload = b"\x00" * (300 - 31)
    with pytest.raises(OSError, match="No space left"):
        for i in range(10 * n_chunks):
            writer.add_message(channel, i, payload, i, i)
    return writer


def test_a_full_disk_leaves_a_file_ending_after_its_last_complete_chunk(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A write that fails part-way through a chunk: salvage cuts the file back to the chunk
    before and ends it with the summary metadata and a footer; the official reader reads
    exactly the messages of the complete chunks, in order, and the metadata."""
    path = tmp_path / "full.mcap"
    monkeypatch.setattr(mcap_chunks, "os", _FullDisk(3 * 3300 + 1500, room_for_ending=True))
    writer = _write_until_full(path, n_chunks=10)
    assert writer.messages_added % 10 == 0 and writer.messages_added < 100
    assert writer.messages_kept == writer.messages_added - 10
    salvaged = writer.salvage({"stopped_by": "disk full"})
    assert salvaged.ended and salvaged.messages == writer.messages_kept
    assert path.stat().st_size == salvaged.size
    with path.open("rb") as stream:
        reader = make_reader(stream)
        sequences = [m.sequence for _, _, m in reader.iter_messages()]
    with path.open("rb") as stream:
        metadata = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert sequences == list(range(salvaged.messages)) and salvaged.messages >= 20
    assert metadata["birdie.record_summary"] == {"stopped_by": "disk full"}


def test_with_no_room_for_the_footer_the_file_stops_after_its_last_complete_chunk(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """When even the ending does not fit, the file is cut at its last complete chunk:
    the official streaming reader reads every message of it, then reports the end of the
    file, and nothing of the chunk that failed."""
    path = tmp_path / "full.mcap"
    monkeypatch.setattr(mcap_chunks, "os", _FullDisk(2 * 3300 + 100, room_for_ending=False))
    writer = _write_until_full(path, n_chunks=10)
    salvaged = writer.salvage({"stopped_by": "disk full"})
    assert not salvaged.ended and salvaged.messages == writer.messages_added - 10 >= 10
    assert path.stat().st_size == salvaged.size
    sequences = []
    with path.open("rb") as stream, pytest.raises(EndOfFile):
        for record in StreamReader(stream).records:
            if isinstance(record, Message):
                sequences.append(record.sequence)
    assert sequences == list(range(salvaged.messages))
