"""``birdie topic list|echo|hz``: introspection of a live graph, as ``ros2 topic`` gives.

list: keys seen during a short listen, with their type and rate.
echo KEY: decoded messages (protobuf text, or JSON with ``--json``) with stamp and seq.
hz KEY: message rate, mean period and jitter over a sliding window.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from collections import defaultdict, deque

import numpy as np
import zenoh
from google.protobuf import json_format, text_format
from google.protobuf.message import DecodeError as ProtobufDecodeError

from birdie.bus import codec, keys
from birdie.bus.errors import BusError
from birdie.bus.session import SessionOptions, add_session_arguments, open_session


def _describe(sample: zenoh.Sample) -> str:
    encoding = str(sample.encoding)
    message_type = codec.type_from_encoding(encoding)
    return codec.type_name(message_type) if message_type else encoding


def topic_list(
    session: zenoh.Session, keyexpr: str, listen_s: float
) -> list[tuple[str, str, int, float]]:
    """(key, type, count, rate Hz) for every key heard within ``listen_s`` seconds."""
    seen: dict[str, list] = {}
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        with lock:
            entry = seen.setdefault(key, [_describe(sample), 0, time.monotonic(), 0.0])
            entry[1] += 1
            entry[3] = time.monotonic()

    sub = session.declare_subscriber(keyexpr, on_sample)
    time.sleep(listen_s)
    sub.undeclare()
    rows = []
    with lock:
        for key, (kind, count, first, last) in sorted(seen.items()):
            rate = (count - 1) / (last - first) if count > 1 and last > first else 0.0
            rows.append((key, kind, count, rate))
    return rows


def format_sample(sample: zenoh.Sample, as_json: bool) -> str:
    """One echoed message: header line and decoded body."""
    encoding = str(sample.encoding)
    stamp = codec.unpack_attachment(sample.attachment.to_bytes() if sample.attachment else None)
    header = f"--- {sample.key_expr} [{encoding}]"
    if stamp is not None:
        header += f" stamp_ns={stamp.stamp_ns} seq={stamp.seq}"
    message_type = codec.type_from_encoding(encoding)
    payload = sample.payload.to_bytes()
    if message_type is None:
        return f"{header}\n({len(payload)} bytes, type unknown to birdie)"
    try:
        message = message_type.FromString(payload)
    except ProtobufDecodeError as exc:
        return f"{header}\n(malformed: {exc})"
    if as_json:
        return header + "\n" + json.dumps(json_format.MessageToDict(message), indent=None)
    return header + "\n" + text_format.MessageToString(message, as_one_line=False).rstrip()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True)
    p_list = sub.add_parser("list", help="keys on the bus with type and rate")
    p_list.add_argument("keyexpr", nargs="?", default=keys.ALL)
    p_list.add_argument(
        "--wait", dest="listen_s", type=float, default=2.0, help="listen this long [s]"
    )
    p_echo = sub.add_parser("echo", help="print decoded messages of a key")
    p_echo.add_argument("key")
    p_echo.add_argument(
        "-n", "--count", type=int, default=0, help="stop after N messages (0: never)"
    )
    p_echo.add_argument("--json", action="store_true", help="one JSON object per message")
    p_hz = sub.add_parser("hz", help="message rate of a key")
    p_hz.add_argument("key")
    p_hz.add_argument("--window", type=int, default=500, help="messages in the sliding window")
    p_hz.add_argument("--duration", type=float, default=0.0, help="stop after S seconds (0: never)")
    for p in (p_list, p_echo, p_hz):
        add_session_arguments(p)


def _echo(session: zenoh.Session, args: argparse.Namespace, stop: threading.Event) -> None:
    count = 0
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        nonlocal count
        with lock:
            if stop.is_set():
                return
            print(format_sample(sample, args.json), flush=True)
            count += 1
            if args.count and count >= args.count:
                stop.set()

    session.declare_subscriber(args.key, on_sample)
    stop.wait()


def _hz(session: zenoh.Session, args: argparse.Namespace, stop: threading.Event) -> None:
    stamps: dict[str, deque[float]] = defaultdict(lambda: deque(maxlen=args.window))
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        with lock:
            stamps[str(sample.key_expr)].append(time.perf_counter())

    session.declare_subscriber(args.key, on_sample)
    end = time.monotonic() + args.duration if args.duration else float("inf")
    while not stop.wait(1.0) and time.monotonic() < end:
        with lock:
            snapshot = {k: np.diff(np.array(v)) for k, v in stamps.items() if len(v) > 2}
        if not snapshot:
            print(f"no messages on {args.key} yet", flush=True)
        for key, periods in sorted(snapshot.items()):
            print(
                f"{key}: {1 / periods.mean():.1f} Hz  period mean {periods.mean() * 1e3:.3f} ms "
                f"std {periods.std() * 1e3:.3f} ms  max {periods.max() * 1e3:.3f} ms  (n={len(periods)})",
                flush=True,
            )


def run(args: argparse.Namespace) -> int:
    if getattr(args, "count", 0) < 0:
        raise BusError("--count must be >= 0")
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    with open_session(SessionOptions.from_args(args)) as session:
        if args.action == "list":
            rows = topic_list(session, args.keyexpr, args.listen_s)
            if not rows:
                print(f"no traffic on {args.keyexpr} within {args.listen_s:g} s", file=sys.stderr)
                return 1
            width = max(len(r[0]) for r in rows)
            for key, kind, count, rate in rows:
                print(f"{key:<{width}}  {kind:<28} {rate:>9.1f} Hz  ({count} msgs)")
        elif args.action == "echo":
            _echo(session, args, stop)
        else:
            _hz(session, args, stop)
    return 0
