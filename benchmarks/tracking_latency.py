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

- ``arrival_to_observation``: the tracker's part: from the same arrival to the
  ``BallObservation``'s arrival here.

It runs twice, side by side: ``birdie`` with the scheduling of the full graph's launch
file (``launch/files/rally.toml``: tracker and estimator under SCHED_FIFO, this receiving
process at the controller's priority, the rig normally scheduled; and its CPU wake-up
latency request, see :mod:`birdie.launch.cpu_latency`), and ``normal_scheduling`` with
every process normally scheduled and no request. Each run reports what the OS granted.
Every child gets its class between fork and exec, the normally scheduled ones explicitly
SCHED_OTHER: a child inherits the class of the thread that forks it, here the receiver's
SCHED_FIFO, which would put the rig above tracker and estimator. The nodes keep Python's
5 ms thread switch interval: 0.5 ms measures no better here.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from birdie.bus import keys
from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import BallObservation, Intercept
from birdie.bus.session import RouterHost, free_loopback_port
from birdie.bus.stats import percentile_summary
from birdie.launch import files as launch_files
from birdie.launch.cpu_latency import cpu_latency_request
from birdie.launch.process import NORMAL, Scheduling, granted_scheduling, set_scheduling
from birdie.launch.spec import load_launch_file

NAME = "tracking_latency"


def _set_own_scheduling(scheduling: Scheduling) -> None:
    """In the child, between fork and exec: exactly ``scheduling`` — not the class of the
    forking thread, which is this process's receiver priority in the ``birdie`` run."""
    with contextlib.suppress(OSError):
        if scheduling.realtime_priority:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(scheduling.realtime_priority))
        else:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def _spawn(
    endpoint: str, name: str, argv: list[str], params: dict, scheduling: Scheduling
) -> tuple[subprocess.Popen, str]:
    env = {
        **os.environ,
        "BIRDIE_ZENOH_ROUTER": endpoint,
        "BIRDIE_NODE_NAME": name,
        "BIRDIE_NODE_PARAMS": json.dumps(params),
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
    }
    proc = subprocess.Popen(
        [sys.executable, "-m", "birdie.launch.cli", *argv],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=functools.partial(_set_own_scheduling, scheduling),
    )
    granted, refused = (
        granted_scheduling(proc.pid, scheduling) if scheduling != NORMAL else ("", "")
    )
    return proc, f"{granted or 'normal'}" + (f" (refused {refused})" if refused else "")


def _launch_scheduling() -> tuple[dict[str, Scheduling], int | None]:
    """The scheduling of tracker, estimator and controller in the full graph's launch file,
    and its CPU wake-up latency request."""
    spec = load_launch_file(Path(launch_files.__file__).parent / "rally.toml")
    nodes = {name: spec.node(name).scheduling for name in ("tracker", "estimator", "controller")}
    return nodes, spec.cpu_dma_latency_us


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
    return percentile_summary(values, unit="ms", digits=3, maximum=True, empty=0.0)


@contextlib.contextmanager
def _receiver_scheduling(scheduling: Scheduling) -> Iterator[str]:
    """This process's threads (Zenoh's included) under ``scheduling`` for the block, as the
    controller's would be; normal scheduling again afterwards, for the benchmarks that follow."""
    if scheduling == NORMAL:
        yield "normal"
        return
    tids = [int(t) for t in os.listdir("/proc/self/task")]
    answers = [set_scheduling(tid, scheduling) for tid in tids]
    refused = {r for _, r in answers if r}
    try:
        yield answers[0][0] + (f" (refused {', '.join(sorted(refused))})" if refused else "")
    finally:
        for tid in (int(t) for t in os.listdir("/proc/self/task")):
            with contextlib.suppress(OSError):
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))


def _measure(
    serves: int, scheduling: dict[str, Scheduling], cpu_dma_latency_us: int | None = None
) -> dict:
    """One real-time run of rig, tracker and estimator, scheduled as given, holding the CPU
    wake-up latency request if one is given."""
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    arrival: list[float] = []
    exposure: list[float] = []
    observed: list[float] = []
    lock = threading.Lock()

    def on_intercept(received: Received[Intercept]) -> None:
        message = received.message
        if message.source_stamp_ns <= 0:
            return
        with lock:
            arrival.append((received.recv_ns - message.source_stamp_ns) / 1e6)
            exposure.append((received.recv_ns - message.stamp_ns) / 1e6)

    def on_observation(received: Received[BallObservation]) -> None:
        if received.message.source_stamp_ns > 0:
            with lock:
                observed.append((received.recv_ns - received.message.source_stamp_ns) / 1e6)

    granted = {}
    with (
        cpu_latency_request(cpu_dma_latency_us) as granted["cpu_dma_latency"],
        _receiver_scheduling(scheduling["controller"]) as granted["receiver"],
        RouterHost(endpoint) as host,
    ):
        Subscriber(host.session, keys.ESTIMATOR_INTERCEPT, Intercept, on_intercept, direct=True)
        Subscriber(host.session, keys.TRACKER_BALL, BallObservation, on_observation, direct=True)
        tracker, granted["tracker"] = _spawn(
            endpoint, "tracker", ["tracker"], {"cameras": ["0", "1"]}, scheduling["tracker"]
        )
        estimator, granted["estimator"] = _spawn(
            endpoint, "estimator", ["estimator"], {}, scheduling["estimator"]
        )
        time.sleep(3.0)
        rig, _ = _spawn(
            endpoint,
            "simrig",
            ["simrig", "--serves", str(serves), "--seed", "0"],
            {"first_serve_s": 1.0, "serve_interval_s": 3.0},
            NORMAL,
        )
        try:
            rig.wait(timeout=60 + 10 * serves)
        finally:
            rig_report = _stop(rig).strip().splitlines()
            _stop(estimator)
            _stop(tracker)
    with lock:
        result = {
            "scheduling": granted,
            "arrival_to_intercept": _percentiles(arrival),
            "arrival_to_observation": _percentiles(observed),
            "exposure_to_intercept": _percentiles(exposure),
        }
    result["rig_report"] = next((line for line in rig_report if "real time" in line), "")
    return result


def run(*, quick: bool = False) -> dict:
    """Latency percentiles over ``serves`` real-time serves, scheduled as the launch file
    asks and normally scheduled; what the OS granted; the rig's real-time reports."""
    serves = 2 if quick else 5
    normal = {name: NORMAL for name in ("tracker", "estimator", "controller")}
    return {
        "serves": serves,
        "normal_scheduling": _measure(serves, normal),
        "birdie": _measure(serves, *_launch_scheduling()),
        "goal": "camera frame -> intercept update p99 <= 3 ms (rig, tracker, estimator only)",
    }
