"""WAM driver loop at 500 Hz on the rig backend: lateness next to a bare Rate loop.

Starts a router, ``birdie simrig --no-cameras`` (real time), ``birdie wam`` and a commander
process streaming a sway at 500 Hz (so the safety filter replans every cycle). Once the
driver streams, this process runs a bare :class:`~birdie.bus.rate.Rate` loop at 500 Hz for
the measurement period, on the same loaded machine, then reads the driver's own status at
the end of the period: its loop lateness p50/p99/max and missed deadlines over exactly the
period's cycles (``stats_window``), the filter's calculation time, and the real-time
hygiene it was granted (the bare loop gets none). Goal: driver lateness p99 ≤ 1 ms.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

from birdie.benchmarks.rate_loop import birdie_loop
from birdie.bus import keys
from birdie.bus.pubsub import Subscriber
from birdie.bus.schemas.birdie_pb2 import DriverState, DriverStatus
from birdie.bus.session import RouterHost, SessionOptions, free_loopback_port, open_session

NAME = "wam_driver"
HZ = 500.0


def _start(endpoint: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", *args],
        env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint, "OMP_NUM_THREADS": "1"},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        os.killpg(proc.pid, 2)
    try:
        _, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        _, err = proc.communicate(timeout=5)
    return err or ""


class _Latest:
    def __init__(self) -> None:
        self.status: DriverStatus | None = None
        self.lock = threading.Lock()

    def keep(self, received) -> None:
        with self.lock:
            self.status = received.message

    def wait(self, state: int, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if self.status is not None and self.status.state == state:
                    return
            time.sleep(0.05)
        raise RuntimeError(f"the driver did not reach {DriverState.Name(state)} in {timeout} s")


def run(*, quick: bool = False) -> dict:
    """Driver loop lateness and missed deadlines next to a bare Rate loop, same period."""
    duration = 5.0 if quick else 20.0
    window = int(duration * HZ)
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    params = json.dumps({"stats_window": window, "status_hz": 20.0})
    rig_params = json.dumps({"first_serve_s": 1.0, "scene_hz": 50.0})
    latest = _Latest()
    procs: list[subprocess.Popen] = []
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        status = Subscriber(session, keys.WAM_STATUS, DriverStatus, latest.keep)
        try:
            procs.append(
                _start(
                    endpoint,
                    "birdie.launch.cli",
                    "simrig",
                    "--no-cameras",
                    "--params-json",
                    rig_params,
                )
            )
            procs.append(_start(endpoint, "birdie.launch.cli", "wam", "--params-json", params))
            latest.wait(DriverState.DRIVER_READY, 60.0)
            procs.append(_start(endpoint, "birdie.benchmarks._wam_commander", endpoint))
            latest.wait(DriverState.DRIVER_STREAMING, 30.0)
            bare = birdie_loop(duration)
            with latest.lock:
                final = latest.status
        finally:
            errors = [_stop(p) for p in reversed(procs)]
            status.close()
    values = {c.name: c.value for c in final.counters}
    driver = {
        "p50_us": values["lateness_p50_us"],
        "p99_us": values["lateness_p99_us"],
        "max_us": values["lateness_max_us"],
        "missed_since_start": values["missed_deadlines"],
        "cycles": values["cycles"],
        "filter_calc_p50_us": values["calc_p50_us"],
        "filter_calc_p99_us": values["calc_p99_us"],
        "read_to_send_p50_us": values["read_to_send_p50_us"],
        "read_to_send_p99_us": values["read_to_send_p99_us"],
        "accepted": values["accepted"],
        "watchdog_stops": values["watchdog_stops"],
        "gc_collections": values["gc_collections"],
        "gc_collected": values["gc_collected"],
        "gc_collect_max_us": values["gc_collect_max_us"],
        "state_at_end": DriverState.Name(final.state),
        "realtime_granted": list(final.realtime_granted),
        "realtime_denied": list(final.realtime_denied),
    }
    return {
        "hz": HZ,
        "duration_s": duration,
        "driver_loop": driver,
        "bare_rate_loop": bare,
        "p99_ratio": round(driver["p99_us"] / bare["p99_us"], 2) if bare["p99_us"] else None,
        "goal_p99_us": 1000,
        "driver_summary": errors[1].strip().splitlines()[-1:] if len(errors) > 1 else [],
    }
