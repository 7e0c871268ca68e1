"""What the audit reads from a log: the sent setpoints, the joint states, the commands and
the driver's recorded limits (``birdie/wam/limits``), as arrays.

A recording without ``birdie/wam/sent`` or without a limits record cannot be audited
(:class:`~birdie.drivers.wam.audit.fk.AuditError`, one line); ``default_limits`` audits it
against :func:`default_limits` instead, and the report says so.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from google.protobuf.message import DecodeError

from birdie.bus import keys
from birdie.bus.errors import ReplayError
from birdie.bus.mcap_read import McapContents, iter_messages
from birdie.bus.schemas.birdie_pb2 import JointCommand, WamLimits
from birdie.drivers.wam.audit.fk import AuditError
from birdie.drivers.wam.limits import JointLimits

KEYS = (keys.WAM_SENT, keys.WAM_STATE, keys.WAM_COMMAND, keys.WAM_LIMITS)


@dataclass(frozen=True)
class Limits:
    """The limits a sent stream must obey; joint arrays (7,) in rad, rad/s, rad/s², rad/s³.

    keepout: the recorded zone geometry (None: the driver did not check zones).
    source: where they came from (``"log"`` or ``"defaults"``).
    """

    rate_hz: float
    position_min: np.ndarray
    position_max: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    watchdog_timeout_s: float
    max_command_age_s: float
    keepout: dict[str, Any] | None
    source: str

    @property
    def period_s(self) -> float:
        """The control period [s]."""
        return 1.0 / self.rate_hz

    @classmethod
    def from_message(cls, m: WamLimits) -> Limits:
        """From a recorded ``birdie.WamLimits``."""
        keepout = json.loads(m.keepout_json) if m.keepout_json else None
        arrays = {f: np.array(getattr(m, f), dtype=float) for f in
                  ("position_min", "position_max", "velocity", "acceleration", "jerk")}  # fmt: skip
        return cls(rate_hz=m.rate_hz, watchdog_timeout_s=m.watchdog_timeout_s,
                   max_command_age_s=m.max_command_age_s, keepout=keepout, source="log",
                   **arrays)  # fmt: skip


def default_limits() -> Limits:
    """The WAM's default joint limits (:class:`~birdie.drivers.wam.limits.JointLimits`) at
    500 Hz, a 50 ms watchdog and command age, and no keep-out zones (their geometry is
    known only from a log)."""
    lim = JointLimits().arrays()
    return Limits(rate_hz=500.0, position_min=lim.position_min, position_max=lim.position_max,
                  velocity=lim.velocity, acceleration=lim.acceleration, jerk=lim.jerk,
                  watchdog_timeout_s=0.05, max_command_age_s=0.05, keepout=None,
                  source="defaults")  # fmt: skip


@dataclass
class AuditLog:
    """The streams of one log, in file order.

    sent_stamp_ns, sent_seq (the message's cycle number), sent_sequence (the publisher's
    sequence from the MCAP record), each (n,); sent_q, sent_qd (n, 7); sent_qdd (n, 7),
    NaN rows where a message carries no acceleration.
    state_stamp_ns, state_sequence (m,); command_stamp_ns (k,) of ``birdie/wam/command``.
    limits: every distinct limits record, in order.
    """

    path: Path
    sent_stamp_ns: np.ndarray
    sent_seq: np.ndarray
    sent_sequence: np.ndarray
    sent_q: np.ndarray
    sent_qd: np.ndarray
    sent_qdd: np.ndarray
    state_stamp_ns: np.ndarray
    state_sequence: np.ndarray
    command_stamp_ns: np.ndarray
    limits: list[Limits] = field(default_factory=list)
    truncated: bool = False
    malformed: dict[str, int] = field(default_factory=dict)


def _row(values: Any) -> list[float]:
    row = list(values)
    return row if len(row) == 7 else [np.nan] * 7


def read_log(path: str | Path) -> AuditLog:
    """Read the audited keys of an MCAP file (a truncated file up to its last record)."""
    contents = McapContents()
    sent: list[JointCommand] = []
    sent_sequence: list[int] = []
    states: list[tuple[int, int]] = []
    commands: list[int] = []
    limits: list[bytes] = []
    malformed: dict[str, int] = {}
    try:
        for _, channel, record in iter_messages(path, contents, select=KEYS.__contains__):
            topic = channel.topic
            try:
                if topic == keys.WAM_SENT:
                    sent.append(JointCommand.FromString(record.data))
                    sent_sequence.append(record.sequence)
                elif topic == keys.WAM_STATE:
                    m = JointStates.FromString(record.data)
                    stamp = m.timestamp.seconds * 1_000_000_000 + m.timestamp.nanos
                    states.append((stamp, record.sequence))
                elif topic == keys.WAM_COMMAND:
                    commands.append(JointCommand.FromString(record.data).stamp_ns)
                else:
                    m = WamLimits.FromString(record.data)
                    m.stamp_ns = 0  # republished once a second: only the content matters
                    if (data := m.SerializeToString(deterministic=True)) not in limits:
                        limits.append(data)
            except DecodeError:
                malformed[topic] = malformed.get(topic, 0) + 1
    except ReplayError as exc:
        raise AuditError(str(exc)) from exc
    if not sent:
        raise AuditError(f"{path}: no {keys.WAM_SENT} messages, nothing to audit")
    state = np.array(states, dtype=np.int64).reshape(-1, 2)
    return AuditLog(
        path=Path(path),
        sent_stamp_ns=np.array([m.stamp_ns for m in sent], dtype=np.int64),
        sent_seq=np.array([m.seq for m in sent], dtype=np.int64),
        sent_sequence=np.array(sent_sequence, dtype=np.int64),
        sent_q=np.array([_row(m.position) for m in sent], dtype=float),
        sent_qd=np.array([_row(m.velocity) for m in sent], dtype=float),
        sent_qdd=np.array([_row(m.acceleration) for m in sent], dtype=float),
        state_stamp_ns=state[:, 0],
        state_sequence=state[:, 1],
        command_stamp_ns=np.array(commands, dtype=np.int64),
        limits=[Limits.from_message(WamLimits.FromString(b)) for b in limits],
        truncated=contents.truncated,
        malformed=malformed,
    )
