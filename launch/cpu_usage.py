"""CPU seconds of a launch's nodes, from ``/proc/<pid>/stat`` (user + system time).

:class:`CpuSampler` reads every running node's CPU time while the graph runs; each node's
figure is the sum over its processes (a restart is a new process) of the last value seen,
so call :meth:`CpuSampler.sample` once more just before the graph is stopped to take the
run up to that moment.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterable
from pathlib import Path

_TICKS = os.sysconf("SC_CLK_TCK")


def process_cpu_s(pid: int) -> float | None:
    """User + system CPU time of process ``pid`` [s] (its threads, not its children); None
    when it has gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / _TICKS  # utime, stime (fields 14, 15)


class CpuSampler:
    """Samples the CPU time of the processes ``pids()`` names ((node, pid) pairs) every
    ``period_s`` on a daemon thread while started."""

    def __init__(
        self, pids: Callable[[], Iterable[tuple[str, int | None]]], period_s: float = 0.5
    ) -> None:
        self._pids = pids
        self._period_s = period_s
        self._seen: dict[tuple[str, int], float] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="cpu-sampler", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def sample(self) -> None:
        """Read every named process's CPU time now."""
        for name, pid in self._pids():
            if pid is None:
                continue
            seconds = process_cpu_s(pid)
            if seconds is not None:
                with self._lock:
                    self._seen[(name, pid)] = max(seconds, self._seen.get((name, pid), 0.0))

    def per_node(self) -> dict[str, float]:
        """CPU seconds per node name [s], rounded to 10 ms."""
        totals: dict[str, float] = {}
        with self._lock:
            for (name, _), seconds in self._seen.items():
                totals[name] = totals.get(name, 0.0) + seconds
        return {name: round(seconds, 2) for name, seconds in sorted(totals.items())}

    def _loop(self) -> None:
        while not self._stop.wait(self._period_s):
            self.sample()
