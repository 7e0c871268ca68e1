"""A node for the runtime tests: ``python node_fixture.py NAME ENDPOINT [hang|gil]``.

hang: its shutdown never returns (the runtime must force the exit).
gil: on a line on stdin it holds the GIL in a C call for 3 s (token stays, heartbeat stops).
"""

from __future__ import annotations

import ctypes
import gc
import sys
import time

from birdie.bus.node import Node, NodeOptions, NodeRuntime, run_node
from birdie.bus.session import SessionOptions


class FixtureNode(Node):
    def __init__(self, mode: str) -> None:
        self.mode = mode

    def configure(self, runtime: NodeRuntime) -> None:
        print("configured", flush=True)

    def run(self, runtime: NodeRuntime) -> None:
        print(f"frozen {gc.get_freeze_count()}", flush=True)
        if self.mode == "gil":
            sys.stdin.readline()
            # libc sleep() through PyDLL keeps the GIL for the whole call.
            ctypes.PyDLL(None).sleep(3)
        while not runtime.wait(0.05):
            runtime.loop_iterations += 1

    def shutdown(self, runtime: NodeRuntime) -> None:
        if self.mode == "hang":
            time.sleep(60)


if __name__ == "__main__":
    name, endpoint = sys.argv[1], sys.argv[2]
    mode = sys.argv[3] if len(sys.argv) > 3 else "normal"
    options = NodeOptions(
        name=name, session=SessionOptions(connect=(endpoint,)), shutdown_timeout_s=1.0
    )
    sys.exit(run_node(FixtureNode(mode), options))
