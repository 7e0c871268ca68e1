"""The rally's monitor: outcomes counted, a driver left in FAULT after a serve is reset
and reported."""

from __future__ import annotations

import pytest

from birdie.bus.pubsub import Received
from birdie.bus.schemas.birdie_pb2 import (
    Counter,
    DriverState,
    DriverStatus,
    Intercept,
    JointCommand,
    Outcome,
    ServeOutcome,
)
from birdie.launch.rally import RallyMonitor


def _received(message) -> Received:
    return Received("birdie/test", message, 0, 0, 0)


def test_a_faulted_driver_is_reset_after_the_serve_and_reported() -> None:
    """A serve that ends with the driver in FAULT triggers one reset and one reported
    fault naming the serve and the fault; serves with a healthy driver trigger none, and
    the summary counts the outcomes."""
    resets: list[int] = []
    monitor = RallyMonitor(3, reset=lambda: resets.append(1))
    healthy = DriverStatus(state=DriverState.DRIVER_STREAMING)
    faulted = DriverStatus(state=DriverState.DRIVER_FAULT, faults=["tracking_error: 0.25 rad"])
    monitor.on_driver_status(_received(healthy))
    monitor.on_outcome(_received(ServeOutcome(serve_id=0, outcome=Outcome.OUTCOME_RETURNED)))
    monitor.on_driver_status(_received(faulted))
    monitor.on_outcome(_received(ServeOutcome(serve_id=1, outcome=Outcome.OUTCOME_MISSED)))
    monitor.on_driver_status(_received(healthy))
    monitor.on_outcome(_received(ServeOutcome(serve_id=2, outcome=Outcome.OUTCOME_RETURNED)))
    summary = monitor.summary()
    assert resets == [1]
    assert summary["driver_faults"] == ["serve 1: tracking_error: 0.25 rad"]
    assert summary["serves"] == 3 and summary["returned"] == 2
    assert monitor.done.is_set()


def _status(**counters: int) -> DriverStatus:
    return DriverStatus(
        state=DriverState.DRIVER_STREAMING,
        counters=[Counter(name=k, value=v) for k, v in counters.items()],
    )


def test_driver_loop_figures_cover_the_whole_run() -> None:
    """rally.json's driver_loop holds the worst window p99 and the worst lateness over
    every status, and the latest cumulative missed deadlines and cycles; a lockstep
    driver (no lateness counters) gives an empty entry."""
    monitor = RallyMonitor(1)
    assert monitor.summary()["driver_loop"] == {}
    for p99, worst, missed, cycles in (
        (120, 400, 0, 5000),
        (850, 2600, 3, 10000),
        (90, 300, 3, 15000),
    ):
        monitor.on_driver_status(
            _received(
                _status(
                    lateness_p99_us=p99,
                    lateness_max_us=worst,
                    missed_deadlines=missed,
                    cycles=cycles,
                )
            )
        )
    assert monitor.summary()["driver_loop"] == {
        "lateness_p99_us_worst_window": 850,
        "lateness_max_us": 2600,
        "missed_deadlines": 3,
        "cycles": 15000,
    }


def test_intercept_and_command_latencies_are_reported_from_the_frame_arrival() -> None:
    """latency_ms holds camera_to_intercept from every intercept caused by a frame (a time
    step's has source_stamp_ns 0 and is left out) and camera_to_command from each command's
    first planning from a new frame."""
    monitor = RallyMonitor(1)
    for source, arrival in ((1_000_000, 3_000_000), (2_000_000, 6_000_000), (0, 9_000_000)):
        intercept = Intercept(source_stamp_ns=source)
        monitor.on_intercept(Received("birdie/estimator/intercept", intercept, 0, 0, arrival))
    for arrival in (11_000_000, 12_000_000):
        command = JointCommand(source_stamp_ns=1_000_000)
        monitor.on_command(Received("birdie/wam/command", command, 0, 0, arrival))
    latency = monitor.summary()["latency_ms"]
    assert latency["camera_to_intercept"] == {"p50": 3.0, "p99": pytest.approx(3.98), "n": 2}
    assert latency["camera_to_command"] == {"p50": 10.0, "p99": 10.0, "n": 1}
