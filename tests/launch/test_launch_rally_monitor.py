"""The rally's monitor: outcomes counted, a driver left in FAULT after a serve is reset
and reported."""

from __future__ import annotations

from birdie.bus.pubsub import Received
from birdie.bus.schemas.birdie_pb2 import (
    Counter,
    DriverState,
    DriverStatus,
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
