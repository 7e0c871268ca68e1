"""Reading MCAP files written by ``birdie record``, including ones cut short by a crash.

A complete file is read through its summary and index. A file without a summary (the
recorder was SIGKILLed) is read sequentially up to its last complete record, and the
result says it was truncated; a file that is not MCAP at all is a clear error.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Channel, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader

from birdie.bus.errors import ReplayError

MCAP_MAGIC = b"\x89MCAP0\r\n"
#: What the mcap readers raise where a file stops mid-record.
TRUNCATION_ERRORS = (McapError, EOFError, ValueError, struct.error)


@dataclass
class McapContents:
    """What a pass over the file found besides messages."""

    truncated: bool = False
    error: str = ""
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    statistics: Statistics | None = None
    compression: set[str] = field(default_factory=set)


def check_mcap(path: str | Path) -> Path:
    """The path, if it names a readable MCAP file; else raise ReplayError saying why."""
    file = Path(path)
    try:
        with file.open("rb") as handle:
            magic = handle.read(len(MCAP_MAGIC))
    except OSError as exc:
        raise ReplayError(f"cannot read {file}: {exc.strerror}") from exc
    if magic != MCAP_MAGIC:
        raise ReplayError(f"{file} is not an MCAP file (its first bytes are not the MCAP magic)")
    return file


def has_summary(path: Path) -> bool:
    """True when the file ends with a valid footer and summary (it was closed cleanly)."""
    try:
        with path.open("rb") as handle:
            return make_reader(handle).get_summary() is not None
    except (*TRUNCATION_ERRORS, OSError):
        return False


def iter_messages(
    path: str | Path,
    contents: McapContents | None = None,
    select: Callable[[str], bool] | None = None,
) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """Every message in file order (log-time order for a complete file).

    contents: filled in as the pass goes (truncation, metadata, statistics).
    select: only the messages of the keys it accepts (None: all); a complete file is then
    read through its index, so chunks without a selected key are not read.
    """
    file = check_mcap(path)
    info = contents if contents is not None else McapContents()
    if has_summary(file):
        with file.open("rb") as handle:
            reader = make_reader(handle)
            summary = reader.get_summary()
            info.statistics = summary.statistics if summary else None
            info.compression = {
                c.compression or "none" for c in (summary.chunk_indexes if summary else [])
            }
            for record in reader.iter_metadata():
                info.metadata[record.name] = dict(record.metadata)
            if select is None:
                yield from reader.iter_messages(log_time_order=True)
            else:
                channels = summary.channels.values() if summary else ()
                topics = sorted({c.topic for c in channels if select(c.topic)})
                if topics:
                    yield from reader.iter_messages(topics=topics, log_time_order=True)
        return
    info.truncated = True
    with file.open("rb") as handle:
        reader = NonSeekingReader(handle)
        try:
            for item in reader.iter_messages(log_time_order=False):
                if select is None or select(item[1].topic):
                    yield item
        except TRUNCATION_ERRORS as exc:
            info.error = f"{type(exc).__name__}: {exc}"
    info.metadata.update(_metadata_of_truncated(file))


def _metadata_of_truncated(file: Path) -> dict[str, dict[str, str]]:
    found: dict[str, dict[str, str]] = {}
    with file.open("rb") as handle:
        try:
            for record in StreamReader(handle).records:
                if isinstance(record, Metadata):
                    found[record.name] = dict(record.metadata)
        except TRUNCATION_ERRORS:
            pass  # the end of a truncated file: what came before it is kept
    return found
