"""The figures of a real-time run: pipeline latencies, the driver's loop, the tracker's frames.

:class:`LatencyMonitor` subscribes (on the launcher's session, on Zenoh's threads) the
tracker's observations, the estimator's intercepts and the controller's commands. Each
carries ``source_stamp_ns``, the wall time its camera frame reached the tracker (the
observation sets it, the intercept and the stroke's commands carry it on), so on the wall
clock every process shares:

- ``camera_to_observation``: frame arrival → the observation's arrival here;
- ``camera_to_intercept``: frame arrival → the intercept's arrival here (as the controller
  receives it);
- ``camera_to_command``: frame arrival → the first command planned from that frame.

Each is an upper bound of the in-graph latency (it includes the last hop to this process),
reported as p50 / p99 / max / n [ms] and a histogram over :data:`HISTOGRAM_EDGES_MS`.

:func:`driver_windows` reads the driver's statuses: its lateness p99 covers the last
``stats_window`` cycles (5000, 10 s at 500 Hz), so the status at each multiple of 5000
cycles gives one 10 s window. :func:`frame_accounting` says which replayed frames the
tracker processed and why the others were dropped.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

import numpy as np
import zenoh

from birdie.bus import keys
from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import BallObservation, DriverStatus, Intercept, JointCommand
from birdie.bus.stats import percentile_summary

#: Histogram bin edges [ms]; the last bin is open-ended.
HISTOGRAM_EDGES_MS = (0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 10.0, 20.0, 50.0, 100.0)
#: Driver cycles one status's timing window covers (the driver's ``stats_window``).
DRIVER_WINDOW_CYCLES = 5000
#: Tracker counters that drop a frame, by the reason reported.
DROP_REASONS = {
    "queue_full": ("queue_dropped",),
    "no_calibration_yet": ("frames_without_calibration",),
    "stale": ("stale_frames",),
    "duplicate": ("duplicate_frames",),
    "bad_image": ("bad_images", "bad_frames"),
    "pipeline_error": ("pipeline_errors",),
}


def latency_summary(values_ms: Sequence[float]) -> dict[str, Any]:
    """p50 / p99 / max / n [ms] and the histogram (``edges_ms``, ``counts``)."""
    summary = percentile_summary(values_ms, maximum=True, digits=3, empty=0.0)
    counts, _ = np.histogram(np.asarray(values_ms, dtype=float), bins=[*HISTOGRAM_EDGES_MS, np.inf])
    summary["histogram"] = {"edges_ms": list(HISTOGRAM_EDGES_MS), "counts": counts.tolist()}
    return summary


class LatencyMonitor:
    """Collects the three latencies of the module docstring on ``session``."""

    def __init__(self, session: zenoh.Session) -> None:
        self._lock = threading.Lock()
        self.values_ms: dict[str, list[float]] = {
            "camera_to_observation": [],
            "camera_to_intercept": [],
            "camera_to_command": [],
        }
        self._last_command_source = 0
        self._subscribers = [
            Subscriber(
                session, keys.TRACKER_BALL, BallObservation, self._on_observation, direct=True
            ),
            Subscriber(
                session, keys.ESTIMATOR_INTERCEPT, Intercept, self._on_intercept, direct=True
            ),
            Subscriber(session, keys.WAM_COMMAND, JointCommand, self._on_command, direct=True),
        ]

    def _add(self, name: str, received: Received) -> None:
        source = received.message.source_stamp_ns
        if source > 0:
            with self._lock:
                self.values_ms[name].append((received.recv_ns - source) / 1e6)

    def _on_observation(self, received: Received[BallObservation]) -> None:
        self._add("camera_to_observation", received)

    def _on_intercept(self, received: Received[Intercept]) -> None:
        self._add("camera_to_intercept", received)

    def _on_command(self, received: Received[JointCommand]) -> None:
        source = received.message.source_stamp_ns
        if source > 0 and source != self._last_command_source:
            self._last_command_source = source
            self._add("camera_to_command", received)

    def summary(self) -> dict[str, Any]:
        """Each latency's :func:`latency_summary`."""
        with self._lock:
            return {name: latency_summary(list(v)) for name, v in self.values_ms.items()}


def _counters(status: DriverStatus | None) -> dict[str, int]:
    return {} if status is None else {c.name: int(c.value) for c in status.counters}


def driver_windows(statuses: Sequence[DriverStatus]) -> dict[str, Any]:
    """The loop lateness p99 of each 10 s window [µs], the worst, missed deadlines and
    cycles, from the driver's statuses in order (an unfinished last window counts too)."""
    windows: list[int] = []
    last: dict[str, int] = {}
    boundary = DRIVER_WINDOW_CYCLES
    for status in statuses:
        values = _counters(status)
        if "lateness_p99_us" not in values:
            continue
        last = values
        if values.get("cycles", 0) >= boundary:
            windows.append(values["lateness_p99_us"])
            boundary = (values["cycles"] // DRIVER_WINDOW_CYCLES + 1) * DRIVER_WINDOW_CYCLES
    if last and last.get("cycles", 0) > boundary - DRIVER_WINDOW_CYCLES:
        windows.append(last["lateness_p99_us"])
    return {
        "window_cycles": DRIVER_WINDOW_CYCLES,
        "window_p99_us": windows,
        "worst_window_p99_us": max(windows) if windows else None,
        "lateness_max_us": last.get("lateness_max_us"),
        "missed_deadlines": last.get("missed_deadlines"),
        "cycles": last.get("cycles"),
    }


def frame_accounting(
    recorded_frames: Sequence[tuple[str, int]],
    hil_frames: Sequence[tuple[str, int]],
    *,
    offset_ns: int,
    replayed: int,
    replay_skipped: dict[str, int],
    tracker_status: DriverStatus | None,
) -> tuple[dict[str, Any], list[int]]:
    """The ``frames`` block of hil.json, and the stamps (recorded clock) of the frames the
    recorded run's tracker processed and the HIL one did not. recorded_frames, hil_frames:
    (camera id, stamp [ns]) of each processed frame; replayed: frames the replayer sent."""
    seen = {(camera, stamp - offset_ns) for camera, stamp in hil_frames}
    dropped = sorted(stamp for camera, stamp in recorded_frames if (camera, stamp) not in seen)
    counters = _counters(tracker_status)
    reasons = {
        reason: sum(counters.get(name, 0) for name in names)
        for reason, names in DROP_REASONS.items()
    }
    reasons.update({f"replay_{name}": n for name, n in replay_skipped.items()})
    reasons = {reason: n for reason, n in reasons.items() if n}
    block = {
        "replayed": replayed,
        "processed": len(hil_frames),
        "dropped": len(dropped),
        "dropped_reasons": reasons,
        "unattributed": max(0, len(dropped) - sum(reasons.values())),
    }
    return block, dropped
