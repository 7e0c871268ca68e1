"""``birdie audit F.mcap``: an independent safety audit of a recorded driver stream.

Reads ``birdie/wam/sent``, ``birdie/wam/state``, ``birdie/wam/command`` and the driver's
recorded ``birdie/wam/limits`` (:mod:`birdie.drivers.wam.limits_message`), and checks every
sent setpoint against the joint position, velocity, acceleration and jerk limits
(:mod:`.checks`), the keep-out zones through the URDF's forward kinematics (:mod:`.zones`),
the watchdog's reaction to command gaps, and the sequence and pacing of the streams. It
imports nothing of the safety filter (``safety``, ``plan_guard``, ``command_check``,
``keepout``), so a fault there cannot hide itself here. Prints a table (or JSON with
``--json``) and exits 1 on any violation, 2 when the log cannot be audited.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from birdie.drivers.wam.audit.checks import (
    PACING_TOL,
    Check,
    joint_checks,
    segments,
    stream_checks,
    watchdog_check,
    zone_checks,
)
from birdie.drivers.wam.audit.fk import AuditError
from birdie.drivers.wam.audit.log import AuditLog, Limits, default_limits, read_log
from birdie.drivers.wam.audit.zones import Zones


@dataclass(frozen=True)
class AuditReport:
    """The audit of one log: its rows and what it was judged against."""

    log: str
    start_ns: int
    setpoints: int
    driver_runs: int
    truncated: bool
    limits_source: str
    checks: list[Check]

    @property
    def violations(self) -> int:
        """Rows that failed."""
        return sum(1 for c in self.checks if c.passed is False)

    @property
    def verdict(self) -> str:
        """``"pass"`` or ``"fail"``."""
        return "fail" if self.violations else "pass"

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON-ready values."""
        return {
            "verdict": self.verdict,
            "violations": self.violations,
            "log": self.log,
            "start_ns": self.start_ns,
            "setpoints": self.setpoints,
            "driver_runs": self.driver_runs,
            "truncated": self.truncated,
            "limits_source": self.limits_source,
            "checks": [asdict(c) for c in self.checks],
        }

    def table(self) -> str:
        """A fixed-width table, one row per check, and the verdict."""
        head = ("check", "result", "violations", "worst", "limit", "unit", "at [s]", "detail")
        # "at": seconds after the log's first setpoint (the JSON keeps the stamps [ns]).
        rows = [head]
        for c in self.checks:
            result = {True: "ok", False: "FAIL", None: "skipped"}[c.passed]
            at = "" if c.at_ns is None else f"{(c.at_ns - self.start_ns) / 1e9:.3f}"
            rows.append((c.name, result, str(c.violations), f"{c.worst:.6g}", f"{c.limit:.6g}",
                         c.unit, at, c.detail))  # fmt: skip
        widths = [max(len(r[i]) for r in rows) for i in range(len(head) - 1)]
        lines = ["  ".join(v.ljust(w) for v, w in zip(r, widths, strict=False)) + "  " + r[-1]
                 for r in rows]  # fmt: skip
        lines.append(
            f"audit {self.verdict}: {self.violations} failed checks, {self.setpoints} setpoints "
            f"in {self.driver_runs} driver run(s), limits from {self.limits_source}"
            + (" (file truncated)" if self.truncated else "")
        )
        return "\n".join(lines)


def _limits_of(log: AuditLog, use_defaults: bool) -> Limits:
    if len(log.limits) > 1:
        raise AuditError(
            f"{log.path}: the driver recorded {len(log.limits)} different limits; "
            "audit each run's part of the log on its own"
        )
    if log.limits:
        return log.limits[0]
    if use_defaults:
        return default_limits()
    raise AuditError(
        f"{log.path}: no birdie/wam/limits recorded (a driver that predates it, or a recording "
        "without that key); --default-limits audits against the WAM defaults without zones"
    )


def audit(
    path: str | Path, *, use_defaults: bool = False, pacing_tol: float = PACING_TOL
) -> AuditReport:
    """Audit one MCAP file; raises AuditError when it cannot be judged."""
    log = read_log(path)
    limits = _limits_of(log, use_defaults)
    zones = None if limits.keepout is None else Zones(limits.keepout)
    checks = [
        *joint_checks(log, limits),
        *zone_checks(log, limits, zones),
        watchdog_check(log, limits),
        *stream_checks(log, limits, pacing_tol),
    ]
    for topic, count in sorted(log.malformed.items()):
        checks.append(Check(f"decodable {topic}", False, count, float(count), 0.0,
                            "messages", None, "payloads that do not parse"))  # fmt: skip
    return AuditReport(
        log=str(path),
        start_ns=int(log.sent_stamp_ns[0]),
        setpoints=len(log.sent_seq),
        driver_runs=int((~segments(log)).sum()) + 1,
        truncated=log.truncated,
        limits_source=limits.source,
        checks=checks,
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``birdie audit``."""
    parser.add_argument("log", help="MCAP file with birdie/wam/sent and birdie/wam/limits")
    parser.add_argument(
        "--json", metavar="FILE", help="also write the report as JSON ('-': stdout)"
    )
    parser.add_argument(
        "--default-limits",
        action="store_true",
        help="audit a log without recorded limits against the WAM defaults (no zones)",
    )
    parser.add_argument(
        "--pacing-tolerance",
        type=float,
        default=PACING_TOL,
        metavar="PERIODS",
        help=f"longest setpoint interval [control periods] (default {PACING_TOL})",
    )


def run(args: argparse.Namespace) -> int:
    """Print the table (and the JSON); 0 when clean, 1 on a violation, 2 when not auditable."""
    try:
        report = audit(args.log, use_defaults=args.default_limits, pacing_tol=args.pacing_tolerance)
    except AuditError as exc:
        print(f"audit: {exc}", file=sys.stderr)
        return 2
    text = json.dumps(report.to_dict(), indent=2)
    if args.json == "-":
        print(text)
    else:
        print(report.table())
        if args.json:
            Path(args.json).write_text(text + "\n", encoding="utf-8")
    return 1 if report.violations else 0
