"""The echo side of the bus latency benchmark (run as a separate process).

``python -m birdie.benchmarks._latency_peer VARIANT ENDPOINT`` echoes every ping back on the
reply channel until it receives a message of zero length (or is signalled).

variants: bus and bus-poll (typed helpers, callback; "poll" is the ping side's receive
path), bus-direct (callbacks on Zenoh's network thread), zenoh (raw bytes, callback),
zmq (pyzmq PAIR).
"""

from __future__ import annotations

import sys
import threading

PING_KEY = "birdie/bench/ping"
PONG_KEY = "birdie/bench/pong"


def _zenoh_session(endpoint: str):
    from birdie.bus.session import SessionOptions, open_session

    return open_session(SessionOptions(connect=(endpoint,)))


def echo_bus(endpoint: str, direct: bool) -> None:
    """Decode each JointStates ping and publish it back through the typed helpers."""
    import zenoh
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

    from birdie.bus.pubsub import Publisher, Subscriber

    done = threading.Event()
    with _zenoh_session(endpoint) as session:
        pub = Publisher(
            session, PONG_KEY, JointStates, express=True, priority=zenoh.Priority.REAL_TIME
        )

        def on_ping(received) -> None:
            if not received.message.joints:
                done.set()
                return
            pub.put(received.message, stamp_ns=received.stamp_ns)

        Subscriber(session, PING_KEY, JointStates, on_ping, direct=direct)
        print("ready", flush=True)
        done.wait()


def echo_zenoh(endpoint: str) -> None:
    """Publish each raw ping payload back."""
    import zenoh

    done = threading.Event()
    with _zenoh_session(endpoint) as session:
        pub = session.declare_publisher(PONG_KEY, express=True, priority=zenoh.Priority.REAL_TIME)

        def on_ping(sample) -> None:
            payload = sample.payload.to_bytes()
            if not payload:
                done.set()
                return
            pub.put(payload)

        session.declare_subscriber(PING_KEY, on_ping)
        print("ready", flush=True)
        done.wait()


def echo_zmq(endpoint: str) -> None:
    """Send each ping back over a PAIR socket."""
    import zmq

    context = zmq.Context()
    socket = context.socket(zmq.PAIR)
    socket.connect(endpoint)
    print("ready", flush=True)
    while True:
        payload = socket.recv()
        if not payload:
            break
        socket.send(payload)
    socket.close(linger=0)
    context.term()


def main() -> int:
    variant, endpoint = sys.argv[1], sys.argv[2]
    if variant in ("bus", "bus-poll", "bus-direct"):
        echo_bus(endpoint, direct=variant == "bus-direct")
    elif variant == "zenoh":
        echo_zenoh(endpoint)
    elif variant == "zmq":
        echo_zmq(endpoint)
    else:
        print(f"unknown variant {variant!r}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
