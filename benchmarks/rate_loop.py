"""Rate-loop lateness at 500 Hz: birdie's Rate next to a bare sleep-then-spin loop.

Both run in this process, one after the other, for the same duration; lateness is the
wake-up time minus the absolute deadline.
"""

from __future__ import annotations

import time

import numpy as np

from birdie.bus.rate import Rate

NAME = "rate_loop"
HZ = 500.0


def _bare_loop(duration_s: float, spin_s: float) -> dict:
    period = 1.0 / HZ
    n = int(duration_s * HZ)
    late = np.empty(n)
    start = time.perf_counter()
    missed = 0
    k = 0
    for i in range(n):
        k += 1
        deadline = start + k * period
        remaining = deadline - time.perf_counter()
        if remaining > spin_s:
            time.sleep(remaining - spin_s)
        now = time.perf_counter()
        while now < deadline:
            now = time.perf_counter()
        late[i] = now - deadline
        if late[i] >= period:
            skipped = int(late[i] // period)
            missed += skipped
            k += skipped
    us = late * 1e6
    return {
        "p50_us": round(float(np.percentile(us, 50)), 1),
        "p99_us": round(float(np.percentile(us, 99)), 1),
        "max_us": round(float(us.max()), 1),
        "missed": missed,
        "cycles": n,
    }


def birdie_loop(duration_s: float, spin_s: float = 0.0003) -> dict:
    """Lateness summary of birdie's Rate at 500 Hz for ``duration_s`` seconds."""
    rate = Rate(HZ, spin_s=spin_s, window=int(duration_s * HZ) + 10)
    for _ in range(int(duration_s * HZ)):
        rate.sleep()
    s = rate.stats()
    return {
        "p50_us": round(s.p50_us, 1),
        "p99_us": round(s.p99_us, 1),
        "max_us": round(s.max_us, 1),
        "missed": s.missed,
        "cycles": s.cycles,
    }


def run(*, quick: bool = False) -> dict:
    """Lateness percentiles and missed deadlines of both loops."""
    duration = 5.0 if quick else 30.0
    spin = 0.0003
    bare = _bare_loop(duration, spin)
    ours = birdie_loop(duration, spin)
    return {
        "hz": HZ,
        "duration_s": duration,
        "spin_s": spin,
        "birdie_rate": ours,
        "bare_sleep_spin": bare,
        "p99_ratio": round(ours["p99_us"] / bare["p99_us"], 2) if bare["p99_us"] else None,
    }
