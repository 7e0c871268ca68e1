"""Publisher side of the recorder benchmark: ``python -m ... KIND COUNT ENDPOINT``.

Listens on ENDPOINT (prints "listening"), waits for one subscriber (prints "ready"), publishes COUNT messages as fast as the
reliable, blocking bus allows, prints the elapsed time, then a zero-length end marker.
KIND: small (a 7-joint JointStates) or image (640x480 noisy mono8 RawImage).
"""

from __future__ import annotations

import sys
import time

import numpy as np

KEY = "birdie/bench/recorder"


def main() -> int:
    kind, count, endpoint = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

    from birdie.bus.joint_states import to_joint_states
    from birdie.bus.pubsub import Publisher
    from birdie.bus.session import SessionOptions, open_session

    rng = np.random.default_rng(0)
    if kind == "small":
        message_type = JointStates
        payloads = [to_joint_states(0, np.zeros(7), np.zeros(7)).SerializeToString()]
    else:
        message_type = RawImage
        payloads = [
            RawImage(
                width=640,
                height=480,
                encoding="mono8",
                step=640,
                data=rng.normal(90, 6, (480, 640)).clip(0, 255).astype(np.uint8).tobytes(),
            ).SerializeToString()
            for _ in range(8)
        ]
    with open_session(SessionOptions(listen=(endpoint,), connect=())) as session:
        pub = Publisher(session, KEY, message_type)
        raw = session.declare_publisher(KEY + "/end")
        print("listening", flush=True)
        deadline = time.monotonic() + 20
        while not pub.has_subscribers and time.monotonic() < deadline:
            time.sleep(0.05)
        print("ready", flush=True)
        time.sleep(0.5)
        start = time.perf_counter()
        for i in range(count):
            pub.put_bytes(payloads[i % len(payloads)])
        elapsed = time.perf_counter() - start
        raw.put(b"end")
        print(f"{elapsed:.6f}", flush=True)
        time.sleep(1.0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
