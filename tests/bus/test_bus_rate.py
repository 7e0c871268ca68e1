"""Rate loop: absolute deadlines, lateness statistics and missed-deadline counting."""

from __future__ import annotations

import time

import pytest

from birdie.bus.errors import BusError
from birdie.bus.rate import Rate


def test_average_period_is_exact_over_many_cycles() -> None:
    """Absolute deadlines: 200 cycles at 500 Hz take 0.4 s, lateness does not accumulate."""
    rate = Rate(500.0)
    start = time.perf_counter()
    for _ in range(200):
        rate.sleep()
    elapsed = time.perf_counter() - start
    assert elapsed == pytest.approx(0.4, abs=0.02)
    assert rate.cycles == 200


def test_a_stall_counts_missed_deadlines_and_keeps_phase() -> None:
    """A 25 ms stall at 500 Hz misses about 12 deadlines; later deadlines stay on the grid."""
    rate = Rate(500.0)
    rate.sleep()
    time.sleep(0.025)
    rate.sleep()
    assert 10 <= rate.missed <= 14
    phase = (rate.next_deadline - rate._start) / rate.period
    assert phase == pytest.approx(round(phase), abs=1e-6)


def test_stats_report_percentiles() -> None:
    """stats() gives cycles, misses and lateness percentiles in microseconds."""
    rate = Rate(1000.0)
    for _ in range(50):
        rate.sleep()
    stats = rate.stats()
    assert stats.cycles == 50
    assert 0 <= stats.p50_us <= stats.p99_us <= stats.max_us


@pytest.mark.parametrize("hz", [0.0, -5.0, float("nan")])
def test_non_positive_rate_is_refused(hz: float) -> None:
    """A rate that is not > 0 Hz is refused with the field name."""
    with pytest.raises(BusError, match="`hz` must be > 0"):
        Rate(hz)
