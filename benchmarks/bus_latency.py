"""One-way latency (rtt/2) of a 7-joint JointStates between two processes at 500 Hz.

Side by side in one run: birdie's typed helpers (callback receive; and, on the measuring
side, a busy-polled queue: the path of a loop that is awake anyway), raw zenoh-python
bytes, and pyzmq PAIR. One ping
is in flight at a time, paced by the rate loop; the echo runs in its own process.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import numpy as np

NAME = "bus_latency"
RATE_HZ = 500.0


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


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
    p50, p99 = np.percentile(one_way, [50, 99])
    return {
        "p50_us": round(float(p50), 1),
        "p99_us": round(float(p99), 1),
        "max_us": round(float(one_way.max()), 1),
        "n": len(rtt_ns),
    }


def _run_zenoh_variant(variant: str, n: int) -> dict[str, float]:
    import zenoh
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

    from birdie.benchmarks._latency_peer import PING_KEY, PONG_KEY
    from birdie.bus.pubsub import Publisher, Subscriber
    from birdie.bus.rate import Rate
    from birdie.bus.session import SessionOptions, open_session

    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    session = open_session(SessionOptions(listen=(endpoint,), connect=()))
    proc = _start_peer(variant, endpoint)
    got = threading.Event()
    t_recv = [0]
    rtts: list[int] = []
    try:
        msg = _message()
        payload = msg.SerializeToString()
        if variant == "zenoh":
            pub = session.declare_publisher(
                PING_KEY, express=True, priority=zenoh.Priority.REAL_TIME
            )

            def on_pong(_sample) -> None:
                t_recv[0] = time.perf_counter_ns()
                got.set()

            session.declare_subscriber(PONG_KEY, on_pong)
            send = pub.put
            arg = payload
        else:
            typed = Publisher(
                session, PING_KEY, JointStates, express=True, priority=zenoh.Priority.REAL_TIME
            )
            if variant == "bus-poll":
                sub = Subscriber(session, PONG_KEY, JointStates, queue_size=1024, ring=True)
            else:

                def on_typed(_received) -> None:
                    t_recv[0] = time.perf_counter_ns()
                    got.set()

                sub = Subscriber(
                    session, PONG_KEY, JointStates, on_typed, direct=variant == "bus-direct"
                )
            send = typed.put
            arg = msg
        time.sleep(1.0)
        rate = Rate(RATE_HZ)
        warmup = 50
        for i in range(n + warmup):
            got.clear()
            t_send = time.perf_counter_ns()
            send(arg)
            if variant == "bus-poll":
                deadline = time.perf_counter() + 0.5
                while sub.poll() is None and time.perf_counter() < deadline:
                    pass
                t_recv[0] = time.perf_counter_ns()
                ok = time.perf_counter() < deadline
            else:
                ok = got.wait(0.5)
            if ok and i >= warmup:
                rtts.append(t_recv[0] - t_send)
            rate.sleep()
        if variant == "zenoh":
            pub.put(b"")
        else:
            typed.put(JointStates())
    finally:
        _stop_peer(proc)
        session.close()
    return _summary(rtts)


def _run_zmq(n: int) -> dict[str, float]:
    import zmq

    from birdie.bus.rate import Rate

    context = zmq.Context()
    socket = context.socket(zmq.PAIR)
    port = socket.bind_to_random_port("tcp://127.0.0.1")
    proc = _start_peer("zmq", f"tcp://127.0.0.1:{port}")
    payload = _message().SerializeToString()
    rtts: list[int] = []
    try:
        time.sleep(0.5)
        rate = Rate(RATE_HZ)
        for i in range(n + 50):
            t_send = time.perf_counter_ns()
            socket.send(payload)
            if socket.poll(500):
                socket.recv()
                if i >= 50:
                    rtts.append(time.perf_counter_ns() - t_send)
            rate.sleep()
        socket.send(b"")
    finally:
        _stop_peer(proc)
        socket.close(linger=0)
        context.term()
    return _summary(rtts)


def run(*, quick: bool = False) -> dict:
    """Latency of each variant and the ratios the goals are stated in."""
    n = 500 if quick else 5000
    results = {
        "bus": _run_zenoh_variant("bus", n),
        "bus_poll": _run_zenoh_variant("bus-poll", n),
        "bus_direct": _run_zenoh_variant("bus-direct", n),
        "zenoh_raw": _run_zenoh_variant("zenoh", n),
        "pyzmq_pair": _run_zmq(n),
    }
    bus, raw, zmq_ = results["bus"], results["zenoh_raw"], results["pyzmq_pair"]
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
    }
    results["message"] = "foxglove.JointStates, 7 joints, ~240 B; rtt/2; 500 Hz; one in flight"
    return results
