"""The rally's monitor: outcomes counted, a driver left in FAULT after a serve is reset
and reported."""

from __future__ import annotations

from birdie.bus.pubsub import Received
from birdie.bus.schemas.birdie_pb2 import DriverState, DriverStatus, Outcome, ServeOutcome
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
