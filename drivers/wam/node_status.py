"""What the WAM driver node reports about itself: counters, timing, summary, DriverStatus.

:class:`StatusReport` holds the node's own counters (cycles, commands received, superseded
and late, backend errors, e-stop and reset requests, resets done and refused, GC passes)
and the per-cycle timing windows (filter calculation time, time from the cycle's start to
the send done). From them, the state machine's and filter's counters, the backend's
``counts`` and the loop's :class:`~birdie.bus.rate.Rate` lateness it makes the merged
counters (timing in µs), the one-line summary and the ``birdie.DriverStatus`` message that
:mod:`birdie.drivers.wam.node` publishes on ``birdie/wam/status``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from birdie.bus.rate import Rate
from birdie.bus.schemas.birdie_pb2 import Counter, DriverState, DriverStatus
from birdie.bus.stats import percentile_summary
from birdie.drivers.wam.backend import ArmBackend
from birdie.drivers.wam.safety import REJECTION_REASONS
from birdie.drivers.wam.states import REFUSALS, DriverStateMachine
from birdie.drivers.wam.states import DriverState as State

_PROTO_STATE = {s: getattr(DriverState, f"DRIVER_{s.name}") for s in State}
#: Longest age of the timing percentiles in the status [s].
_TIMING_REFRESH_S = 0.5


class StatusReport:
    """The driver node's counters and timing windows, and the reports made of them.

    machine: the node's state machine (its counters, faults, state and filter).
    stats_window: cycles the timing percentiles cover, >= 1.
    The node sets :attr:`backend` once open, :attr:`rate` in real time (lockstep has no
    lateness), :attr:`granted` / :attr:`denied` from the real-time hygiene, and writes
    :attr:`counts` directly.
    """

    def __init__(self, machine: DriverStateMachine, stats_window: int) -> None:
        self.machine = machine
        self.backend: ArmBackend | None = None
        self.rate: Rate | None = None
        self.granted: list[str] = []
        self.denied: list[str] = []
        self.counts = dict.fromkeys(
            ("cycles", "commands_received", "commands_superseded", "commands_late",
             "backend_errors", "estop_requests", "reset_requests", "resets", "resets_refused",
             "gc_collections", "gc_collected", "gc_collect_max_us"), 0,
        )  # fmt: skip
        self._calc_ns = np.zeros(stats_window)
        self._send_ns = np.zeros(stats_window)
        self._timing_cache: dict[str, int] = {}
        self._timing_at = -math.inf

    def record_cycle(self, calc_ns: int, to_send_ns: int) -> None:
        """Count a cycle done: its filter calculation time and start-to-send time [ns]."""
        counts = self.counts
        seq = counts["cycles"]
        self._calc_ns[seq % len(self._calc_ns)] = calc_ns
        self._send_ns[seq % len(self._send_ns)] = to_send_ns
        counts["cycles"] = seq + 1

    def counters(self) -> dict[str, int]:
        """Node, state-machine, filter and backend counters, timing in µs."""
        machine = self.machine
        values = dict(self.counts)
        values.update(machine.counters)
        values.update(machine.filter.counters)
        values.update(getattr(self.backend, "counts", {}))
        values.update(self.timing())
        return values

    def timing(self, refresh: bool = False) -> dict[str, int]:
        """Filter calculation time and loop lateness over the stats window [µs]; recomputed
        at most every :data:`_TIMING_REFRESH_S` (percentiles of 5000 samples cost a few
        hundred µs of the loop's thread) unless ``refresh``."""
        now = time.monotonic()
        if not refresh and now - self._timing_at < _TIMING_REFRESH_S:
            return self._timing_cache
        timing: dict[str, int] = {}
        n = min(self.counts["cycles"], len(self._calc_ns))
        if n:
            calc = percentile_summary(self._calc_ns[:n] / 1e3, maximum=True, count=False)
            timing.update(calc_p50_us=round(calc["p50"]), calc_p99_us=round(calc["p99"]))
            timing["calc_max_us"] = round(calc["max"])
            send = percentile_summary(self._send_ns[:n] / 1e3, count=False)
            timing.update(
                read_to_send_p50_us=round(send["p50"]), read_to_send_p99_us=round(send["p99"])
            )
        if self.rate is not None:
            stats = self.rate.stats()
            timing.update(
                lateness_p50_us=round(stats.p50_us),
                lateness_p99_us=round(stats.p99_us),
                lateness_max_us=round(stats.max_us),
                missed_deadlines=stats.missed,
            )
        self._timing_cache, self._timing_at = timing, now
        return timing

    def summary(self) -> str:
        """One line: state, cycles, filter time, loop lateness, rejections, real-time hygiene."""
        values = self.counters()
        rejected = sum(values[reason] for reason in (*REJECTION_REASONS, *REFUSALS))
        text = (
            f"{self.machine.state.value} after {values['cycles']} cycles, filter "
            f"p50 {values.get('calc_p50_us', 0)} us p99 {values.get('calc_p99_us', 0)} us"
        )
        if self.rate is not None:
            text += (
                f", lateness p50 {values['lateness_p50_us']} us p99 {values['lateness_p99_us']}"
                f" us max {values['lateness_max_us']} us, {values['missed_deadlines']} missed"
            )
        return (
            f"{text}, {values['accepted']} commands accepted, {rejected} rejected, "
            f"granted {self.granted}, denied {self.denied}"
        )

    def status_message(self, node: str) -> DriverStatus:
        """The driver's current DriverStatus, as published by the node named ``node``."""
        machine = self.machine
        faults = [f"{kind}: {text}" for kind, text in machine.faults.items()]
        last = machine.last_rejection or ""
        summary = f"{machine.state.value}"
        if last:
            summary += f"; last rejection {machine.last_rejection_message}"
        if faults:
            summary += f"; faults: {'; '.join(faults)}"
        return DriverStatus(
            stamp_ns=time.time_ns(),
            node=node,
            state=_PROTO_STATE[machine.state],
            faults=faults,
            counters=[
                Counter(name=k, value=max(0, int(v))) for k, v in sorted(self.counters().items())
            ],
            last_rejection_reason=last,
            message=summary,
            realtime_granted=self.granted,
            realtime_denied=self.denied,
        )
