"""``birdie info FILE.mcap``: channels, types, counts, duration, rates, gaps and provenance."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field

from birdie.bus.mcap_read import McapContents, iter_messages


@dataclass
class ChannelSummary:
    """One channel (key) of a file."""

    key: str
    type: str
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0
    seq_gaps: int = 0
    bytes: int = 0
    _last_seq: int = field(default=-1, repr=False)

    @property
    def rate_hz(self) -> float:
        """Mean message rate over the channel's own span."""
        span = (self.last_ns - self.first_ns) / 1e9
        return (self.count - 1) / span if self.count > 1 and span > 0 else 0.0


@dataclass
class FileSummary:
    """Everything ``birdie info`` reports."""

    path: str
    messages: int
    duration_s: float
    truncated: bool
    error: str
    compression: list[str]
    channels: list[ChannelSummary]
    metadata: dict[str, dict[str, str]]


def summarize(path: str) -> FileSummary:
    """Read the whole file once and summarise it (works on truncated files)."""
    contents = McapContents()
    channels: dict[int, ChannelSummary] = {}
    total = 0
    first = last = None
    for schema, channel, message in iter_messages(path, contents):
        summary = channels.get(channel.id)
        if summary is None:
            kind = (
                schema.name if schema is not None else f"(schema-less) {channel.message_encoding}"
            )
            summary = channels[channel.id] = ChannelSummary(
                channel.topic, kind, first_ns=message.log_time
            )
        summary.count += 1
        summary.last_ns = message.log_time
        summary.bytes += len(message.data)
        if summary._last_seq >= 0 and message.sequence > summary._last_seq + 1:
            summary.seq_gaps += message.sequence - summary._last_seq - 1
        summary._last_seq = message.sequence
        total += 1
        first = message.log_time if first is None else min(first, message.log_time)
        last = message.log_time if last is None else max(last, message.log_time)
    duration = (last - first) / 1e9 if total else 0.0
    return FileSummary(
        path=path,
        messages=total,
        duration_s=duration,
        truncated=contents.truncated,
        error=contents.error,
        compression=sorted(contents.compression),
        channels=sorted(channels.values(), key=lambda c: c.key),
        metadata=contents.metadata,
    )


def format_summary(s: FileSummary) -> str:
    """Human-readable text of a summary."""
    lines = [
        f"file:        {s.path}",
        f"messages:    {s.messages}",
        f"duration:    {s.duration_s:.3f} s",
        f"compression: {', '.join(s.compression) or 'unknown (no summary)'}",
    ]
    if s.truncated:
        lines.append(
            f"truncated:   yes, read up to the last complete record ({s.error or 'no footer'})"
        )
    lines.append("channels:")
    width = max((len(c.key) for c in s.channels), default=10)
    for c in s.channels:
        lines.append(
            f"  {c.key:<{width}}  {c.type:<28} {c.count:>8} msgs  {c.rate_hz:>8.1f} Hz  gaps {c.seq_gaps}"
        )
    for name, data in sorted(s.metadata.items()):
        lines.append(f"metadata {name}:")
        lines.extend(f"  {k}: {v}" for k, v in sorted(data.items()))
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="MCAP file")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")


def run(args: argparse.Namespace) -> int:
    summary = summarize(args.file)
    if args.json:
        data = asdict(summary)
        for channel, c in zip(data["channels"], summary.channels, strict=True):
            channel.pop("_last_seq")
            channel["rate_hz"] = c.rate_hz
        print(json.dumps(data, indent=2))
    else:
        print(format_summary(summary))
    return 0
