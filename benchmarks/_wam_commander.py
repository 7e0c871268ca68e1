"""The commander of the ``wam_driver`` benchmark (run as a separate process).

``python -m birdie.benchmarks._wam_commander ENDPOINT`` streams a sway of joint 1 about the
driver's default home (0.15 rad, 2 s period, with velocity and acceleration) on
``birdie/wam/command`` at 500 Hz, stamped with the rig's clock (as the controller stamps its
commands), until it is signalled.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time

import zenoh

from birdie.bus import keys
from birdie.bus.clock import SimClock
from birdie.bus.pubsub import Publisher
from birdie.bus.rate import Rate
from birdie.bus.schemas.birdie_pb2 import JointCommand
from birdie.bus.session import SessionOptions, open_session
from birdie.drivers.wam.states import DEFAULT_HOME


def stream(endpoint: str, stop: threading.Event) -> None:
    """Publish the sway at 500 Hz until ``stop`` is set."""
    with open_session(SessionOptions(connect=(endpoint,))) as session:
        publisher = Publisher(
            session, keys.WAM_COMMAND, JointCommand, express=True, priority=zenoh.Priority.REAL_TIME
        )
        clock = SimClock(session)
        rate, start, seq = Rate(500.0), time.monotonic(), 0
        w = math.pi
        while not stop.is_set():
            t = time.monotonic() - start
            position, velocity, acceleration = list(DEFAULT_HOME), [0.0] * 7, [0.0] * 7
            position[0] += 0.15 * math.sin(w * t)
            velocity[0] = 0.15 * w * math.cos(w * t)
            acceleration[0] = -0.15 * w * w * math.sin(w * t)
            stamp = clock.now_ns()
            publisher.put(
                JointCommand(
                    stamp_ns=stamp,
                    seq=seq,
                    position=position,
                    velocity=velocity,
                    acceleration=acceleration,
                ),
                stamp_ns=stamp,
            )
            seq += 1
            rate.sleep()
        publisher.close()
        clock.close()


if __name__ == "__main__":
    halt = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: halt.set())
    stream(sys.argv[1], halt)
