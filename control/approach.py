"""The closest approach of the shuttle to the string-bed centre during a stroke.

:class:`Approach` is one such moment (the term the reward measures, see
:mod:`birdie.control.reward`); :class:`ApproachTracker` finds it from two streams of
stamped samples, shuttle positions and string-bed centres, pairing each shuttle sample with
the racket interpolated to its time.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Approach:
    """Closest approach: time [ns], shuttle and string-bed centre positions [m] (3,) then."""

    stamp_ns: int
    shuttle: np.ndarray
    racket: np.ndarray

    @property
    def distance(self) -> float:
        """Euclidean distance [m]."""
        return float(np.linalg.norm(self.shuttle - self.racket))

    @property
    def l1(self) -> float:
        """Σ_{x,y,z} |x_ball − x_racket| [m]."""
        return float(np.abs(self.shuttle - self.racket).sum())


class ApproachTracker:
    """Closest approach of shuttle positions to the string-bed centre at matching times.

    Racket samples are interpolated linearly to each shuttle sample's time. A shuttle sample
    newer than the newest racket sample waits for it (the two arrive on separate keys);
    samples older than the racket samples' span, or outside the window set by
    :meth:`window`, are not used.
    """

    def __init__(self, capacity: int = 4096) -> None:
        self.closest: Approach | None = None
        self._capacity = capacity
        self._stamps: list[int] = []
        self._centres: list[np.ndarray] = []
        self._window: tuple[int, int] | None = None
        self._pending: list[tuple[int, np.ndarray]] = []

    def window(self, start_ns: int, end_ns: int) -> None:
        """Only look at shuttle samples stamped in [start_ns, end_ns]."""
        self._window = (int(start_ns), int(end_ns))

    def add_racket(self, stamp_ns: int, centre: np.ndarray) -> None:
        """A string-bed centre sample [m] (3,); samples older than the last one are dropped."""
        if self._stamps and stamp_ns <= self._stamps[-1]:
            return
        self._stamps.append(int(stamp_ns))
        self._centres.append(np.asarray(centre, dtype=float))
        if len(self._stamps) > 2 * self._capacity:
            del self._stamps[: self._capacity], self._centres[: self._capacity]
        if self._pending:
            waiting, self._pending = self._pending, []
            for stamp, position in waiting:
                self.add_shuttle(stamp, position)

    def add_shuttle(self, stamp_ns: int, position: np.ndarray) -> None:
        """A shuttle position sample [m] (3,); updates :attr:`closest`."""
        if self._window is not None and not self._window[0] <= stamp_ns <= self._window[1]:
            return
        shuttle = np.asarray(position, dtype=float)
        if not self._stamps or stamp_ns > self._stamps[-1]:
            if len(self._pending) < self._capacity:
                self._pending.append((int(stamp_ns), shuttle.copy()))
            return
        racket = self._racket_at(int(stamp_ns))
        if racket is None:
            return
        candidate = Approach(int(stamp_ns), shuttle.copy(), racket)
        if self.closest is None or candidate.distance < self.closest.distance:
            self.closest = candidate

    def _racket_at(self, stamp_ns: int) -> np.ndarray | None:
        stamps = self._stamps
        if not stamps or stamp_ns < stamps[0] or stamp_ns > stamps[-1]:
            return None
        k = bisect.bisect_left(stamps, stamp_ns)
        if stamps[k] == stamp_ns:
            return self._centres[k].copy()
        t0, t1 = stamps[k - 1], stamps[k]
        f = (stamp_ns - t0) / (t1 - t0)
        return self._centres[k - 1] + f * (self._centres[k] - self._centres[k - 1])

    def clear(self) -> None:
        """Forget samples, window and the closest approach (a new serve)."""
        self.closest = None
        self._stamps.clear()
        self._centres.clear()
        self._pending.clear()
        self._window = None
