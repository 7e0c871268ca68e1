"""Rate-loop lateness at 500 Hz: birdie's Rate next to a bare sleep-then-spin loop.

Both run in this process, taking turns in one-second blocks for the same total duration
(so that load from other processes falls on both alike); lateness is the wake-up time
minus the absolute deadline, and a wake-up a whole period late or more counts the
deadlines it missed.
"""

from __future__ import annotations

import time

import numpy as np

from birdie.bus.rate import Rate
from birdie.bus.stats import percentile_summary

NAME = "rate_loop"
HZ = 500.0
BLOCK_S = 1.0


def _bare_block(cycles: int, spin_s: float) -> tuple[list[float], int]:
    """A bare sleep-then-spin loop: lateness of each wake-up [s] and deadlines missed."""
    period = 1.0 / HZ
    late: list[float] = []
    start = time.perf_counter()
    missed = 0
    k = 0
    for _ in range(cycles):
        k += 1
        deadline = start + k * period
        remaining = deadline - time.perf_counter()
        if remaining > spin_s:
            time.sleep(remaining - spin_s)
        now = time.perf_counter()
        while now < deadline:
            now = time.perf_counter()
        late.append(now - deadline)
        if late[-1] >= period:
            skipped = int(late[-1] // period)
            missed += skipped
            k += skipped
    return late, missed


def _birdie_block(cycles: int, spin_s: float) -> tuple[list[float], int]:
    """birdie's Rate for ``cycles`` wake-ups: lateness [s] and deadlines missed."""
    rate = Rate(HZ, spin_s=spin_s, window=cycles + 10)
    late = [rate.sleep() for _ in range(cycles)]
    return late, rate.missed


def _summary(late: list[float], missed: int) -> dict:
    us = np.asarray(late) * 1e6
    return {
        **percentile_summary(us, unit="us", digits=1, maximum=True, count=False),
        "missed": missed,
        "cycles": len(late),
    }


def birdie_loop(duration_s: float, spin_s: float = 0.0003) -> dict:
    """Lateness summary of birdie's Rate at 500 Hz for ``duration_s`` seconds."""
    return _summary(*_birdie_block(int(duration_s * HZ), spin_s))


def run(*, quick: bool = False) -> dict:
    """Lateness percentiles and missed deadlines of both loops, interleaved."""
    duration = 5.0 if quick else 30.0
    spin = 0.0003
    cycles = int(BLOCK_S * HZ)
    loops = {"birdie_rate": _birdie_block, "bare_sleep_spin": _bare_block}
    late: dict[str, list[float]] = {name: [] for name in loops}
    missed = dict.fromkeys(loops, 0)
    for _ in range(int(duration / BLOCK_S)):
        for name, block in loops.items():
            block_late, block_missed = block(cycles, spin)
            late[name].extend(block_late)
            missed[name] += block_missed
    ours = _summary(late["birdie_rate"], missed["birdie_rate"])
    bare = _summary(late["bare_sleep_spin"], missed["bare_sleep_spin"])
    return {
        "hz": HZ,
        "duration_s": duration,
        "block_s": BLOCK_S,
        "spin_s": spin,
        "birdie_rate": ours,
        "bare_sleep_spin": bare,
        "p99_ratio": round(ours["p99_us"] / bare["p99_us"], 2) if bare["p99_us"] else None,
    }
