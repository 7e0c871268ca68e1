"""``birdie record``: bus traffic to MCAP, one channel per key, nothing dropped silently.

Each key becomes one MCAP channel. A payload whose encoding names a protobuf type birdie
knows gets that type's schema (a FileDescriptorSet) and message encoding ``protobuf``; any
other payload is still written, schema-less, with its Zenoh encoding as the message
encoding, and reported. ``publish_time`` and ``sequence`` come from birdie's attachment,
``log_time`` is the recorder's receive time. The recorder subscribes through Zenoh FIFO
channels: when the writer falls behind, the channel fills and reliable publishers are held
back rather than samples being lost. Per-key sequence gaps (drops upstream, e.g. by
``CongestionControl.DROP`` publishers) are counted and reported. The file is flushed about
once a second, so a SIGKILLed recorder leaves a file readable up to its last chunk.
The MCAP writing runs on its own thread (:mod:`birdie.bus.record_thread`), overlapped
with receiving.

A write that fails (a full disk, a file-size limit: the recorder ignores ``SIGXFSZ`` so that
``ulimit -f`` is a write error, not a kill mid-chunk) stops the recording: the file is cut
back to its last complete chunk and ended there, readable by any MCAP reader, and the
recorder exits 1 with one line saying what the file holds and how many received messages
it lost.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import zenoh
from mcap.writer import CompressionType

from birdie.bus import codec, keys
from birdie.bus.errors import RecordError
from birdie.bus.mcap_chunks import STORED_TYPES, ChunkedWriter, Salvaged
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node
from birdie.bus.provenance import provenance
from birdie.bus.pubsub import KeyCounters
from birdie.bus.record_thread import Sample, WriterThread

#: Payload bytes the receive loop gathers before handing a batch to the writer thread.
BATCH_BYTES = 8 << 20

COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}


@dataclass(frozen=True, kw_only=True)
class RecordConfig:
    """What to record and how.

    output: the MCAP path (with splitting: ``stem_000.mcap``, ``stem_001.mcap``, ...).
    keyexprs: key expressions to subscribe.
    compression: chunk compression, "lz4" (default), "zstd" (smaller, slower) or "none".
        Chunks mostly of image messages (:data:`~birdie.bus.mcap_chunks.STORED_TYPES`) are
        stored uncompressed whatever this says: camera noise does not compress, and trying
        was the recorder's bottleneck (:mod:`birdie.bus.mcap_chunks`).
    chunk_size: chunk size [bytes] before a chunk is closed (1 MiB, the mcap library's
        default: its chunk buffer grows by copying, so each camera frame added to a large
        chunk copies the whole chunk again).
    flush_s: flush interval [s] (a crash loses at most this much).
    split_size: start a new file past this many bytes (0: never).
    split_duration_s: start a new file after this many seconds (0: never).
    metadata: extra provenance (launch file, node parameters, seeds) as strings.
    queue: samples buffered per key expression before publishers are held back (bounds
        memory: 10,000 camera frames are 3 GB).
    """

    output: Path
    keyexprs: tuple[str, ...] = (keys.ALL,)
    compression: str = "lz4"
    chunk_size: int = 1 << 20
    flush_s: float = 1.0
    split_size: int = 0
    split_duration_s: float = 0.0
    metadata: dict[str, str] = field(default_factory=dict)
    queue: int = 10_000

    def __post_init__(self) -> None:
        if self.compression not in COMPRESSION:
            raise RecordError(
                f"`compression` must be one of {sorted(COMPRESSION)}, got {self.compression!r}"
            )
        if self.chunk_size <= 0 or self.flush_s <= 0:
            raise RecordError("`chunk_size` and `flush_s` must be > 0")
        if self.split_size < 0 or self.split_duration_s < 0:
            raise RecordError(
                "`split_size` and `split_duration_s` must be >= 0 (0 disables splitting)"
            )
        if self.queue < 1:
            raise RecordError(f"`queue` must be >= 1 sample, got {self.queue}")
        if not self.keyexprs:
            raise RecordError("give at least one key expression to record")
        for expr in self.keyexprs:
            try:
                zenoh.KeyExpr(expr)
            except zenoh.ZError as exc:
                raise RecordError(f"{expr!r} is not a valid key expression: {exc}") from exc

    @property
    def splitting(self) -> bool:
        """True when the recording may span several files."""
        return self.split_size > 0 or self.split_duration_s > 0


def file_path(config: RecordConfig, index: int) -> Path:
    """The path of the recording's file number ``index`` (the output itself unless split)."""
    out = config.output
    if not config.splitting:
        return out
    return out.with_name(f"{out.stem}_{index:03d}{out.suffix or '.mcap'}")


def check_writable(path: Path) -> None:
    """Check that ``path`` can be written (creating its directory if need be; a file that
    was not there is not left behind); RecordError saying why it cannot be."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        existed = path.exists()
        with path.open("ab"):
            pass
        if not existed:
            path.unlink()
    except OSError as exc:
        raise RecordError(f"cannot write {path}: {exc.strerror}") from exc


class McapSink:
    """Writes raw samples to MCAP files, registering schemas and channels on first sight."""

    def __init__(self, config: RecordConfig) -> None:
        self.config = config
        self.files: list[Path] = []
        self.written = 0
        #: Chunks written compressed and stored uncompressed, over every file finished.
        self.chunks = {"compressed": 0, "stored": 0}
        self.unknown_types: dict[str, str] = {}
        self._writer: ChunkedWriter | None = None
        self._kept_in_finished_files = 0
        self._opened_at = 0.0
        self._last_flush = 0.0
        self._channels: dict[tuple[str, str], int] = {}
        self._schemas: dict[str, int] = {}
        check_writable(file_path(config, 0))
        self._open()

    def _open(self) -> None:
        self._writer = None
        path = file_path(self.config, len(self.files))
        check_writable(path)
        self._writer = ChunkedWriter(
            path,
            chunk_size=self.config.chunk_size,
            compression=COMPRESSION[self.config.compression],
        )
        self._writer.start(profile="", library=f"birdie-record {provenance()['birdie_version']}")
        meta = {
            **provenance(),
            **self.config.metadata,
            "compression": self.config.compression,
            "keyexprs": ",".join(self.config.keyexprs),
            "file_index": str(len(self.files)),
        }
        self._writer.add_metadata("birdie.provenance", meta)
        self._channels.clear()
        self._schemas.clear()
        self.files.append(path)
        self._opened_at = self._last_flush = time.monotonic()

    def _channel(self, key: str, encoding: str) -> int:
        channel = self._channels.get((key, encoding))
        if channel is not None:
            return channel
        message_type = codec.type_from_encoding(encoding)
        if message_type is None:
            self.unknown_types.setdefault(key, encoding)
            channel = self._writer.register_channel(key, encoding or "application/octet-stream", 0)
        else:
            name = codec.type_name(message_type)
            schema = self._schemas.get(name)
            if schema is None:
                schema = self._schemas[name] = self._writer.register_schema(
                    name, "protobuf", codec.file_descriptor_set(message_type)
                )
            channel = self._writer.register_channel(key, "protobuf", schema)
            if name in STORED_TYPES:
                self._writer.store_channel(channel)
        self._channels[(key, encoding)] = channel
        return channel

    def write(
        self, key: str, encoding: str, payload: bytes, log_ns: int, stamp: codec.Stamp | None
    ) -> None:
        """Write one sample (publish time and sequence from its stamp, else log time and 0)."""
        channel = self._channel(key, encoding)
        publish, seq = (stamp.stamp_ns, stamp.seq) if stamp is not None else (log_ns, 0)
        self._writer.add_message(channel, log_ns, payload, max(0, publish), seq & 0xFFFFFFFF)
        self.written += 1

    def tick(self) -> None:
        """Flush about once per flush interval and split when a limit is reached."""
        now = time.monotonic()
        if now - self._last_flush >= self.config.flush_s:
            self._writer.flush()
            self._last_flush = now
            if self._should_split(now):
                self._finish()
                self._open()

    def _should_split(self, now: float) -> bool:
        if self.config.split_duration_s and now - self._opened_at >= self.config.split_duration_s:
            return True
        return (
            bool(self.config.split_size) and self.files[-1].stat().st_size >= self.config.split_size
        )

    def close(self, summary: dict[str, str] | None = None) -> None:
        """Write the summary metadata and finish the current file."""
        if self._writer is not None:
            if summary:
                self._writer.add_metadata("birdie.record_summary", summary)
            self._finish()
            self._writer = None

    def _finish(self) -> None:
        self._writer.finish()
        self._kept_in_finished_files += self._writer.messages_kept
        self.chunks["compressed"] += self._writer.compressed_chunks
        self.chunks["stored"] += self._writer.stored_chunks

    def salvage(self, summary: dict[str, str]) -> Salvaged | None:
        """After a failed write: end the current file at its last complete chunk (with
        ``summary`` in it, see :meth:`ChunkedWriter.salvage`); None when no file was open.
        :attr:`kept` then counts the messages the files hold."""
        if self._writer is None:
            return None
        salvaged = self._writer.salvage(summary)
        self._kept_in_finished_files += salvaged.messages
        self._writer = None
        return salvaged

    @property
    def kept(self) -> int:
        """Messages in complete chunks, over every file."""
        current = self._writer.messages_kept if self._writer is not None else 0
        return self._kept_in_finished_files + current


class Recorder(Node):
    """Subscribes key expressions and writes every sample to MCAP."""

    def __init__(self, config: RecordConfig) -> None:
        self.config = config
        self.received = 0
        self.per_key: dict[str, KeyCounters] = {}

    def configure(self, runtime: NodeRuntime) -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        self.sink = McapSink(self.config)
        self.writer = WriterThread(self.sink)
        session = runtime.session
        self._handlers = [
            runtime.close_later(
                session.declare_subscriber(expr, zenoh.handlers.FifoChannel(self.config.queue))
            )
            for expr in self.config.keyexprs
        ]
        runtime.add_counters(lambda: {"received": self.received, "written": self.sink.written})

    def _drain(self, subscriber: zenoh.Subscriber, budget: int) -> int:
        """Take up to ``budget`` samples (and about BATCH_BYTES of payload) from one
        subscription and hand them to the writer; returns how many."""
        batch: list[Sample] = []
        size = 0
        while len(batch) < budget and size < BATCH_BYTES:
            sample = subscriber.try_recv()
            if sample is None:
                break
            key = str(sample.key_expr)
            attachment = sample.attachment
            stamp = codec.unpack_attachment(
                attachment.to_bytes() if attachment is not None else None
            )
            counters = self.per_key.get(key)
            if counters is None:
                counters = self.per_key[key] = KeyCounters()
            counters.received += 1
            if stamp is not None:
                counters.note_seq(stamp.seq)
            payload = sample.payload.to_bytes()
            size += len(payload)
            batch.append((key, str(sample.encoding), payload, time.time_ns(), stamp))
        if batch:
            self.writer.put(batch)
        self.received += len(batch)
        return len(batch)

    def run(self, runtime: NodeRuntime) -> None:
        try:
            while not runtime.stopping.is_set() and self.writer.error is None:
                got = sum(self._drain(sub, 10_000) for sub in self._handlers)
                if not got:
                    time.sleep(0.0005)
            # What arrived before the stop request is still written.
            while self.writer.error is None and sum(
                self._drain(sub, 10_000) for sub in self._handlers
            ):
                pass
        except RecordError:
            if self.writer.error is None:
                raise
            # The writer failed: shutdown ends the file and reports.

    def _stop_on_write_error(self, error: BaseException) -> None:
        """End the file at its last complete chunk and raise the one line that says so."""
        kept = self.sink.kept
        lost = self.received - kept
        summary = self.summary() | {"kept": str(kept), "stopped_by": str(error)}
        salvaged = self.sink.salvage(summary)
        reason = error.strerror if isinstance(error, OSError) and error.strerror else error
        if salvaged is None:
            held = "no file was open"
        elif salvaged.ended:
            held = f"{salvaged.size} bytes, ended after its last complete chunk"
        else:
            held = f"{salvaged.size} bytes up to its last complete chunk, no room for a footer"
        raise RecordError(
            f"recording stopped: cannot write {self.sink.files[-1]}: {reason}; kept {kept} "
            f"messages ({held}), lost {lost} received after that"
        ) from error

    def summary(self) -> dict[str, str]:
        """Counts for the file's metadata and the exit report."""
        gaps = {k: c.seq_gaps for k, c in self.per_key.items() if c.seq_gaps}
        return {
            "received": str(self.received),
            "written": str(self.sink.written),
            "keys": str(len(self.per_key)),
            "seq_gaps": json.dumps(gaps, sort_keys=True),
            "schemaless": json.dumps(self.sink.unknown_types, sort_keys=True),
        }

    def shutdown(self, runtime: NodeRuntime) -> None:
        try:
            self.writer.close()
            summary = self.summary()
            self.sink.close(summary)
        except (RecordError, OSError) as exc:
            self._stop_on_write_error(self.writer.error or exc)
        files = ", ".join(str(p) for p in self.sink.files)
        chunks = self.sink.chunks
        print(
            f"record: received {summary['received']}, written {summary['written']} on "
            f"{summary['keys']} keys to {files} ({chunks['compressed']} chunks "
            f"{self.config.compression}, {chunks['stored']} image chunks stored)",
            file=sys.stderr,
            flush=True,
        )
        gaps = json.loads(summary["seq_gaps"])
        if gaps:
            print(
                f"record: sequence gaps upstream (dropped before the recorder): {gaps}",
                file=sys.stderr,
            )
        if self.sink.unknown_types:
            print(
                f"record: recorded schema-less (type unknown to birdie): {self.sink.unknown_types}",
                file=sys.stderr,
            )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "keyexprs", nargs="*", default=[keys.ALL], help=f"key expressions (default {keys.ALL})"
    )
    parser.add_argument("-o", "--output", required=True, help="output MCAP file")
    parser.add_argument("--compression", default="lz4", choices=sorted(COMPRESSION))
    parser.add_argument(
        "--chunk-size", type=float, default=1.0, metavar="MiB", help="MCAP chunk size [MiB]"
    )
    parser.add_argument(
        "--split-size", type=float, default=0, metavar="MB", help="new file past this size [MB]"
    )
    parser.add_argument(
        "--split-duration", type=float, default=0, metavar="S", help="new file every S seconds"
    )
    parser.add_argument(
        "--queue", type=int, default=10_000, help="samples buffered per key expression"
    )
    parser.add_argument(
        "--metadata",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="provenance to store (repeatable)",
    )
    add_node_arguments(parser, "recorder")


def config_from_args(args: argparse.Namespace) -> RecordConfig:
    """RecordConfig from the command line."""
    metadata: dict[str, str] = {}
    for item in args.metadata:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise RecordError(f"--metadata takes KEY=VALUE, got {item!r}")
        metadata[key] = value
    if launch_file := os.environ.get("BIRDIE_LAUNCH_FILE"):
        metadata.setdefault("launch_file", launch_file)
    return RecordConfig(
        output=Path(args.output),
        keyexprs=tuple(args.keyexprs or [keys.ALL]),
        compression=args.compression,
        chunk_size=max(1, int(args.chunk_size * (1 << 20))),
        split_size=int(args.split_size * 1e6),
        split_duration_s=float(args.split_duration),
        metadata=metadata,
        queue=args.queue,
    )


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    # Before the session opens: an unwritable output is refused whether or not the bus is up.
    check_writable(file_path(config, 0))
    return run_node(Recorder(config), node_options_from_args(args))
