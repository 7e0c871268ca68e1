"""One-way latency (rtt/2) of a 7-joint JointStates between two processes at 500 Hz.

Side by side in one run: birdie's typed helpers (callback receive; callbacks on Zenoh's
network thread; and, on the measuring side, a busy-polled queue: the path of a loop that is
awake anyway), raw zenoh-python bytes, raw bytes with the 16-byte stamp/seq attachment
(what the attachment costs in zenoh itself), raw zenoh-python doing by hand what the typed
helpers must do per message (encoding, BLOCK, RELIABLE, attachment, encoding check,
protobuf decode and encode: bus / by-hand is the helpers' own overhead), raw bytes and
the typed helpers over Zenoh's low-latency transport (``transport/unicast/lowlatency``, QoS
off), and pyzmq PAIR. One ping is in flight at a time,
paced by the rate loop; each variant's echo runs in its own process, all started together,
and the variants take turns in blocks of 100 pings so that load from other processes falls
on all of them alike.

``delivery`` then counts, for the default and the low-latency transport, how many reliable
puts of mixed sizes (100 B – 300 kB) arrive: the low-latency transport is Zenoh's option
that brings the absolute latency down, and the check says what it costs (birdie keeps the
default transport, which must lose nothing).
"""

from __future__ import annotations

import abc
import os
import subprocess
import sys
import threading
import time

import numpy as np

from birdie.bus.session import free_loopback_port
from birdie.bus.stats import percentile_summary

NAME = "bus_latency"
RATE_HZ = 500.0


def _start_peer(variant: str, endpoint: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "birdie.benchmarks._latency_peer", variant, endpoint],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    line = proc.stdout.readline().strip()
    if line != "ready":
        proc.kill()
        raise RuntimeError(f"latency peer {variant} failed to start: {line!r}")
    return proc


def _stop_peer(proc: subprocess.Popen) -> None:
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        proc.wait()


def _message():
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

    from birdie.bus.joint_states import to_joint_states

    msg = to_joint_states(
        time.time_ns(), np.linspace(-1, 1, 7), np.linspace(0.1, 0.7, 7), np.ones(7)
    )
    assert isinstance(msg, JointStates)
    return msg


def _summary(rtt_ns: list[int]) -> dict[str, float]:
    one_way = np.asarray(rtt_ns, dtype=float) / 2e3
    return percentile_summary(one_way, unit="us", digits=1, maximum=True)


class _Pinger(abc.ABC):
    """The measuring side of one variant: ``ping()`` sends one message and returns the
    round-trip time [ns], or None when no reply came within 0.5 s."""

    def __init__(self, variant: str, proc: subprocess.Popen) -> None:
        self.variant = variant
        self.proc = proc
        self.rtts: list[int] = []
        self._got = threading.Event()
        self._t_recv = 0

    def _on_reply(self, _sample: object) -> None:
        self._t_recv = time.perf_counter_ns()
        self._got.set()

    @abc.abstractmethod
    def _send(self) -> None:
        """Send one ping."""

    def _wait(self) -> bool:
        return self._got.wait(0.5)

    def ping(self) -> int | None:
        self._got.clear()
        t_send = time.perf_counter_ns()
        self._send()
        return self._t_recv - t_send if self._wait() else None

    def finish(self) -> None:
        """Tell the echo process to stop and wait for it."""
        _stop_peer(self.proc)


class _ZenohPinger(_Pinger):
    """Raw zenoh-python: plain bytes (``variant`` "zenoh"), bytes with the stamp/seq
    attachment ("zenoh-attachment"), or by hand what the typed helpers do per message
    ("zenoh-by-hand": encoding, BLOCK, RELIABLE, attachment, encoding check, protobuf
    decode and encode); or birdie's typed helpers: "bus" (callback), "bus-direct"
    (callbacks on Zenoh's network thread), "bus-poll" (the reply busy-polled from a ring
    channel)."""

    def __init__(self, variant: str, session, endpoint: str) -> None:
        import zenoh
        from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

        from birdie.benchmarks._latency_peer import LOW_LATENCY_SUFFIX, by_hand_qos, keys_for
        from birdie.bus.codec import ATTACHMENT, encoding_for
        from birdie.bus.pubsub import Publisher, Subscriber

        super().__init__(variant, _start_peer(variant, endpoint))
        self._base = variant.removesuffix(LOW_LATENCY_SUFFIX)
        ping_key, pong_key = keys_for(variant)
        self._msg = _message()
        self._payload = self._msg.SerializeToString()
        self._seq = 0
        self._pack = ATTACHMENT.pack
        fast = {"express": True, "priority": zenoh.Priority.REAL_TIME}
        self._sub = None
        self._typed = None
        if self._base == "zenoh":
            self._raw = session.declare_publisher(ping_key, **fast)
            session.declare_subscriber(pong_key, self._on_reply)
        elif variant == "zenoh-attachment":
            self._raw = session.declare_publisher(ping_key, **fast)

            def on_reply(sample) -> None:
                ATTACHMENT.unpack(sample.attachment.to_bytes())
                self._on_reply(sample)

            session.declare_subscriber(pong_key, on_reply)
        elif variant == "zenoh-by-hand":
            encoding = zenoh.Encoding(encoding_for(JointStates))
            self._raw = session.declare_publisher(ping_key, **by_hand_qos(encoding))

            def on_reply(sample) -> None:
                if sample.encoding != encoding:
                    return
                JointStates().ParseFromString(sample.payload.to_bytes())
                ATTACHMENT.unpack(sample.attachment.to_bytes())
                self._on_reply(sample)

            session.declare_subscriber(pong_key, on_reply)
        else:
            self._typed = Publisher(session, ping_key, JointStates, **fast)
            if variant == "bus-poll":
                self._sub = Subscriber(session, pong_key, JointStates, queue_size=1024, ring=True)
            else:
                Subscriber(
                    session,
                    pong_key,
                    JointStates,
                    self._on_reply,
                    direct=variant == "bus-direct",
                )

    def _send(self) -> None:
        if self._base == "zenoh":
            self._raw.put(self._payload)
        elif self.variant == "zenoh-attachment":
            self._raw.put(self._payload, attachment=self._pack(time.time_ns(), self._seq))
            self._seq += 1
        elif self.variant == "zenoh-by-hand":
            payload = self._msg.SerializeToString()
            self._raw.put(payload, attachment=self._pack(time.time_ns(), self._seq))
            self._seq += 1
        else:
            self._typed.put(self._msg)

    def _wait(self) -> bool:
        if self._sub is None:
            return super()._wait()
        deadline = time.perf_counter() + 0.5
        while self._sub.poll() is None:
            if time.perf_counter() > deadline:
                return False
        self._t_recv = time.perf_counter_ns()
        return True

    def finish(self) -> None:
        from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

        if self._typed is not None:
            self._typed.put(JointStates())
        else:
            self._raw.put(b"", attachment=self._pack(0, self._seq))
        super().finish()


class _ZmqPinger(_Pinger):
    """pyzmq PAIR over loopback TCP, the same payload."""

    def __init__(self) -> None:
        import zmq

        self._context = zmq.Context()
        self._socket = self._context.socket(zmq.PAIR)
        port = self._socket.bind_to_random_port("tcp://127.0.0.1")
        super().__init__("zmq", _start_peer("zmq", f"tcp://127.0.0.1:{port}"))
        self._payload = _message().SerializeToString()

    def _send(self) -> None:
        self._socket.send(self._payload)

    def _wait(self) -> bool:
        if not self._socket.poll(500):
            return False
        self._socket.recv()
        self._t_recv = time.perf_counter_ns()
        return True

    def finish(self) -> None:
        self._socket.send(b"")
        super().finish()
        self._socket.close(linger=0)
        self._context.term()


#: Result name -> echo variant, in the order each block runs them.
VARIANTS = {
    "bus": "bus",
    "bus_poll": "bus-poll",
    "bus_direct": "bus-direct",
    "zenoh_raw": "zenoh",
    "zenoh_raw_attachment": "zenoh-attachment",
    "zenoh_by_hand": "zenoh-by-hand",
    "zenoh_raw_lowlatency": "zenoh-lowlatency",
    "bus_lowlatency": "bus-lowlatency",
    "pyzmq_pair": "zmq",
}
BLOCK = 100


def _measure(n: int) -> dict[str, dict[str, float]]:
    """Every variant, interleaved in blocks of ``BLOCK`` pings at 500 Hz, so that load from
    other processes falls on all of them alike."""
    from birdie.benchmarks._latency_peer import LOW_LATENCY, LOW_LATENCY_SUFFIX
    from birdie.bus.rate import Rate
    from birdie.bus.session import SessionOptions, open_session

    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    low_endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    session = open_session(SessionOptions(listen=(endpoint,), connect=()))
    pingers: dict[str, _Pinger] = {}
    low_session = None
    try:
        low_session = open_session(
            SessionOptions(listen=(low_endpoint,), connect=(), overrides=LOW_LATENCY)
        )
        for name, variant in VARIANTS.items():
            if variant == "zmq":
                pingers[name] = _ZmqPinger()
            elif variant.endswith(LOW_LATENCY_SUFFIX):
                pingers[name] = _ZenohPinger(variant, low_session, low_endpoint)
            else:
                pingers[name] = _ZenohPinger(variant, session, endpoint)
        time.sleep(1.0)
        warmup = 50
        rate = Rate(RATE_HZ)
        for pinger in pingers.values():
            for _ in range(warmup):
                pinger.ping()
                rate.sleep()
        for _ in range(max(1, n // BLOCK)):
            for pinger in pingers.values():
                for _ in range(BLOCK):
                    rtt = pinger.ping()
                    if rtt is not None:
                        pinger.rtts.append(rtt)
                    rate.sleep()
    finally:
        for pinger in pingers.values():
            pinger.finish()
        if low_session is not None:
            low_session.close()
        session.close()
    return {name: _summary(pinger.rtts) for name, pinger in pingers.items()}


#: Payload sizes [B] of the delivery check, sent in this order, ``DELIVERY_ROUNDS`` times.
DELIVERY_SIZES = (100, 60_000, 70_000, 300_000, 100)
DELIVERY_ROUNDS = 20


def _delivery(overrides: dict) -> dict:
    """Reliable (BLOCK) puts of mixed sizes, 10 ms apart, between two sessions of this
    process: how many of each size arrive. Loopback TCP; nothing is allowed to be lost."""
    from birdie.bus.session import SessionOptions, open_session

    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    received: list[int] = []
    sent = {size: 0 for size in DELIVERY_SIZES}
    listener = SessionOptions(listen=(endpoint,), connect=(), overrides=overrides)
    connector = SessionOptions(connect=(endpoint,), overrides=overrides)
    with open_session(listener) as a, open_session(connector) as b:
        b.declare_subscriber(
            "birdie/bench/delivery",
            lambda sample: received.append(len(sample.payload.to_bytes())),
        )
        pub = a.declare_publisher("birdie/bench/delivery")
        time.sleep(1.0)
        for _ in range(DELIVERY_ROUNDS):
            for size in DELIVERY_SIZES:
                pub.put(bytes(size))
                sent[size] += 1
                time.sleep(0.01)
        time.sleep(1.0)
    return {
        "sent": sum(sent.values()),
        "received": len(received),
        "lost_by_size": {str(s): n - received.count(s) for s, n in sent.items()},
    }


def run(*, quick: bool = False) -> dict:
    """Latency of each variant and the ratios the goals are stated in."""
    n = 500 if quick else 5000
    results: dict = _measure(n)
    bus, raw, zmq_ = results["bus"], results["zenoh_raw"], results["pyzmq_pair"]
    attached, by_hand = results["zenoh_raw_attachment"], results["zenoh_by_hand"]
    best = min(
        results["bus"], results["bus_poll"], results["bus_direct"], key=lambda r: r["p50_us"]
    )
    results["ratios"] = {
        "bus_vs_zenoh_p50": round(bus["p50_us"] / raw["p50_us"], 2),
        "bus_vs_zenoh_p99": round(bus["p99_us"] / raw["p99_us"], 2),
        "bus_vs_pyzmq_p50": round(bus["p50_us"] / zmq_["p50_us"], 2),
        "bus_direct_vs_zenoh_p50": round(results["bus_direct"]["p50_us"] / raw["p50_us"], 2),
        "bus_direct_vs_zenoh_p99": round(results["bus_direct"]["p99_us"] / raw["p99_us"], 2),
        "best_bus_path_vs_pyzmq_p50": round(best["p50_us"] / zmq_["p50_us"], 2),
        "attachment_vs_zenoh_p50": round(attached["p50_us"] / raw["p50_us"], 2),
        "by_hand_vs_zenoh_p50": round(by_hand["p50_us"] / raw["p50_us"], 2),
        "bus_vs_by_hand_p50": round(bus["p50_us"] / by_hand["p50_us"], 2),
        "bus_vs_by_hand_p99": round(bus["p99_us"] / by_hand["p99_us"], 2),
    }
    results["breakdown_p50_us"] = {
        "attachment": round(attached["p50_us"] - raw["p50_us"], 1),
        "qos_encoding_protobuf_by_hand": round(by_hand["p50_us"] - attached["p50_us"], 1),
        "typed_helpers": round(bus["p50_us"] - by_hand["p50_us"], 1),
    }
    low, low_bus = results["zenoh_raw_lowlatency"], results["bus_lowlatency"]
    results["ratios"].update(
        {
            "zenoh_lowlatency_vs_zenoh_p50": round(low["p50_us"] / raw["p50_us"], 2),
            "bus_lowlatency_vs_zenoh_lowlatency_p50": round(low_bus["p50_us"] / low["p50_us"], 2),
            "bus_lowlatency_vs_pyzmq_p50": round(low_bus["p50_us"] / zmq_["p50_us"], 2),
        }
    )
    from birdie.benchmarks._latency_peer import LOW_LATENCY

    results["delivery"] = {
        "default_transport": _delivery({}),
        "lowlatency_transport": _delivery(LOW_LATENCY),
        "sizes_b": list(DELIVERY_SIZES),
        "rounds": DELIVERY_ROUNDS,
    }
    results["message"] = (
        "foxglove.JointStates, 7 joints, ~240 B; rtt/2; 500 Hz; one in flight; variants "
        f"interleaved in blocks of {BLOCK}"
    )
    return results
