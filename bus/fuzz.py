"""``birdie fuzz``: a stranger on the bus that publishes garbage on every key it sees.

A Zenoh client (no listener, multicast scouting off) joins a router, watches ``birdie/**``
and, for every key it has seen a sample on, puts about ``rate_hz`` samples a second, each
with the encoding the key's real samples carry and one of three payloads: empty, random
bytes, or a real sample of the key cut short. Each comes with no attachment, with 16 random
bytes, or with the real sample's own stamp and sequence number. ``birdie/wam/estop`` is
left out (any put there is an e-stop by design). It is how the graph is tested against
messages that parse but are not valid (:mod:`birdie.bus.validate`).
"""

from __future__ import annotations

import argparse
import threading
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import zenoh

from birdie.bus import keys
from birdie.bus.errors import BusConfigError
from birdie.bus.session import SessionOptions, open_session

PAYLOADS = ("empty", "random", "truncated")
ATTACHMENTS = ("none", "random", "copied")


@dataclass(frozen=True, kw_only=True)
class FuzzConfig:
    """What the fuzzer does.

    router: the endpoint to connect to. rate_hz: puts per second per key (> 0).
    duration_s: how long [s] (> 0). seed: the random generator's seed.
    exclude: keys never put on (the e-stop by default).
    """

    router: str
    rate_hz: float = 100.0
    duration_s: float = 60.0
    seed: int = 0
    exclude: frozenset[str] = field(default_factory=lambda: frozenset({keys.WAM_ESTOP}))

    def __post_init__(self) -> None:
        if not self.rate_hz > 0:
            raise BusConfigError(f"`rate_hz` must be > 0, got {self.rate_hz}")
        if not self.duration_s > 0:
            raise BusConfigError(f"`duration_s` must be > 0 s, got {self.duration_s}")


class Fuzzer:
    """Watches ``birdie/**`` on ``session`` and puts garbage on the keys seen (see module).

    ``puts`` counts what was sent, by payload and attachment kind; ``keys_seen`` the keys.
    """

    def __init__(self, session: zenoh.Session, config: FuzzConfig) -> None:
        self.config = config
        self._session = session
        self._rng = np.random.default_rng(config.seed)
        self._lock = threading.Lock()
        self._last: dict[str, tuple[zenoh.Encoding, bytes, bytes | None]] = {}
        self.puts: Counter[str] = Counter()
        self._subscriber = session.declare_subscriber(keys.ALL, self._on_sample)

    @property
    def keys_seen(self) -> list[str]:
        """The keys put on so far, sorted."""
        with self._lock:
            return sorted(self._last)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if key in self.config.exclude:
            return
        attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
        with self._lock:
            self._last[key] = (sample.encoding, sample.payload.to_bytes(), attachment)

    def _garbage(self, payload: bytes, attachment: bytes | None) -> tuple[str, bytes, bytes | None]:
        rng = self._rng
        kind = PAYLOADS[rng.integers(len(PAYLOADS))]
        if kind == "empty":
            data = b""
        elif kind == "random":
            data = rng.bytes(int(rng.integers(1, max(2, min(len(payload), 4096)) + 1)))
        else:
            data = payload[: int(rng.integers(0, len(payload)))] if payload else b""
        how = ATTACHMENTS[rng.integers(len(ATTACHMENTS))]
        extra = None if how == "none" else rng.bytes(16) if how == "random" else attachment
        return f"{kind}+{how}", data, extra

    def run(self, stop: threading.Event | None = None) -> Counter[str]:
        """Put garbage until ``duration_s`` has passed (or ``stop`` is set); return ``puts``."""
        period = 1.0 / self.config.rate_hz
        end = time.monotonic() + self.config.duration_s
        next_round = time.monotonic()
        while time.monotonic() < end and not (stop is not None and stop.is_set()):
            with self._lock:
                targets = list(self._last.items())
            for key, (encoding, payload, attachment) in targets:
                kind, data, extra = self._garbage(payload, attachment)
                self._session.put(key, data, encoding=encoding, attachment=extra)
                self.puts[kind] += 1
            next_round += period
            time.sleep(max(0.0, next_round - time.monotonic()))
        return self.puts

    def close(self) -> None:
        """Stop watching the bus."""
        self._subscriber.undeclare()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", required=True, metavar="ENDPOINT", help="router to join")
    parser.add_argument("--rate", type=float, default=100.0, help="puts per second per key (100)")
    parser.add_argument("--duration", type=float, default=60.0, help="how long [s] (60)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (0)")


def run(args: argparse.Namespace) -> int:
    config = FuzzConfig(
        router=args.connect, rate_hz=args.rate, duration_s=args.duration, seed=args.seed
    )
    options = SessionOptions(mode="client", connect=(config.router,))
    with open_session(options) as session:
        fuzzer = Fuzzer(session, config)
        try:
            puts = fuzzer.run()
        finally:
            fuzzer.close()
    print(f"fuzz: {sum(puts.values())} puts on {len(fuzzer.keys_seen)} keys: {dict(puts)}")
    return 0
