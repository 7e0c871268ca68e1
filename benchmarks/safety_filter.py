"""WAM safety filter step (Ruckig + every check, a new target every 2 ms cycle) vs bare Ruckig.

The stream is a stroke-like periodic reference with feed-forward acceleration (joint speeds up
to ≈ 1.4 rad/s, accelerations up to ≈ 7 rad/s²), the kind the controller sends. Figures:
per-cycle time of ``SafetyFilter.step`` as configured by default (keep-out on the trajectory to
each target) and with ``check_brake`` (keep-out through each plan's brake too), and the bare
Ruckig streaming idiom (``update`` + ``pass_to_input``) on the same targets. The three run
interleaved in blocks of 250 cycles so that load from other processes hits them alike.
The collector runs as in the driver's loop (:mod:`birdie.drivers.wam.realtime`): frozen and
disabled, the young generations collected between blocks (every 0.5 s of cycles, outside the
timed part; the driver collects every ``gc_collect_period_s`` = 1 s). Without that, a
collector pass lands inside some cycles and sets the p99 (``gc_enabled`` in the output:
the default filter with the collector on, for comparison).
Goal: default filter step ≤ 60 µs p99.
"""

from __future__ import annotations

import gc
import os
import time

import numpy as np
from ruckig import InputParameter, OutputParameter, Ruckig

from birdie.drivers.wam.limits import JointLimits
from birdie.drivers.wam.realtime import apply_realtime_hygiene, release_gc
from birdie.drivers.wam.safety import REJECTION_REASONS, JointTarget, SafetyConfig, SafetyFilter

NAME = "safety_filter"

DT = 0.002
READY = np.array([0.0, 0.6, 0.0, 1.6, 0.0, 0.4, 0.0])
AMPLITUDE = np.array([0.7, 0.6, 0.3, -0.6, 0.3, 0.6, 0.3])
OMEGA = np.pi


def reference(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities, accelerations (n, 7) of q = READY + A (1 − cos ωt)² / 4, which
    starts at rest with zero acceleration and jerk, so the filter can follow it exactly."""
    t = DT * np.arange(1, n + 1)[:, None]
    c, s = np.cos(OMEGA * t), np.sin(OMEGA * t)
    return (
        READY + 0.25 * AMPLITUDE * (1.0 - c) ** 2,
        0.5 * AMPLITUDE * OMEGA * (1.0 - c) * s,
        0.5 * AMPLITUDE * OMEGA**2 * (s * s + (1.0 - c) * c),
    )


def _summary(wall_ns: list[int], cpu_ns: list[int]) -> dict[str, float]:
    """Wall-clock percentiles (what the loop sees) and thread-CPU percentiles (the work itself,
    without the time other processes held the core) [µs]."""
    wall = np.array(wall_ns) / 1000.0
    cpu = np.array(cpu_ns) / 1000.0
    return {
        "p50_us": round(float(np.percentile(wall, 50)), 1),
        "p99_us": round(float(np.percentile(wall, 99)), 1),
        "max_us": round(float(wall.max()), 1),
        "cpu_p50_us": round(float(np.percentile(cpu, 50)), 1),
        "cpu_p99_us": round(float(np.percentile(cpu, 99)), 1),
    }


class _FilterRun:
    """The safety filter on the stream, one block of cycles at a time."""

    def __init__(self, *, check_brake: bool, collector: bool = False) -> None:
        self.filter = SafetyFilter(READY, SafetyConfig(check_brake=check_brake))
        self.collector = collector
        self.times: list[int] = []
        self.cpu: list[int] = []

    def block(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, start: int, stop: int) -> None:
        filt = self.filter
        if self.collector:
            gc.enable()
        for k in range(start, stop):
            now = (k + 1) * 2_000_000
            command = JointTarget(q[k], qd[k], now, k, qdd[k])
            begin, begin_cpu = time.perf_counter_ns(), time.thread_time_ns()
            filt.step(now, command)
            self.cpu.append(time.thread_time_ns() - begin_cpu)
            self.times.append(time.perf_counter_ns() - begin)
        gc.disable()

    def result(self) -> dict:
        filt = self.filter
        return {
            **_summary(self.times, self.cpu),
            "accepted": filt.counters["accepted"],
            "rejected": int(sum(filt.counters[r] for r in REJECTION_REASONS)),
            "full_keepout_checks": filt.guard.full_checks,
            "certificate_hits": filt.guard.certificate_hits,
        }


class _RuckigRun:
    """Bare Ruckig streaming (update + pass_to_input) on the same targets."""

    def __init__(self) -> None:
        limits = JointLimits()
        self.otg = Ruckig(7, DT)
        self.inp = InputParameter(7)
        self.out = OutputParameter(7)
        inp = self.inp
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = (
            limits.velocity,
            limits.acceleration,
            limits.jerk,
        )
        inp.current_position = READY.tolist()
        inp.current_velocity = [0.0] * 7
        inp.current_acceleration = [0.0] * 7
        self.times: list[int] = []
        self.cpu: list[int] = []

    def block(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, start: int, stop: int) -> None:
        inp, out = self.inp, self.out
        for k in range(start, stop):
            begin, begin_cpu = time.perf_counter_ns(), time.thread_time_ns()
            inp.target_position = q[k].tolist()
            inp.target_velocity = qd[k].tolist()
            inp.target_acceleration = qdd[k].tolist()
            self.otg.update(inp, out)
            out.pass_to_input(inp)
            self.cpu.append(time.thread_time_ns() - begin_cpu)
            self.times.append(time.perf_counter_ns() - begin)

    def result(self) -> dict:
        return _summary(self.times, self.cpu)


def run(*, quick: bool) -> dict:
    """Per-cycle times of the filter (default, and with the brake check) and of bare Ruckig."""
    n = 1500 if quick else 15000
    q, qd, qdd = reference(n)
    runs = {
        "filter_step": _FilterRun(check_brake=False),
        "filter_step_check_brake": _FilterRun(check_brake=True),
        "ruckig_update": _RuckigRun(),
        "gc_enabled": _FilterRun(check_brake=False, collector=True),
    }
    block = 250
    apply_realtime_hygiene(priority=0, lock_memory=False)
    try:
        for start in range(0, n, block):
            for bench in runs.values():
                bench.block(q, qd, qdd, start, min(n, start + block))
            gc.collect(1)
    finally:
        release_gc()
    return {
        "cycles": n,
        "load_average_1min": round(os.getloadavg()[0], 2),
        **{name: bench.result() for name, bench in runs.items()},
        "goal_p99_us": 60.0,
    }
