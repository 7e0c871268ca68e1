"""A fixed-rate loop with absolute deadlines that counts missed deadlines.

Deadlines are ``start + k * period``: lateness never accumulates. The loop sleeps until a
short spin margin before the deadline, then spins, because ``time.sleep`` on a loaded
machine wakes up to a few hundred microseconds late. A wake-up later than a whole period
counts the deadlines it passed as missed and resumes on the next future deadline (the
phase is kept; missed cycles are not replayed in a burst).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from birdie.bus.errors import BusError
from birdie.bus.stats import percentile_summary


@dataclass(frozen=True)
class LatenessStats:
    """Lateness of the wake-ups [µs] and deadlines missed over a window."""

    cycles: int
    missed: int
    p50_us: float
    p99_us: float
    max_us: float


class Rate:
    """Paces a loop at ``hz`` with absolute deadlines.

    hz: loop rate [Hz], > 0.
    spin_s: spin margin before each deadline [s] (0 disables spinning).
    clock: monotonic clock in seconds (injectable for tests).
    window: how many recent lateness samples :meth:`stats` summarises.
    """

    def __init__(
        self,
        hz: float,
        *,
        spin_s: float = 0.0003,
        clock: Callable[[], float] = time.perf_counter,
        window: int = 100_000,
    ) -> None:
        if not hz > 0:
            raise BusError(f"`hz` must be > 0, got {hz}")
        if spin_s < 0:
            raise BusError(f"`spin_s` must be >= 0, got {spin_s}")
        self.period = 1.0 / hz
        self.spin_s = spin_s
        self._clock = clock
        self._start = clock()
        self._k = 0
        self.cycles = 0
        self.missed = 0
        self._lateness = np.zeros(window)
        self._n = 0

    @property
    def next_deadline(self) -> float:
        """The next deadline on the loop's clock [s]."""
        return self._start + (self._k + 1) * self.period

    def sleep(self) -> float:
        """Wait for the next deadline; return how late the wake-up was [s]."""
        deadline = self.next_deadline
        remaining = deadline - self._clock()
        if remaining > self.spin_s:
            time.sleep(remaining - self.spin_s)
        now = self._clock()
        while now < deadline:
            now = self._clock()
        late = now - deadline
        self._k += 1
        if late >= self.period:
            skipped = int(late // self.period)
            self.missed += skipped
            self._k += skipped
        self.cycles += 1
        self._lateness[self._n % len(self._lateness)] = late
        self._n += 1
        return late

    def stats(self) -> LatenessStats:
        """Lateness percentiles over the recent window and the total of missed deadlines."""
        n = min(self._n, len(self._lateness))
        if n == 0:
            return LatenessStats(self.cycles, self.missed, 0.0, 0.0, 0.0)
        s = percentile_summary(self._lateness[:n] * 1e6, maximum=True, count=False)
        return LatenessStats(self.cycles, self.missed, s["p50"], s["p99"], s["max"])
