"""The audit's checks of a sent stream, each giving one :class:`Check` row.

Tolerances (``docs/decisions/safety-audit.md``): a joint bound is broken when a value
exceeds it by more than :data:`REL_TOL` of the bound (Ruckig's trajectories meet their
limits to ≈ 3e-6 relative in recorded rallies; floating point, not motion) or a position
by more than :data:`POSITION_TOL`. Finite differences are taken over the cycles between
two setpoints at the nominal period (the filter advances its plan one period a cycle, on
whatever clock the cycle ran): the mean velocity, acceleration or jerk over an interval of
a trajectory inside its bounds is inside them too, so a difference above a bound is a
breach, never an artefact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from birdie.drivers.wam.audit.log import AuditLog, Limits
from birdie.drivers.wam.audit.zones import ZONES, Zones

REL_TOL = 1e-5
POSITION_TOL = 1e-9  # [rad]
#: A joint slower than this [rad/s] is at a standstill (the watchdog check).
STILL_SPEED = 1e-3
#: Setpoint intervals longer than this many periods are pacing gaps (default).
PACING_TOL = 2.5
#: Slack on the watchdog's reaction bound, in periods (the cycle that reads the command
#: and the cycle that sends the first braking setpoint).
WATCHDOG_SLACK_PERIODS = 2


@dataclass(frozen=True)
class Check:
    """One row of the audit.

    name: what is checked. passed: True, False, or None when it could not be checked.
    violations: samples (or gaps, or stops) that broke it. worst: the worst value seen
    and limit the bound it is held to, both in ``unit``; at_ns: the sent stamp of the
    worst sample (None when none). detail: the joint, zone or part, or why skipped.
    """

    name: str
    passed: bool | None
    violations: int
    worst: float
    limit: float
    unit: str
    at_ns: int | None
    detail: str


def segments(log: AuditLog) -> np.ndarray:
    """Step k → k+1 lies within one driver run: (n − 1,) bool (a cycle number that does
    not increase is a restarted driver)."""
    return np.diff(log.sent_seq) > 0


def _bound_row(name: str, ratio: np.ndarray, stamps: np.ndarray, unit: str = "× limit") -> Check:
    """A row from per-sample ratios value/limit (n, 7)."""
    if ratio.size == 0:
        return Check(name, True, 0, 0.0, 1.0, unit, None, "")
    bad = (ratio > 1.0 + REL_TOL).any(axis=1)
    k, j = np.unravel_index(np.argmax(ratio), ratio.shape)
    return Check(name, not bad.any(), int(bad.sum()), float(ratio[k, j]), 1.0, unit,
                 int(stamps[k]), f"joint {j + 1}")  # fmt: skip


def joint_checks(log: AuditLog, limits: Limits) -> list[Check]:
    """Finite values, then position, velocity, acceleration and jerk against the limits."""
    q, qd, qdd = log.sent_q, log.sent_qd, log.sent_qdd
    stamps = log.sent_stamp_ns
    has_acc = ~np.isnan(qdd).all(axis=1)
    finite = np.isfinite(q).all(1) & np.isfinite(qd).all(1) & (np.isfinite(qdd).all(1) | ~has_acc)
    rows = [Check("finite setpoints", bool(finite.all()), int((~finite).sum()), 0.0, 0.0, "",
                  int(stamps[np.argmin(finite)]) if not finite.all() else None,
                  "NaN or inf in position, velocity or acceleration")]  # fmt: skip
    q, qd = np.where(np.isfinite(q), q, 0.0), np.where(np.isfinite(qd), qd, 0.0)
    qdd = np.where(np.isfinite(qdd), qdd, 0.0)
    below = limits.position_min - q
    above = q - limits.position_max
    excess = np.maximum(below, above)
    k, j = np.unravel_index(np.argmax(excess), excess.shape)
    bad = (excess > POSITION_TOL).any(axis=1)
    rows.append(Check("position", not bad.any(), int(bad.sum()), float(excess[k, j]),
                      POSITION_TOL, "rad past range", int(stamps[k]), f"joint {j + 1}"))  # fmt: skip

    within = segments(log)
    steps = np.diff(log.sent_seq)[within].astype(float)[:, None] * limits.period_s
    at = stamps[1:][within]

    def diff(x: np.ndarray) -> np.ndarray:
        return np.diff(x, axis=0)[within] / steps

    fd_v = diff(q)
    fd_a = diff(qd)
    # Where a message carries no acceleration, the forward difference of its velocity.
    step_all = np.maximum(np.diff(log.sent_seq), 1).astype(float)[:, None] * limits.period_s
    fd_all = np.vstack([np.diff(qd, axis=0) / step_all, np.zeros((1, 7))])
    acc = np.where(has_acc[:, None], qdd, fd_all)
    vel_ratio = np.vstack([np.abs(qd) / limits.velocity, np.abs(fd_v) / limits.velocity])
    rows.append(_bound_row("velocity (sent and Δq/Δt)", vel_ratio, np.concatenate([stamps, at])))
    acc_ratio = np.vstack([np.abs(acc) / limits.acceleration, np.abs(fd_a) / limits.acceleration])
    rows.append(
        _bound_row("acceleration (sent and Δv/Δt)", acc_ratio, np.concatenate([stamps, at]))
    )
    rows.append(_bound_row("jerk (Δa/Δt)", np.abs(diff(acc)) / limits.jerk, at))
    return rows


def zone_checks(log: AuditLog, limits: Limits, zones: Zones | None) -> list[Check]:
    """Clearance of every sent configuration to each keep-out zone [m]."""
    if zones is None:
        return [Check(f"keep-out {z}", None, 0, 0.0, 0.0, "m", None,
                      "no keep-out geometry recorded") for z in ZONES]  # fmt: skip
    q = np.where(np.isfinite(log.sent_q), log.sent_q, 0.0)
    result = zones.clearances(q)
    rows = []
    for zone in ZONES:
        c = result.clearance[zone]
        k = int(np.argmin(c))
        bad = c < 0.0
        rows.append(Check(f"keep-out {zone}", not bad.any(), int(bad.sum()), float(c[k]), 0.0,
                          "m clearance", int(log.sent_stamp_ns[k]),
                          str(result.part[zone][k])))  # fmt: skip
    return rows


def _sequence_gaps(sequence: np.ndarray) -> tuple[int, int | None]:
    """Messages missing between consecutive publisher sequence numbers (a restart, where the
    sequence starts again, is no gap); and the index after the first gap."""
    step = np.diff(sequence)
    lost = np.where(step > 1, step - 1, 0)
    first = np.argmax(lost > 0) + 1 if lost.any() else None
    return int(lost.sum()), None if first is None else int(first)


def stream_checks(log: AuditLog, limits: Limits, pacing_tol: float = PACING_TOL) -> list[Check]:
    """Sequence gaps of the sent and state streams, and the 500 Hz pacing of the sent one."""
    rows = []
    for name, sequence, stamps in (
        ("sequence birdie/wam/sent", log.sent_sequence, log.sent_stamp_ns),
        ("sequence birdie/wam/state", log.state_sequence, log.state_stamp_ns),
    ):
        if len(sequence) == 0:
            rows.append(Check(name, None, 0, 0.0, 0.0, "", None, "no messages"))
            continue
        lost, first = _sequence_gaps(sequence)
        rows.append(Check(name, lost == 0, lost, float(lost), 0.0, "messages lost",
                          None if first is None else int(stamps[first]), ""))  # fmt: skip
    # Where the recorder lost messages (a sequence gap) the driver's pacing is unknown.
    within = segments(log) & (np.diff(log.sent_sequence) == 1)
    period_ns = limits.period_s * 1e9
    intervals = np.diff(log.sent_stamp_ns)[within] / period_ns
    missed = (np.diff(log.sent_seq)[within] - 1).astype(float)
    at = log.sent_stamp_ns[1:][within]
    bad = (intervals > pacing_tol) | (intervals <= 0.0) | (missed > 0)
    worst = np.maximum(intervals, missed + 1.0)
    k = int(np.argmax(worst)) if len(worst) else 0
    rows.append(Check(
        f"pacing at {limits.rate_hz:g} Hz", not bad.any(), int(bad.sum()),
        float(worst[k]) if len(worst) else 0.0, pacing_tol, "periods between setpoints",
        int(at[k]) if len(at) else None,
        f"{int(missed.sum())} cycles without a setpoint; {int((intervals <= 0).sum())} "
        "stamps not increasing",
    ))  # fmt: skip
    return rows


def brake_time_s(qd: np.ndarray, qdd: np.ndarray, limits: Limits) -> float:
    """An upper bound on the time to a standstill from (qd, qdd) (7,) within the limits [s]:
    per joint, bring the acceleration to 0 (|a|/J, the speed growing by at most a²/2J),
    then stop from that speed with a trapezoidal or triangular acceleration profile (at
    most 2A/J + |v|/A); the slowest joint."""
    a_max, j_max = limits.acceleration, limits.jerk
    speed = np.abs(qd) + qdd**2 / (2.0 * j_max)
    return float(np.max(np.abs(qdd) / j_max + 2.0 * a_max / j_max + speed / a_max))


def watchdog_check(log: AuditLog, limits: Limits) -> Check:
    """After a command gap longer than the watchdog timeout and the command age (then the
    driver must have tripped whenever it accepted the last command), the sent stream must
    reach a standstill within the timeout, the age, :func:`brake_time_s` from the state
    when it tripped, and :data:`WATCHDOG_SLACK_PERIODS`. Judged only where the commands
    stay away past that bound; what follows a standstill (homing after a reset) is not
    the watchdog's."""
    name = "watchdog reaction"
    commands = np.sort(log.command_stamp_ns)
    if len(commands) == 0:
        return Check(name, None, 0, 0.0, 0.0, "s", None, "no birdie/wam/command in the log")
    stamps = log.sent_stamp_ns
    timeout_ns = round(limits.watchdog_timeout_s * 1e9)
    age_ns = round(limits.max_command_age_s * 1e9)
    slack_ns = WATCHDOG_SLACK_PERIODS * limits.period_s * 1e9
    still = (np.abs(np.nan_to_num(log.sent_qd, nan=np.inf)) < STILL_SPEED).all(axis=1)
    ends = np.append(commands[1:], np.iinfo(np.int64).max)
    gaps = np.nonzero(ends - commands > timeout_ns + age_ns)[0]
    judged, late, worst, worst_at, worst_limit = 0, 0, 0.0, None, 0.0
    for g in gaps:
        start, end = commands[g], ends[g]
        window = (stamps >= start + timeout_ns) & (stamps <= start + timeout_ns + age_ns)
        if not window.any():
            continue
        qdd = np.nan_to_num(log.sent_qdd, nan=0.0)
        bound = max(stamps[k] + brake_time_s(log.sent_qd[k], qdd[k], limits) * 1e9
                    for k in np.nonzero(window)[0]) + slack_ns  # fmt: skip
        after = np.nonzero((stamps >= start) & (stamps < end))[0]
        if bound >= end or stamps[-1] < bound:
            continue  # commands came back (or the log ended) before the bound
        judged += 1
        stopped = after[still[after]]
        reaction = (stamps[stopped[0]] if len(stopped) else stamps[after[-1]]) - start
        if reaction > bound - start:
            late += 1
        ratio = reaction / (bound - start)
        if ratio > worst:
            worst, worst_at, worst_limit = ratio, int(start), (bound - start) / 1e9
    return Check(name, late == 0, late, worst, 1.0, "× bound", worst_at,
                 f"{judged} command gaps judged" + (
                     f"; worst bound {worst_limit:.3f} s" if judged else ""))  # fmt: skip
