"""WAM safety filter step (Ruckig + every check, a new target every 2 ms cycle) vs bare Ruckig.

The stream is a stroke-like periodic reference with feed-forward acceleration (joint speeds up
to ≈ 1.4 rad/s, accelerations up to ≈ 7 rad/s²), the kind the controller sends. Figures:
per-cycle time of ``SafetyFilter.step`` with the brake keep-out check on (default) and off,
and, in the same run, the bare Ruckig streaming idiom (``update`` + ``pass_to_input``) on the
same targets. Goal: filter step ≤ 60 µs p99.
"""

from __future__ import annotations

import os
import time

import numpy as np
from ruckig import InputParameter, OutputParameter, Ruckig

from birdie.drivers.wam.limits import JointLimits
from birdie.drivers.wam.safety import JointTarget, SafetyConfig, SafetyFilter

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


def _summary(ns: np.ndarray) -> dict[str, float]:
    us = ns / 1000.0
    return {
        "p50_us": round(float(np.percentile(us, 50)), 1),
        "p99_us": round(float(np.percentile(us, 99)), 1),
        "max_us": round(float(us.max()), 1),
    }


def _filter_run(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, *, check_brake: bool) -> dict:
    filt = SafetyFilter(READY, SafetyConfig(check_brake=check_brake))
    times = np.empty(len(q), dtype=np.int64)
    for k in range(len(q)):
        now = (k + 1) * 2_000_000
        command = JointTarget(q[k], qd[k], now, k, qdd[k])
        start = time.perf_counter_ns()
        filt.step(now, command)
        times[k] = time.perf_counter_ns() - start
    guard = filt.guard
    return {
        **_summary(times),
        "accepted": filt.counters["accepted"],
        "rejected": int(
            sum(filt.counters[r] for r in ("keep_out", "overshoot", "infeasible", "out_of_range"))
        ),
        "full_keepout_checks": guard.full_checks,
        "certificate_hits": guard.certificate_hits,
    }


def _ruckig_run(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> dict:
    limits = JointLimits()
    otg = Ruckig(7, DT)
    inp = InputParameter(7)
    out = OutputParameter(7)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = (
        limits.velocity,
        limits.acceleration,
        limits.jerk,
    )
    inp.current_position = READY.tolist()
    inp.current_velocity = [0.0] * 7
    inp.current_acceleration = [0.0] * 7
    times = np.empty(len(q), dtype=np.int64)
    for k in range(len(q)):
        start = time.perf_counter_ns()
        inp.target_position = q[k].tolist()
        inp.target_velocity = qd[k].tolist()
        inp.target_acceleration = qdd[k].tolist()
        otg.update(inp, out)
        out.pass_to_input(inp)
        times[k] = time.perf_counter_ns() - start
    return _summary(times)


def run(*, quick: bool) -> dict:
    """Per-cycle times of the filter (brake check on/off) and of bare Ruckig, same stream."""
    n = 1500 if quick else 15000
    q, qd, qdd = reference(n)
    return {
        "cycles": n,
        "load_average_1min": round(os.getloadavg()[0], 2),
        "filter_step": _filter_run(q, qd, qdd, check_brake=True),
        "filter_step_no_brake_check": _filter_run(q, qd, qdd, check_brake=False),
        "ruckig_update": _ruckig_run(q, qd, qdd),
        "goal_p99_us": 60.0,
    }
