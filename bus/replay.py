"""``birdie replay``: republish an MCAP file on its original keys with its original timing.

Each message goes out on its channel's key with its original encoding, payload bytes and
birdie attachment (publish time and sequence), paced by absolute deadlines on the
recorded log times scaled by ``--rate`` (0: as fast as possible). A truncated file plays
up to the break and says so.

``--restamp`` plays a log into a graph that runs on this machine's wall clock: messages are
paced on their publish stamps (the recording node's clock, e.g. the rig's sim time), not
on when the recorder got them, and every stamp they carry is moved by one offset onto the
wall clock (:mod:`birdie.bus.restamp`), so at rate 1 a frame goes out when its stamp says
(at other rates the stamps keep their recorded spacing). Per key, a message whose stamp
goes back (or repeats with an old sequence number) is skipped, and so is a frame whose
stamp jumps more than ``max_jump_s`` past its camera's previous one: each is counted, none
is sent twice. ``--report FILE`` writes what was sent, skipped and how late the sends were
against their deadlines (JSON; with ``--restamp`` the frames' lateness: the rig stamps its
latched calibrations and TF with the time it first published them, and a log holds them
again and again at that stamp, so they are always "late").
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import zenoh

from birdie.bus import codec
from birdie.bus.errors import ReplayError
from birdie.bus.mcap_read import McapContents, check_mcap, iter_messages
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node
from birdie.bus.restamp import shift_stamps
from birdie.bus.stats import percentile_summary

#: Message types whose stamp jumps are checked in ``restamp`` mode (camera frames).
FRAME_TYPES = ("foxglove.RawImage", "foxglove.CompressedImage")


@dataclass(frozen=True, kw_only=True)
class ReplayConfig:
    """path: MCAP file; rate: time scale (1 real time, 0 as fast as possible);
    loop: start again at the end; start_s: skip this many seconds from the start;
    keys: key expressions to replay (empty: all); wait_s: wait this long for subscribers.
    restamp: pace on publish stamps and move them onto the wall clock (module docstring).
    max_jump_s: restamp: largest step of a camera's frame stamps [s], > 0.
    report: write the JSON report to this path at the end ("" = none)."""

    path: str
    rate: float = 1.0
    loop: bool = False
    start_s: float = 0.0
    keys: tuple[str, ...] = ()
    wait_s: float = 0.5
    restamp: bool = False
    max_jump_s: float = 1.0
    report: str = ""

    def __post_init__(self) -> None:
        if self.rate < 0:
            raise ReplayError(f"`--rate` must be >= 0 (0: as fast as possible), got {self.rate}")
        if self.start_s < 0:
            raise ReplayError(f"`--start` must be >= 0 s, got {self.start_s}")
        if not self.max_jump_s > 0:
            raise ReplayError(f"`max_jump_s` must be > 0 s, got {self.max_jump_s}")
        if self.restamp and self.loop:
            raise ReplayError("`--restamp` plays a log once: its stamps cannot go back for --loop")
        check_mcap(self.path)
        for expr in self.keys:
            try:
                zenoh.KeyExpr(expr)
            except zenoh.ZError as exc:
                raise ReplayError(f"--keys {expr!r} is not a valid key expression: {exc}") from exc


def wire_encoding(schema, channel) -> str:
    """The Zenoh encoding a recorded channel's messages had."""
    if schema is not None and channel.message_encoding == "protobuf":
        return f"{codec.PROTOBUF_ENCODING};{schema.name}"
    return channel.message_encoding


class Replayer(Node):
    """Publishes the file's messages; counts what it sent, skipped, and how late."""

    def __init__(self, config: ReplayConfig) -> None:
        self.config = config
        self.sent = 0
        self.sent_per_key: Counter[str] = Counter()
        self.skipped: Counter[str] = Counter()
        self.lateness_ns: list[int] = []
        self.offset_ns = 0
        self.contents = McapContents()
        self._filters = [zenoh.KeyExpr(k) for k in config.keys]
        self._publishers: dict[tuple[str, str], zenoh.Publisher] = {}
        self._last: dict[str, tuple[int, int]] = {}

    def configure(self, runtime: NodeRuntime) -> None:
        self.session = runtime.session
        runtime.add_counters(lambda: {"sent": self.sent, "skipped": sum(self.skipped.values())})

    def _selected(self, key: str) -> bool:
        return not self._filters or any(f.intersects(zenoh.KeyExpr(key)) for f in self._filters)

    def _publisher(self, key: str, encoding: str) -> zenoh.Publisher:
        pub = self._publishers.get((key, encoding))
        if pub is None:
            pub = self.session.declare_publisher(
                key,
                encoding=zenoh.Encoding(encoding),
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            self._publishers[(key, encoding)] = pub
        return pub

    def _in_order(self, key: str, type_name: str, message) -> bool:
        """Restamp: whether the message's stamp moves its key forward (else it is counted)."""
        stamp, seq = message.publish_time, message.sequence
        last = self._last.get(key)
        if last is not None:
            if stamp < last[0] or (stamp == last[0] and seq <= last[1]):
                self.skipped["out_of_order"] += 1
                return False
            if type_name in FRAME_TYPES and stamp - last[0] > self.config.max_jump_s * 1e9:
                self.skipped["stamp_jumps"] += 1
                return False
        self._last[key] = (stamp, seq)
        return True

    def play_once(self, runtime: NodeRuntime) -> int:
        """One pass over the file; return the number of messages sent."""
        sent = 0
        first: int | None = None
        start_wall = 0
        skip_ns = int(self.config.start_s * 1e9)
        restamp, rate = self.config.restamp, self.config.rate
        self.contents = McapContents()
        select = self._selected if restamp else None
        for schema, channel, message in iter_messages(self.config.path, self.contents, select):
            if runtime.stopping.is_set():
                break
            key = channel.topic
            stamp = message.publish_time if restamp else message.log_time
            if first is None:
                first, start_wall = stamp, time.perf_counter_ns()
                if restamp:
                    self.offset_ns = time.time_ns() - first - skip_ns
            offset = stamp - first - skip_ns
            type_name = schema.name if schema is not None else ""
            if offset < 0 or not self._selected(key):
                continue
            if restamp and not self._in_order(key, type_name, message):
                continue
            if rate > 0:
                deadline = start_wall + round(offset / rate)
                delay = (deadline - time.perf_counter_ns()) / 1e9
                if delay > 0 and runtime.stopping.wait(delay):
                    break
            data, publish_time = message.data, message.publish_time
            if restamp:
                data = shift_stamps(type_name, data, self.offset_ns)
                publish_time += self.offset_ns
            if rate > 0 and (type_name in FRAME_TYPES or not restamp):
                self.lateness_ns.append(time.perf_counter_ns() - deadline)
            self._publisher(key, wire_encoding(schema, channel)).put(
                data, attachment=codec.pack_attachment(publish_time, message.sequence)
            )
            self.sent_per_key[key] += 1
            sent += 1
        self.sent += sent
        return sent

    def report(self) -> dict:
        """What the replay did: messages sent (per key), skipped (per reason), the
        re-stamping offset [ns], the sends' lateness behind their deadlines [µs] (frames
        only when re-stamping: see the module docstring)."""
        return {
            "file": str(self.config.path),
            "rate": self.config.rate,
            "restamp": self.config.restamp,
            "offset_ns": self.offset_ns,
            "sent": self.sent,
            "sent_per_key": dict(sorted(self.sent_per_key.items())),
            "skipped": dict(sorted(self.skipped.items())),
            "truncated": self.contents.truncated,
            "truncation_error": self.contents.error,
            "lateness_us": percentile_summary(
                [n / 1e3 for n in self.lateness_ns], (50, 99), maximum=True, digits=1
            ),
        }

    def run(self, runtime: NodeRuntime) -> None:
        runtime.wait(self.config.wait_s)
        while not runtime.stopping.is_set():
            sent = self.play_once(runtime)
            note = (
                f" (file truncated: played up to the break; {self.contents.error})"
                if self.contents.truncated
                else ""
            )
            print(
                f"replay: sent {sent} messages from {self.config.path}{note}",
                file=sys.stderr,
                flush=True,
            )
            if not self.config.loop or sent == 0:
                break
        if self.config.report:
            Path(self.config.report).write_text(json.dumps(self.report(), indent=2) + "\n")
        runtime.wait(0.2)

    def shutdown(self, runtime: NodeRuntime) -> None:
        for pub in self._publishers.values():
            pub.undeclare()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", help="MCAP file to replay")
    parser.add_argument(
        "--rate", type=float, default=1.0, help="time scale; 0 = as fast as possible"
    )
    parser.add_argument("--loop", action="store_true", help="play again from the start at the end")
    parser.add_argument(
        "--start", type=float, default=0.0, metavar="S", help="skip the first S seconds"
    )
    parser.add_argument(
        "--keys", nargs="+", default=[], metavar="K", help="replay only these key expressions"
    )
    parser.add_argument(
        "--wait", type=float, default=0.5, metavar="S", help="wait for subscribers before playing"
    )
    parser.add_argument(
        "--restamp",
        action="store_true",
        help="pace on publish stamps and move every stamp onto the wall clock",
    )
    parser.add_argument(
        "--max-jump", type=float, default=1.0, metavar="S", help="--restamp: largest frame step"
    )
    parser.add_argument("--report", default="", metavar="FILE", help="write a JSON report here")
    add_node_arguments(parser, "replay")


def run(args: argparse.Namespace) -> int:
    config = ReplayConfig(
        path=args.file,
        rate=args.rate,
        loop=args.loop,
        start_s=args.start,
        keys=tuple(args.keys),
        wait_s=args.wait,
        restamp=args.restamp,
        max_jump_s=args.max_jump,
        report=args.report,
    )
    return run_node(Replayer(config), node_options_from_args(args))
