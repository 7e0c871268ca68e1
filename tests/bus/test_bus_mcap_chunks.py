"""Per-channel chunk compression of the recorder's MCAP writer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType

from birdie.bus import codec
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
