"""Typed publishers and subscribers over Zenoh.

A :class:`Publisher` encodes one protobuf type on one key, sets the encoding
``application/protobuf;<type>`` and the stamp/seq attachment on every put. A
:class:`Subscriber` decodes the declared type and hands on only valid messages; anything
else is counted, logged once per key and reason, and dropped, so a node never dies of, and
never acts on, a bad message. In order, a sample is dropped when

- its encoding names another type (``wrong_type``), or its payload does not parse
  (``malformed``);
- it carries no birdie attachment (``no_attachment``): every birdie put has one;
- its sequence number jumps more than :data:`MAX_SEQ_STEP` past the key's last one, or
  repeats a (stamp, sequence) pair among the key's last :data:`RECENT_SAMPLES`, or its
  stamp lies more than ``max_future_ns`` ahead of the subscriber's ``clock`` (``invalid``);
- it fails :func:`birdie.bus.validate.structure` or :func:`~birdie.bus.validate.content`
  (required fields, sizes, finite numbers, names that match the key), or the subscriber's
  own ``validate`` (what only the node knows: a participant, a tick in range) (``invalid``).

A publisher that restarts begins again at sequence 0: that is counted as a regression and
accepted. Per-key counters (received, delivered, each reason above, sequence gaps, queue
drops) are exposed for status messages and tests.

Receive paths: a callback (runs on Zenoh's thread, lowest latency), or a bounded queue
polled by the node's own loop (``poll``/``recv``), which drops the *oldest* sample when
full and counts it.

Keys where a late or restarted subscriber must not miss what was published while it was
away (episodes, policies) use Zenoh's own publisher cache and subscriber history
(``zenoh.ext`` advanced publisher and subscriber): a :class:`Publisher` with ``cache=N``
keeps its last N samples and announces itself, a :class:`Subscriber` with ``history=N``
asks every such publisher, present or later, for them when it starts, and recovers a
missed last sample from the publisher's heartbeat. Samples from one publisher arrive in
its order either way; a sample seen live and again in the history is delivered once.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, NamedTuple, TypeVar

import zenoh
import zenoh.ext
from google.protobuf.message import DecodeError as ProtobufDecodeError
from google.protobuf.message import Message

from birdie.bus import codec, validate
from birdie.bus.errors import BusError, DecodeError

M = TypeVar("M", bound=Message)
log = logging.getLogger("birdie.bus")
_new_tuple = tuple.__new__
_pack_attachment = codec.ATTACHMENT.pack
_unpack_attachment = codec.ATTACHMENT.unpack
_ATTACHMENT_SIZE = codec.ATTACHMENT.size
_time_ns = time.time_ns
#: How often a cached publisher announces its last sequence number, when it changed [s]
#: (what a subscriber with history recovers a lost last sample from).
CACHE_HEARTBEAT_S = 0.5
#: The largest step of a key's sequence number accepted from one sample to the next (a
#: publisher's drops show as gaps far below this; a random attachment lands far above it).
MAX_SEQ_STEP = 1 << 20
#: The (stamp, sequence) pairs kept per key to refuse a sample sent again.
RECENT_SAMPLES = 256


@dataclass
class KeyCounters:
    """Counters of one key as seen by one subscriber (or sent by one publisher)."""

    received: int = 0
    delivered: int = 0
    malformed: int = 0
    wrong_type: int = 0
    no_attachment: int = 0
    invalid: int = 0
    seq_gaps: int = 0
    seq_regressions: int = 0
    queue_drops: int = 0
    last_seq: int = -1

    def note_seq(self, seq: int) -> None:
        """Account for a received sequence number (gaps and restarts are counted)."""
        if self.last_seq >= 0:
            if seq > self.last_seq + 1:
                self.seq_gaps += seq - self.last_seq - 1
            elif seq <= self.last_seq:
                self.seq_regressions += 1
        self.last_seq = seq


class Received(NamedTuple, Generic[M]):
    """A decoded sample: key, message, publisher stamp [ns], sequence, receive time [ns]."""

    key: str
    message: M
    stamp_ns: int
    seq: int
    recv_ns: int


class Publisher(Generic[M]):
    """Publishes messages of one protobuf type on one key.

    session: an open Zenoh session.
    key: the key expression (from :mod:`birdie.bus.keys`).
    message_type: the protobuf class every put must be.
    clock: returns the stamp [ns] for puts without one (default: wall clock).
    express: send at once instead of batching (control paths).
    priority: Zenoh priority (``zenoh.Priority.REAL_TIME`` for control paths).
    drop: congestion control DROP (newest value matters) instead of BLOCK.
    cache: keep the last ``cache`` samples for subscribers that ask for history (0: none;
        see the module docstring).
    """

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        message_type: type[M],
        *,
        clock: Callable[[], int] = time.time_ns,
        express: bool = False,
        priority: zenoh.Priority | None = None,
        drop: bool = False,
        cache: int = 0,
    ) -> None:
        if isinstance(cache, bool) or not isinstance(cache, int) or cache < 0:
            raise BusError(f"`cache` must be an integer >= 0 samples, got {cache!r}")
        self.key = key
        self.message_type = message_type
        self.encoding = codec.encoding_for(message_type)
        self._clock = clock
        self._seq = 0
        self.sent = 0
        self.cache = cache
        qos = {
            "encoding": zenoh.Encoding(self.encoding),
            "congestion_control": zenoh.CongestionControl.DROP
            if drop
            else zenoh.CongestionControl.BLOCK,
            "priority": priority,
            "express": express,
            "reliability": zenoh.Reliability.RELIABLE,
        }
        if cache:
            self._publisher = zenoh.ext.declare_advanced_publisher(
                session,
                key,
                cache=zenoh.ext.CacheConfig(max_samples=cache),
                sample_miss_detection=zenoh.ext.MissDetectionConfig(
                    heartbeat=None, sporadic_heartbeat=CACHE_HEARTBEAT_S
                ),
                publisher_detection=True,
                **qos,
            )
        else:
            self._publisher = session.declare_publisher(key, **qos)
        self._put = self._publisher.put

    @property
    def next_seq(self) -> int:
        """The sequence number the next put will carry (= messages published so far)."""
        return self._seq

    @property
    def has_subscribers(self) -> bool:
        """True when some subscriber matches this publisher's key (plain publishers only:
        Zenoh's cached publisher does not report matching)."""
        if self.cache:
            raise BusError(f"{self.key}: a cached publisher cannot tell whether it has subscribers")
        return self._publisher.matching_status.matching

    def put(self, message: M, *, stamp_ns: int | None = None) -> int:
        """Publish one message; return the sequence number it carries."""
        if not isinstance(message, self.message_type):
            raise BusError(
                f"{self.key} publishes {codec.type_name(self.message_type)}, "
                f"not {type(message).__name__}"
            )
        # Flat on purpose (no put_bytes / pack_attachment calls): a put at 500 Hz runs on a
        # cold cache, where each Python-level call costs microseconds.
        seq = self._seq
        self._seq = seq + 1
        stamp = self._clock() if stamp_ns is None else stamp_ns
        self._put(message.SerializeToString(), attachment=_pack_attachment(stamp, seq))
        self.sent += 1
        return seq

    def put_bytes(self, payload: bytes, *, stamp_ns: int | None = None) -> int:
        """Publish an already-serialized message of this publisher's type."""
        seq = self._seq
        self._seq = seq + 1
        stamp = self._clock() if stamp_ns is None else stamp_ns
        self._put(payload, attachment=_pack_attachment(stamp, seq))
        self.sent += 1
        return seq

    def close(self) -> None:
        """Undeclare the publisher."""
        self._publisher.undeclare()


class Subscriber(Generic[M]):
    """Receives and decodes messages of one protobuf type on a key expression.

    callback: called with each :class:`Received` on Zenoh's thread; when None the samples
        go to a bounded queue read with :meth:`poll` / :meth:`recv`.
    queue_size: queue capacity; when full the oldest sample is dropped and counted.
    ring: with no callback, queue in Zenoh's own ring channel instead of a Python deque:
        arrival costs no Python at all (no GIL, no thread wake-up), which suits a loop that
        polls anyway; drops of the oldest are then seen as sequence gaps, not queue_drops.
    direct: run the handler on Zenoh's network thread itself instead of a Python thread
        of its own (zenoh-python's "indirect" callbacks): one thread hop less, and samples
        on different keys are handled in arrival order; the handler must then be short.
    history: on start, ask every cached publisher (see the module docstring) for up to
        ``history`` of its last samples, and recover lost ones (0: live samples only).
    check_content: run :func:`birdie.bus.validate.content` (False only where the node
        checks the same itself and reports each reason in its status, as the WAM driver
        does for commands; structure, attachment and ``validate`` are always checked).
    validate: the node's own check of a decoded sample, run before it is delivered: None
        when valid, else a reason naming what is wrong (see the module docstring).
    clock, max_future_ns: refuse samples stamped more than ``max_future_ns`` [ns] after
        ``clock()`` [ns] (the node's clock: wall, or the rig's sim clock); None: no limit.
    """

    def __init__(
        self,
        session: zenoh.Session,
        keyexpr: str,
        message_type: type[M],
        callback: Callable[[Received[M]], None] | None = None,
        *,
        queue_size: int = 64,
        ring: bool = False,
        direct: bool = False,
        history: int = 0,
        validate: Callable[[Received[M]], str | None] | None = None,
        check_content: bool = True,
        clock: Callable[[], int] | None = None,
        max_future_ns: int | None = None,
    ) -> None:
        if (clock is None) != (max_future_ns is None):
            raise BusError("`clock` and `max_future_ns` go together (both or neither)")
        if max_future_ns is not None and max_future_ns < 0:
            raise BusError(f"`max_future_ns` must be >= 0 ns, got {max_future_ns}")
        if queue_size < 1:
            raise BusError(f"`queue_size` must be >= 1, got {queue_size}")
        if isinstance(history, bool) or not isinstance(history, int) or history < 0:
            raise BusError(f"`history` must be an integer >= 0 samples, got {history!r}")
        self.keyexpr = keyexpr
        self.message_type = message_type
        self.encoding = codec.encoding_for(message_type)
        self._zenoh_encoding = zenoh.Encoding(self.encoding)
        # Without wildcards every sample's key is the subscribed one (no conversion needed).
        self._key = keyexpr if not any(c in keyexpr for c in "*$") else ""
        self._callback = callback
        self._counters: dict[str, KeyCounters] = {}
        self._logged: set[tuple[str, str, str]] = set()
        self._recent: dict[str, tuple[set[tuple[int, int]], deque[tuple[int, int]]]] = {}
        self._validate = validate
        self._check_content = check_content
        self._clock = clock
        self._max_future_ns = max_future_ns
        self._lock = threading.Lock()
        self._queue: deque[zenoh.Sample] = deque()
        self._queue_size = queue_size
        self._ready = threading.Event()
        self._ring = ring and callback is None
        if self._ring:
            handler = zenoh.handlers.RingChannel(queue_size)
        else:
            handler = zenoh.handlers.Callback(
                self._on_sample_callback if callback is not None else self._on_sample_queue,
                indirect=not direct,
            )
        if history:
            self._subscriber = zenoh.ext.declare_advanced_subscriber(
                session,
                keyexpr,
                handler,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=history),
                recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True),
                subscriber_detection=True,
            )
        else:
            self._subscriber = session.declare_subscriber(keyexpr, handler)

    def counters(self) -> dict[str, KeyCounters]:
        """A snapshot of the per-key counters."""
        with self._lock:
            return {k: KeyCounters(**vars(v)) for k, v in self._counters.items()}

    def total(self, field: str) -> int:
        """The sum of one counter over all keys."""
        with self._lock:
            return sum(getattr(c, field) for c in self._counters.values())

    def _count(self, key: str) -> KeyCounters:
        counters = self._counters.get(key)
        if counters is None:
            counters = self._counters[key] = KeyCounters()
        return counters

    def _decode(self, sample: zenoh.Sample, *, counted: bool = True) -> Received[M] | None:
        """Decode and check a sample and count it (see the module docstring); ``counted``:
        its ``received`` was counted already (when it was queued), else it is counted here,
        under the same lock.

        This runs once per message, often on a cold cache between a loop's cycles, where
        each Python-level call costs microseconds: the common path stays flat (the
        attachment and the sequence check are inlined, not codec/KeyCounters calls)."""
        recv_ns = _time_ns()
        key = self._key or str(sample.key_expr)
        if sample.encoding != self._zenoh_encoding:
            self._reject(key, codec.wrong_type(key, str(sample.encoding), self.encoding), counted)
            return None
        payload = sample.payload.to_bytes()
        message = self.message_type()
        try:
            message.ParseFromString(payload)
        except ProtobufDecodeError as err:
            self._reject(key, codec.malformed(key, payload, self.encoding, err), counted)
            return None
        attachment = sample.attachment
        data = attachment.to_bytes() if attachment is not None else None
        if data is None or len(data) != _ATTACHMENT_SIZE:
            self._reject(key, DecodeError(key, "no attachment", "no birdie stamp/seq"), counted)
            return None
        stamp_ns, seq = _unpack_attachment(data)
        reason = validate.structure(message, payload)
        if reason is None and self._check_content:
            reason = validate.content(key, message)
        if (
            reason is None
            and self._clock is not None
            and stamp_ns > self._clock() + self._max_future_ns
        ):
            reason = "stamp too far in the future"
        with self._lock:
            counters = self._counters.get(key) or self._count(key)
            last = counters.last_seq
            if reason is None and last >= 0 and seq > last + MAX_SEQ_STEP:
                reason = "sequence number out of range"
            recent = self._recent.get(key)
            if recent is None:
                recent = self._recent[key] = (set(), deque())
            pair = (stamp_ns, seq)
            if reason is None and pair in recent[0]:
                reason = "sent again (stamp and sequence of an earlier sample)"
        received = _new_tuple(Received, (key, message, stamp_ns, seq, recv_ns))
        if reason is None and self._validate is not None:
            reason = self._validate(received)
        if reason is not None:
            self._reject(key, DecodeError(key, "invalid", reason), counted)
            return None
        with self._lock:
            if not counted:
                counters.received += 1
            counters.delivered += 1
            seen, order = recent
            seen.add(pair)
            order.append(pair)
            if len(order) > RECENT_SAMPLES:
                seen.discard(order.popleft())
            if last >= 0:
                if seq > last + 1:
                    counters.seq_gaps += seq - last - 1
                elif seq <= last:
                    counters.seq_regressions += 1
            counters.last_seq = seq
        return received

    def _reject(self, key: str, exc: DecodeError, counted: bool) -> None:
        with self._lock:
            counters = self._count(key)
            if not counted:
                counters.received += 1
            if exc.reason == "wrong type":
                counters.wrong_type += 1
            elif exc.reason == "no attachment":
                counters.no_attachment += 1
            elif exc.reason == "invalid":
                counters.invalid += 1
            else:
                counters.malformed += 1
            logged = (key, exc.reason, exc.detail if exc.reason == "invalid" else "")
            first = logged not in self._logged
            self._logged.add(logged)
        if first:
            log.warning("dropping message (logged once per key and reason): %s", exc)

    def _on_sample_callback(self, sample: zenoh.Sample) -> None:
        received = self._decode(sample, counted=False)
        if received is not None:
            self._callback(received)

    def _on_sample_queue(self, sample: zenoh.Sample) -> None:
        with self._lock:
            counters = self._count(str(sample.key_expr))
            counters.received += 1
            if len(self._queue) >= self._queue_size:
                dropped = self._queue.popleft()
                self._count(str(dropped.key_expr)).queue_drops += 1
            self._queue.append(sample)
        self._ready.set()

    def poll(self) -> Received[M] | None:
        """The oldest queued message, or None when the queue is empty (never blocks)."""
        while self._ring:
            sample = self._subscriber.try_recv()
            if sample is None:
                return None
            received = self._decode(sample, counted=False)
            if received is not None:
                return received
        while True:
            with self._lock:
                if not self._queue:
                    self._ready.clear()
                    return None
                sample = self._queue.popleft()
            received = self._decode(sample)
            if received is not None:
                return received

    def drain(self) -> list[Received[M]]:
        """Every queued message, oldest first."""
        out: list[Received[M]] = []
        while (received := self.poll()) is not None:
            out.append(received)
        return out

    def recv(self, timeout: float | None = None) -> Received[M] | None:
        """The next message, waiting up to ``timeout`` seconds (None: forever)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            received = self.poll()
            if received is not None:
                return received
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                return None
            if self._ring:
                time.sleep(min(0.0005, remaining) if remaining is not None else 0.0005)
            else:
                self._ready.wait(remaining)

    def close(self) -> None:
        """Undeclare the subscriber."""
        self._subscriber.undeclare()
