"""The echo side of the bus latency benchmark (run as a separate process).

``python -m birdie.benchmarks._latency_peer VARIANT ENDPOINT`` echoes every ping back on the
reply channel until it receives a message of zero length (or is signalled). Each zenoh
variant pings on its own keys (:func:`keys_for`), so all can run side by side.

variants: bus and bus-poll (typed helpers, callback; "poll" is the ping side's receive
path), bus-direct (callbacks on Zenoh's network thread), zenoh (raw bytes, callback),
zenoh-attachment (raw bytes plus the 16-byte stamp/seq attachment), zenoh-lowlatency and
bus-lowlatency (raw bytes and the typed helpers over Zenoh's low-latency transport,
:data:`LOW_LATENCY`), zenoh-by-hand (raw
zenoh-python doing by hand what the typed helpers must do per message: the encoding, BLOCK,
RELIABLE, the attachment, the encoding check, protobuf decode and encode), zmq (pyzmq PAIR).
"""

from __future__ import annotations

import sys
import threading

#: Session overrides for Zenoh's low-latency unicast transport (no batching; it requires QoS,
#: and so priorities, to be off). Used only when both ends of a link ask for it.
LOW_LATENCY = {"transport/unicast/lowlatency": True, "transport/unicast/qos/enabled": False}
#: A variant named with this suffix runs over :data:`LOW_LATENCY` sessions at both ends.
LOW_LATENCY_SUFFIX = "-lowlatency"


def keys_for(variant: str) -> tuple[str, str]:
    """The ping and pong keys of a variant."""
    return f"birdie/bench/{variant}/ping", f"birdie/bench/{variant}/pong"


def _zenoh_session(endpoint: str, variant: str = ""):
    from birdie.bus.session import SessionOptions, open_session

    overrides = LOW_LATENCY if variant.endswith(LOW_LATENCY_SUFFIX) else {}
    return open_session(SessionOptions(connect=(endpoint,), overrides=overrides))


def echo_bus(variant: str, endpoint: str, direct: bool) -> None:
    """Decode each JointStates ping and publish it back through the typed helpers."""
    import zenoh
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

    from birdie.bus.pubsub import Publisher, Subscriber

    ping_key, pong_key = keys_for(variant)
    done = threading.Event()
    with _zenoh_session(endpoint, variant) as session:
        pub = Publisher(
            session, pong_key, JointStates, express=True, priority=zenoh.Priority.REAL_TIME
        )

        def on_ping(received) -> None:
            if not received.message.joints:
                done.set()
                return
            pub.put(received.message, stamp_ns=received.stamp_ns)

        Subscriber(session, ping_key, JointStates, on_ping, direct=direct)
        print("ready", flush=True)
        done.wait()


def echo_zenoh(variant: str, endpoint: str) -> None:
    """Publish each raw ping payload back."""
    import zenoh

    ping_key, pong_key = keys_for(variant)
    done = threading.Event()
    with _zenoh_session(endpoint, variant) as session:
        pub = session.declare_publisher(pong_key, express=True, priority=zenoh.Priority.REAL_TIME)

        def on_ping(sample) -> None:
            payload = sample.payload.to_bytes()
            if not payload:
                done.set()
                return
            pub.put(payload)

        session.declare_subscriber(ping_key, on_ping)
        print("ready", flush=True)
        done.wait()


def echo_zenoh_attachment(variant: str, endpoint: str) -> None:
    """Publish each raw ping payload back with a stamp/seq attachment: the ping's stamp and
    this key's own sequence number, as a typed echo would."""
    import zenoh

    from birdie.bus.codec import ATTACHMENT

    ping_key, pong_key = keys_for(variant)
    done = threading.Event()
    seq = 0
    with _zenoh_session(endpoint) as session:
        pub = session.declare_publisher(pong_key, express=True, priority=zenoh.Priority.REAL_TIME)

        def on_ping(sample) -> None:
            nonlocal seq
            payload = sample.payload.to_bytes()
            if not payload:
                done.set()
                return
            stamp_ns, _ = ATTACHMENT.unpack(sample.attachment.to_bytes())
            pub.put(payload, attachment=ATTACHMENT.pack(stamp_ns, seq))
            seq += 1

        session.declare_subscriber(ping_key, on_ping)
        print("ready", flush=True)
        done.wait()


def echo_zenoh_by_hand(variant: str, endpoint: str) -> None:
    """Check the encoding, decode the JointStates ping and publish it back re-encoded, with
    the typed publisher's encoding, QoS and attachment, in plain zenoh-python."""
    import zenoh
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

    from birdie.bus.codec import ATTACHMENT, encoding_for

    ping_key, pong_key = keys_for(variant)
    done = threading.Event()
    encoding = zenoh.Encoding(encoding_for(JointStates))
    seq = 0
    with _zenoh_session(endpoint) as session:
        pub = session.declare_publisher(pong_key, **by_hand_qos(encoding))

        def on_ping(sample) -> None:
            nonlocal seq
            if sample.encoding != encoding:
                return
            message = JointStates()
            message.ParseFromString(sample.payload.to_bytes())
            if not message.joints:
                done.set()
                return
            stamp_ns, _ = ATTACHMENT.unpack(sample.attachment.to_bytes())
            pub.put(message.SerializeToString(), attachment=ATTACHMENT.pack(stamp_ns, seq))
            seq += 1

        session.declare_subscriber(ping_key, on_ping)
        print("ready", flush=True)
        done.wait()


def by_hand_qos(encoding) -> dict:
    """The declare_publisher arguments of a typed control-path Publisher (express, real
    time, BLOCK, RELIABLE, its encoding), spelled out in zenoh-python."""
    import zenoh

    return {
        "encoding": encoding,
        "congestion_control": zenoh.CongestionControl.BLOCK,
        "reliability": zenoh.Reliability.RELIABLE,
        "express": True,
        "priority": zenoh.Priority.REAL_TIME,
    }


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
    base = variant.removesuffix(LOW_LATENCY_SUFFIX)
    if base in ("bus", "bus-poll", "bus-direct"):
        echo_bus(variant, endpoint, direct=variant == "bus-direct")
    elif base == "zenoh":
        echo_zenoh(variant, endpoint)
    elif variant == "zenoh-attachment":
        echo_zenoh_attachment(variant, endpoint)
    elif variant == "zenoh-by-hand":
        echo_zenoh_by_hand(variant, endpoint)
    elif variant == "zmq":
        echo_zmq(endpoint)
    else:
        print(f"unknown variant {variant!r}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
