"""Replay the WAM safety filter offline on a recorded command stream.

``python -m birdie.drivers.wam.filter_replay RUN.mcap [--from NS] [--to NS] [--json]``

Reads ``birdie/wam/command`` (what the controller asked) and ``birdie/wam/sent`` (what the
driver sent) from an MCAP — ``birdie rally`` records both — and runs a
:class:`~birdie.drivers.wam.safety.SafetyFilter` over the window: it starts from the sent
state of the window's first cycle (position, velocity and acceleration, exactly) and
steps once per later recorded cycle with the newest command stamped at or before that
cycle that it has not used yet. In lockstep that is what the driver did, so the replay
reproduces the recorded setpoints exactly (``max_error_rad`` 0) when the filter here is
the one that ran with the driver's default configuration; a change to the filter can
then be tried on the recorded stream. In real time the pairing is by stamp, not arrival,
so small differences remain.

Reported: the cycles replayed, the largest difference from the recorded setpoints, the
largest lag of the setpoint behind the command (joint and stamp) for the replay and the
recording, and the filter's counters.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass

import numpy as np

from birdie.bus import keys
from birdie.bus.errors import ReplayError
from birdie.bus.mcap_read import iter_messages
from birdie.bus.schemas.birdie_pb2 import JointCommand
from birdie.drivers.wam.errors import WamError
from birdie.drivers.wam.safety import JointTarget, SafetyConfig, SafetyFilter


class FilterReplayError(WamError):
    """The recording holds nothing to replay in the window asked for."""


@dataclass(frozen=True)
class Recorded:
    """The window's commands and sent setpoints, each in stamp order."""

    commands: list[JointCommand]
    sent: list[JointCommand]


def load(path: str, start_ns: int | None = None, stop_ns: int | None = None) -> Recorded:
    """Commands and sent setpoints stamped within [start_ns, stop_ns] (None: no bound)."""
    commands: list[JointCommand] = []
    sent: list[JointCommand] = []
    lists = {keys.WAM_COMMAND: commands, keys.WAM_SENT: sent}
    for _schema, channel, message in iter_messages(path):
        out = lists.get(channel.topic)
        if out is None:
            continue
        decoded = JointCommand()
        decoded.ParseFromString(message.data)
        if start_ns is not None and decoded.stamp_ns < start_ns:
            continue
        if stop_ns is not None and decoded.stamp_ns > stop_ns:
            continue
        out.append(decoded)
    commands.sort(key=lambda c: (c.stamp_ns, c.seq))
    sent.sort(key=lambda c: (c.stamp_ns, c.seq))
    if len(sent) < 2:
        raise FilterReplayError(
            f"{path}: {len(sent)} messages on {keys.WAM_SENT} in the window; at least 2 are "
            "needed (record the driver's keys, e.g. with `birdie rally`)"
        )
    return Recorded(commands, sent)


def _target(command: JointCommand) -> JointTarget:
    acceleration = np.array(command.acceleration) if len(command.acceleration) else None
    return JointTarget(
        np.array(command.position),
        np.array(command.velocity),
        command.stamp_ns,
        command.seq,
        acceleration,
    )


def replay(recorded: Recorded, config: SafetyConfig | None = None) -> dict:
    """Run the filter over the recorded window; return the figures described above."""
    sent = recorded.sent
    first = sent[0]
    filt = SafetyFilter(np.array(first.position), config or SafetyConfig())
    # The driver plans each cycle from the state it last sent: start from that one exactly.
    filt.reset(
        np.array(first.position),
        now_ns=first.stamp_ns,
        velocity=np.array(first.velocity),
        acceleration=np.array(first.acceleration) if len(first.acceleration) else None,
    )
    commands = recorded.commands
    next_command = 0
    while next_command < len(commands) and commands[next_command].stamp_ns <= first.stamp_ns:
        next_command += 1
    replayed, recorded_q, commanded = [], [], []
    for cycle in sent[1:]:
        newest = None
        while next_command < len(commands) and commands[next_command].stamp_ns <= cycle.stamp_ns:
            newest = commands[next_command]
            next_command += 1
        step = filt.step(cycle.stamp_ns, None if newest is None else _target(newest))
        replayed.append(step.setpoint.position)
        recorded_q.append(np.array(cycle.position))
        commanded.append(np.array(newest.position) if newest is not None else None)
    replayed_a, recorded_a = np.array(replayed), np.array(recorded_q)
    stamps = [c.stamp_ns for c in sent[1:]]
    result: dict = {
        "cycles": len(replayed),
        "commands": sum(c is not None for c in commanded),
        "max_error_rad": float(np.max(np.abs(replayed_a - recorded_a))),
        "counters": {k: v for k, v in filt.counters.items() if v},
    }
    with_command = [i for i, c in enumerate(commanded) if c is not None]
    for name, setpoints in (("replay", replayed_a), ("recorded", recorded_a)):
        if not with_command:
            break
        lag = np.array([np.abs(commanded[i] - setpoints[i]) for i in with_command])
        worst = int(np.argmax(lag.max(axis=1)))
        result[f"{name}_max_lag"] = {
            "rad": float(lag[worst].max()),
            "joint": int(np.argmax(lag[worst])),
            "stamp_ns": int(stamps[with_command[worst]]),
        }
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("mcap", help="a recording with birdie/wam/command and birdie/wam/sent")
    parser.add_argument("--from", dest="start_ns", type=int, help="first stamp [ns]")
    parser.add_argument("--to", dest="stop_ns", type=int, help="last stamp [ns]")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m birdie.drivers.wam.filter_replay")
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        result = replay(load(args.mcap, args.start_ns, args.stop_ns))
    except (FilterReplayError, ReplayError, OSError) as exc:
        print(f"filter_replay: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
