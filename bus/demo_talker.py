"""Demo node: publishes a 7-joint JointStates sine sweep at 500 Hz through the node runtime."""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import zenoh
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

from birdie.bus import keys
from birdie.bus.joint_states import to_joint_states
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node
from birdie.bus.rate import Rate

DEMO_KEY = f"{keys.ROOT}/demo/joint_states"


class Talker(Node):
    """Publishes JointStates on ``birdie/demo/joint_states`` at ``rate_hz``."""

    def __init__(self, rate_hz: float = 500.0, amplitude: float = 0.5) -> None:
        self.rate_hz = rate_hz
        self.amplitude = amplitude

    def configure(self, runtime: NodeRuntime) -> None:
        self.publisher = runtime.publisher(
            DEMO_KEY, JointStates, express=True, priority=zenoh.Priority.REAL_TIME
        )
        runtime.add_counters(lambda: {"sent": self.publisher.sent})

    def run(self, runtime: NodeRuntime) -> None:
        rate = runtime.rate = Rate(self.rate_hz)
        phases = np.arange(7) * (2 * math.pi / 7)
        velocity = np.zeros(7)
        while not runtime.stopping.is_set():
            t = rate.cycles / self.rate_hz
            position = self.amplitude * np.sin(2 * math.pi * 0.5 * t + phases)
            stamp = time.time_ns()
            self.publisher.put(to_joint_states(stamp, position, velocity), stamp_ns=stamp)
            runtime.loop_iterations += 1
            rate.sleep()
        stats = rate.stats()
        print(
            f"talker: sent {self.publisher.sent} at {self.rate_hz:g} Hz; lateness p50 "
            f"{stats.p50_us:.0f} us p99 {stats.p99_us:.0f} us, missed {stats.missed}",
            flush=True,
        )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser, "talker")
    parser.add_argument("--rate", type=float, default=None, help="publish rate [Hz] (default 500)")


def run(args: argparse.Namespace) -> int:
    options = node_options_from_args(args)
    rate = args.rate if args.rate is not None else float(options.params.get("rate_hz", 500.0))
    return run_node(Talker(rate_hz=rate), options)
