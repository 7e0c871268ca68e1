"""Demo node: subscribes the talker's JointStates and reports rate, gaps and latency."""

from __future__ import annotations

import argparse
import time

import numpy as np
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

from birdie.bus.demo_talker import DEMO_KEY
from birdie.bus.joint_states import from_joint_states
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node
from birdie.bus.pubsub import Received


class Listener(Node):
    """Counts JointStates from the talker and prints a line per ``report_s``."""

    def __init__(self, report_s: float = 1.0) -> None:
        self.report_s = report_s
        self.latencies_us: list[float] = []

    def configure(self, runtime: NodeRuntime) -> None:
        self.subscriber = runtime.subscriber(DEMO_KEY, JointStates, self._on_state)

    def _on_state(self, received: Received[JointStates]) -> None:
        from_joint_states(received.message)
        self.latencies_us.append((received.recv_ns - received.stamp_ns) / 1e3)

    def run(self, runtime: NodeRuntime) -> None:
        last_count, last_time = 0, time.monotonic()
        while not runtime.wait(self.report_s):
            count = self.subscriber.total("delivered")
            now = time.monotonic()
            window = self.latencies_us[last_count:count]
            p50 = float(np.median(window)) if window else float("nan")
            print(
                f"listener: {count} states, {(count - last_count) / (now - last_time):.0f}/s, "
                f"latency p50 {p50:.0f} us, gaps {self.subscriber.total('seq_gaps')}, "
                f"malformed {self.subscriber.total('malformed') + self.subscriber.total('wrong_type')}",
                flush=True,
            )
            last_count, last_time = count, now
            runtime.loop_iterations += 1

    def shutdown(self, runtime: NodeRuntime) -> None:
        print(f"listener: received {self.subscriber.total('delivered')} in total", flush=True)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser, "listener")


def run(args: argparse.Namespace) -> int:
    return run_node(Listener(), node_options_from_args(args))
