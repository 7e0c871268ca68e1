"""Camera frame → intercept latency across processes: rig + tracker + estimator in real time.

The rig (real time, two 200 Hz cameras), the tracker and the estimator run as separate
processes on a loopback router hosted here; this process subscribes the intercepts. For
each intercept two latencies are taken on the wall clock, which every process shares:

- ``arrival_to_intercept``: from the newest frame's arrival at the tracker
  (``source_stamp_ns``) to the intercept's arrival here;
- ``exposure_to_intercept``: from the frame's mid-exposure stamp (the rig's clock, anchored
  to the wall clock in real time) to the intercept's arrival here — it includes the rest of
  the exposure, rendering and the image's transport, and grows when the rig falls behind
  real time (the rig's own report is included).

It runs twice: with the nodes' default thread switch interval (Python's 5 ms,
``NodeOptions.gil_switch_s``: how long a message callback can wait for the GIL while a
node's loop runs Python) and with 0.5 ms.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np

from birdie.bus import keys
from birdie.bus.node import DEFAULT_GIL_SWITCH_S, GIL_SWITCH_ENV
from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import Intercept
from birdie.bus.session import RouterHost

NAME = "tracking_latency"


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _spawn(
    endpoint: str, name: str, argv: list[str], params: dict, gil_switch_s: float
) -> subprocess.Popen:
    env = {
        **os.environ,
        GIL_SWITCH_ENV: str(gil_switch_s),
        "BIRDIE_ZENOH_ROUTER": endpoint,
        "BIRDIE_NODE_NAME": name,
        "BIRDIE_NODE_PARAMS": json.dumps(params),
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
    }
    return subprocess.Popen(
        [sys.executable, "-m", "birdie.launch.cli", *argv],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
    return err or ""


def _percentiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {"p50_ms": 0.0, "p99_ms": 0.0, "max_ms": 0.0, "n": 0}
    a = np.asarray(values)
    p50, p99 = np.percentile(a, [50, 99])
    return {
        "p50_ms": round(float(p50), 3),
        "p99_ms": round(float(p99), 3),
        "max_ms": round(float(a.max()), 3),
        "n": int(a.size),
    }


def _measure(serves: int, gil_switch_s: float) -> dict:
    """One real-time run of rig, tracker and estimator with the given switch interval."""
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    arrival: list[float] = []
    exposure: list[float] = []
    lock = threading.Lock()

    def on_intercept(received: Received[Intercept]) -> None:
        message = received.message
        if message.source_stamp_ns <= 0:
            return
        with lock:
            arrival.append((received.recv_ns - message.source_stamp_ns) / 1e6)
            exposure.append((received.recv_ns - message.stamp_ns) / 1e6)

    with RouterHost(endpoint) as host:
        Subscriber(host.session, keys.ESTIMATOR_INTERCEPT, Intercept, on_intercept, direct=True)
        tracker = _spawn(endpoint, "tracker", ["tracker"], {"cameras": ["0", "1"]}, gil_switch_s)
        estimator = _spawn(endpoint, "estimator", ["estimator"], {}, gil_switch_s)
        time.sleep(3.0)
        rig = _spawn(
            endpoint,
            "simrig",
            ["simrig", "--serves", str(serves), "--seed", "0"],
            {"first_serve_s": 1.0, "serve_interval_s": 3.0},
            gil_switch_s,
        )
        try:
            rig.wait(timeout=60 + 10 * serves)
        finally:
            rig_report = _stop(rig).strip().splitlines()
            _stop(estimator)
            _stop(tracker)
    with lock:
        result = {
            "gil_switch_ms": gil_switch_s * 1e3,
            "arrival_to_intercept": _percentiles(arrival),
            "exposure_to_intercept": _percentiles(exposure),
        }
    result["rig_report"] = next((line for line in rig_report if "real time" in line), "")
    return result


def run(*, quick: bool = False) -> dict:
    """Latency percentiles over ``serves`` real-time serves with the nodes' default thread
    switch interval (Python's 5 ms) and with 0.5 ms; the rig's real-time reports."""
    serves = 2 if quick else 5
    return {
        "serves": serves,
        "birdie": _measure(serves, DEFAULT_GIL_SWITCH_S),
        "switch_0_5ms": _measure(serves, 0.0005),
        "goal": "camera frame -> intercept update p99 <= 3 ms (rig, tracker, estimator only)",
    }
