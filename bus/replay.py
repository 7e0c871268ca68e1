"""``birdie replay``: republish an MCAP file on its original keys with its original timing.

Each message goes out on its channel's key with its original encoding, payload bytes and
birdie attachment (publish time and sequence), paced by absolute deadlines on the
recorded log times scaled by ``--rate`` (0: as fast as possible). A truncated file plays
up to the break and says so.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass

import zenoh

from birdie.bus import codec
from birdie.bus.errors import ReplayError
from birdie.bus.mcap_read import McapContents, check_mcap, iter_messages
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node


@dataclass(frozen=True, kw_only=True)
class ReplayConfig:
    """path: MCAP file; rate: time scale (1 real time, 0 as fast as possible);
    loop: start again at the end; start_s: skip this many seconds from the start;
    keys: key expressions to replay (empty: all); wait_s: wait this long for subscribers."""

    path: str
    rate: float = 1.0
    loop: bool = False
    start_s: float = 0.0
    keys: tuple[str, ...] = ()
    wait_s: float = 0.5

    def __post_init__(self) -> None:
        if self.rate < 0:
            raise ReplayError(f"`--rate` must be >= 0 (0: as fast as possible), got {self.rate}")
        if self.start_s < 0:
            raise ReplayError(f"`--start` must be >= 0 s, got {self.start_s}")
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
    """Publishes the file's messages; counts what it sent."""

    def __init__(self, config: ReplayConfig) -> None:
        self.config = config
        self.sent = 0
        self.contents = McapContents()
        self._filters = [zenoh.KeyExpr(k) for k in config.keys]
        self._publishers: dict[tuple[str, str], zenoh.Publisher] = {}

    def configure(self, runtime: NodeRuntime) -> None:
        self.session = runtime.session
        runtime.add_counters(lambda: {"sent": self.sent})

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

    def play_once(self, runtime: NodeRuntime) -> int:
        """One pass over the file; return the number of messages sent."""
        sent = 0
        first_log: int | None = None
        start_wall = time.perf_counter()
        skip_ns = int(self.config.start_s * 1e9)
        self.contents = McapContents()
        for schema, channel, message in iter_messages(self.config.path, self.contents):
            if runtime.stopping.is_set():
                break
            if first_log is None:
                first_log = message.log_time
            offset = message.log_time - first_log - skip_ns
            if offset < 0 or not self._selected(channel.topic):
                continue
            if self.config.rate > 0:
                deadline = start_wall + offset / 1e9 / self.config.rate
                delay = deadline - time.perf_counter()
                if delay > 0 and runtime.stopping.wait(delay):
                    break
            self._publisher(channel.topic, wire_encoding(schema, channel)).put(
                message.data,
                attachment=codec.pack_attachment(message.publish_time, message.sequence),
            )
            sent += 1
        self.sent += sent
        return sent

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
    add_node_arguments(parser, "replay")


def run(args: argparse.Namespace) -> int:
    config = ReplayConfig(
        path=args.file,
        rate=args.rate,
        loop=args.loop,
        start_s=args.start,
        keys=tuple(args.keys),
        wait_s=args.wait,
    )
    return run_node(Replayer(config), node_options_from_args(args))
