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

Two more figures say how much of the p99 is the filter's work and how much the machine's.
The default filter runs the stream three times over (``filter_step`` and two more passes,
each a new filter, interleaved with the rest); the filter is deterministic, so each
cycle's work is the same in every pass, while an interrupt or a preemption rarely hits the
same cycle in all three: ``work`` is the percentile of the per-cycle minimum over the
passes. ``busy_python_same_median`` is a pure-Python loop (a sum of squares) whose length
is tuned, block by block, to take the filter's median time; its p99 is what this machine
makes of Python work of the same length that has no tail of its own.
Goal: default filter step ≤ 60 µs p99.
"""

from __future__ import annotations

import gc
import time

import numpy as np
from ruckig import InputParameter, OutputParameter, Ruckig

from birdie.bus.stats import percentile_summary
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
        **percentile_summary(wall, unit="us", digits=1, maximum=True, count=False),
        **percentile_summary(cpu, unit="us", prefix="cpu_", digits=1, count=False),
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


def _busy(n: int) -> int:
    total = 0
    for i in range(n):
        total += i * i
    return total


class _BusyRun:
    """A fixed amount of pure-Python work per cycle (a sum of squares over ``n`` integers)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.times: list[int] = []
        self.cpu: list[int] = []

    def block(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, start: int, stop: int) -> None:
        n = self.n
        for _ in range(start, stop):
            begin, begin_cpu = time.perf_counter_ns(), time.thread_time_ns()
            _busy(n)
            self.cpu.append(time.thread_time_ns() - begin_cpu)
            self.times.append(time.perf_counter_ns() - begin)

    def result(self) -> dict:
        return {**_summary(self.times, self.cpu), "iterations_at_end": self.n}


def _calibrate_busy(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> int:
    """A first guess at the busy-loop length whose median time matches the default filter's
    median step, both measured here on the first 500 cycles of the stream (the run then
    keeps the two medians together, block by block)."""
    probe = _FilterRun(check_brake=False)
    probe.block(q, qd, qdd, 0, min(500, len(q)))
    target = float(np.median(probe.times))
    n = 200
    for _ in range(4):
        times = []
        for _ in range(300):
            begin = time.perf_counter_ns()
            _busy(n)
            times.append(time.perf_counter_ns() - begin)
        n = max(1, round(n * target / float(np.median(times))))
    return n


def _retune(busy: _BusyRun, reference: list[int], size: int) -> None:
    """Scale the busy loop by the ratio of the last block's medians (at most ×/÷ 1.25 per
    block), so that its median follows the filter's through the run."""
    ratio = float(np.median(reference[-size:])) / float(np.median(busy.times[-size:]))
    busy.n = max(1, round(busy.n * min(1.25, max(0.8, ratio))))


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
    block = 250
    apply_realtime_hygiene(priority=0, lock_memory=False)
    try:
        busy_n = _calibrate_busy(q, qd, qdd)
        gc.collect(1)
        runs = {
            "filter_step": _FilterRun(check_brake=False),
            "filter_step_pass_2": _FilterRun(check_brake=False),
            "filter_step_pass_3": _FilterRun(check_brake=False),
            "busy_python_same_median": _BusyRun(busy_n),
            "filter_step_check_brake": _FilterRun(check_brake=True),
            "ruckig_update": _RuckigRun(),
            "gc_enabled": _FilterRun(check_brake=False, collector=True),
        }
        for start in range(0, n, block):
            stop = min(n, start + block)
            for bench in runs.values():
                bench.block(q, qd, qdd, start, stop)
            _retune(runs["busy_python_same_median"], runs["filter_step"].times, stop - start)
            gc.collect(1)
    finally:
        release_gc()
    passes = [runs.pop(name) for name in ("filter_step_pass_2", "filter_step_pass_3")]
    first = runs["filter_step"]
    work = np.minimum.reduce([np.array(r.times) for r in (first, *passes)]) / 1000.0
    work_cpu = np.minimum.reduce([np.array(r.cpu) for r in (first, *passes)]) / 1000.0
    results = {name: bench.result() for name, bench in runs.items()}
    return {
        "cycles": n,
        **results,
        "work": {
            "passes": 1 + len(passes),
            **percentile_summary(work, unit="us", digits=1, maximum=True, count=False),
            **percentile_summary(work_cpu, (99,), unit="us", prefix="cpu_", digits=1, count=False),
        },
        "p99_ratio_to_busy_python": round(
            results["filter_step"]["p99_us"] / results["busy_python_same_median"]["p99_us"], 2
        ),
        "goal_p99_us": 60.0,
    }
