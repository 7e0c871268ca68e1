"""A stand-in graph for the live view's tests: hosts the router and publishes what the view
draws, with real Zenoh publishers on the keys the stack uses.

``python -m tests.launch.view_publisher ENDPOINT``: the WAM state at 500 Hz at the fixed
configuration :data:`Q` (its message index in joint 1's effort, so a client can count what
it missed), a 64×48 mono8 image of camera ``a`` at 100 Hz, the estimate, intercept and rig
truth at 50 Hz, and camera ``a``'s calibration and pose at 2 Hz. Prints ``ready`` when
publishing, runs until SIGINT/SIGTERM, then prints the number of states sent.
"""

from __future__ import annotations

import signal
import sys
import threading
import time

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from birdie.bus import keys
from birdie.bus.joint_states import to_joint_states
from birdie.bus.pubsub import Publisher
from birdie.bus.schemas.birdie_pb2 import BallEstimate, Intercept, ShuttleTruth
from birdie.bus.session import RouterHost
from birdie.drivers.camera.calibration import CameraModel

Q = (0.3, -0.4, 0.2, 1.1, -0.5, 0.3, 0.7)
WIDTH, HEIGHT = 64, 48
CAMERA = CameraModel.from_pose(
    camera_id="a",
    width=WIDTH,
    height=HEIGHT,
    K=np.array([[50.0, 0, 32.0], [0, 50.0, 24.0], [0, 0, 1]]),
    D=np.zeros(5),
    R_wc=np.array([[0.0, 0, 1], [-1, 0, 0], [0, -1, 0]]),
    t_wc=np.array([-1.0, 0.5, 1.5]),
)
INTERCEPT_COVARIANCE = np.diag([1e-4, 4e-4, 1e-4, 1e-2, 1e-2, 1e-2])


def main() -> int:
    endpoint = sys.argv[1]
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    with RouterHost(endpoint) as host:
        session = host.session
        state = Publisher(session, keys.WAM_STATE, JointStates)
        image = Publisher(session, keys.camera_image("a"), RawImage)
        estimate = Publisher(session, keys.ESTIMATOR_BALL, BallEstimate)
        intercept = Publisher(session, keys.ESTIMATOR_INTERCEPT, Intercept)
        truth = Publisher(session, keys.SIMRIG_TRUTH_SHUTTLE, ShuttleTruth)
        calibration = Publisher(
            session, keys.camera_calibration("a"), type(CAMERA.to_foxglove()[0])
        )
        tf = Publisher(session, keys.TF, FrameTransforms)
        pixels = np.random.default_rng(0).integers(0, 255, (HEIGHT, WIDTH), np.uint8).tobytes()
        print("ready", flush=True)
        start = time.monotonic()
        sent = 0
        while not stop.is_set():
            stamp = time.time_ns()
            effort = np.zeros(7)
            effort[0] = sent
            state.put(to_joint_states(stamp, np.array(Q), np.zeros(7), effort), stamp_ns=stamp)
            sent += 1
            if sent % 5 == 0:
                frame = RawImage(
                    frame_id="camera_a", width=WIDTH, height=HEIGHT, encoding="mono8", step=WIDTH
                )
                frame.data = pixels
                frame.timestamp.FromNanoseconds(stamp)
                image.put(frame, stamp_ns=stamp)
            if sent % 10 == 0:
                position = [0.9, 0.1, 1.4]
                estimate.put(
                    BallEstimate(
                        stamp_ns=stamp,
                        track_id=3,
                        mean=[*position, -5.0, 0.0, 1.0],
                        covariance=np.diag([1e-4, 2e-4, 3e-4, 1, 1, 1]).ravel().tolist(),
                    )
                )
                crossing = Intercept(
                    stamp_ns=stamp, track_id=3, valid=True, x_hit=0.7, time_to_plane_s=0.04
                )
                crossing.position.x, crossing.position.y, crossing.position.z = 0.7, 0.1, 1.45
                crossing.covariance.extend(INTERCEPT_COVARIANCE.ravel().tolist())
                intercept.put(crossing)
                true = ShuttleTruth(stamp_ns=stamp, serve_id=1, in_flight=True)
                true.position.x, true.position.y, true.position.z = 0.9, 0.1, 1.401
                truth.put(true)
            if sent % 250 == 1:
                calibration_message, transform = CAMERA.to_foxglove(stamp_ns=stamp)
                calibration.put(calibration_message, stamp_ns=stamp)
                tf.put(FrameTransforms(transforms=[transform]), stamp_ns=stamp)
            time.sleep(max(0.0, start + sent * 0.002 - time.monotonic()))
    print(f"sent {sent}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
