"""HIL against its log: the tracker's observations and the estimator's intercepts of the
real-time run compared with those the recorded (lockstep) run published.

The HIL tracker sees the recorded frames with every stamp moved by one offset
(:mod:`birdie.bus.restamp`), and the tracker and estimator work on stamp differences, so
each output must be the recorded one bit for bit once the offset is taken back out of its
stamps. Fields that are wall-clock arrival times (``source_stamp_ns``) are left out.

Matching: an observation by its stamp (and its rank among observations of that stamp);
an intercept by the observation that caused it (the same ``source_stamp_ns``, in order).
Intercepts the estimator's time rules publish (``source_stamp_ns`` 0: a track turning lost
or dropped, judged on the rig's ticks in lockstep and on the wall clock here) depend on
timing by design; they are counted, not compared.

Where timing changes an input, differences are expected, and each is put down to its
cause when one precedes it (at or before its stamp):

- ``dropped_frame``, anywhere earlier in the run: a frame the HIL tracker did not process
  (its queue full under load) changes its detector's background model and search window
  from there on, so the observations and, through the filter, the intercepts;
- ``late_frame``, earlier in the same serve: off lockstep the estimator's time rules run on
  the wall clock (the last observation's stamp plus the time since it arrived), so
  observations that reach it later than their stamps say, by more than :data:`LATE_NS`
  beyond their spacing, can let a candidate or a track expire that the lockstep run kept.

Every other difference is *unexplained*: a regression.
"""

from __future__ import annotations

import bisect
import itertools
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from google.protobuf.json_format import MessageToDict
from google.protobuf.message import Message

from birdie.bus.schemas.birdie_pb2 import BallObservation, Intercept

#: Arrival gap beyond the stamp gap that makes an observation late [ns]: the estimator's
#: candidate pairing window (``TrackConfig.pair_window_s``), its shortest time rule.
LATE_NS = 40_000_000


@dataclass
class Regression:
    """Counts and the list of differences (each a JSON-ready dict)."""

    observations_compared: int = 0
    intercepts_compared: int = 0
    time_rule_intercepts: dict[str, int] = field(default_factory=dict)
    differences: list[dict[str, Any]] = field(default_factory=list)

    def counts(self) -> dict[str, int]:
        """Differences per stream and whether a dropped frame explains them."""
        out = {
            "observations_compared": self.observations_compared,
            "intercepts_compared": self.intercepts_compared,
            "observation_differences": 0,
            "intercept_differences": 0,
            "explained_by_dropped_frames": 0,
            "explained_by_late_frames": 0,
            "unexplained": 0,
        }
        for difference in self.differences:
            out[f"{difference['stream']}_differences"] += 1
            cause = difference["explained_by"]
            out[f"explained_by_{cause}s" if cause else "unexplained"] += 1
        return out


def late_stamps(observations: Sequence[BallObservation], offset_ns: int) -> list[int]:
    """Stamps (recorded clock) of the observations that reached the tracker more than
    :data:`LATE_NS` later, after the previous one, than their stamps are apart."""
    late = []
    for previous, current in itertools.pairwise(observations):
        arrival = current.source_stamp_ns - previous.source_stamp_ns
        if arrival - (current.stamp_ns - previous.stamp_ns) > LATE_NS:
            late.append(current.stamp_ns - offset_ns)
    return late


def normalised(message: Message, offset_ns: int) -> bytes:
    """The message without ``source_stamp_ns`` and with ``offset_ns`` taken out of its
    stamps (``stamp_ns``; an Intercept's ``hit_stamp_ns`` where set), serialized
    deterministically: equal bytes mean equal to the bit."""
    copy = type(message)()
    copy.CopyFrom(message)
    copy.ClearField("source_stamp_ns")
    copy.stamp_ns -= offset_ns
    if isinstance(copy, Intercept) and copy.hit_stamp_ns:
        copy.hit_stamp_ns -= offset_ns
    return copy.SerializeToString(deterministic=True)


def _ranked(
    messages: Iterable[BallObservation], offset_ns: int
) -> dict[tuple[int, int], BallObservation]:
    """Observations keyed by (stamp − offset, rank among those of the stamp)."""
    rank: dict[int, int] = defaultdict(int)
    out = {}
    for message in messages:
        stamp = message.stamp_ns - offset_ns
        out[(stamp, rank[stamp])] = message
        rank[stamp] += 1
    return out


def _caused(
    observations: dict[tuple[int, int], BallObservation], intercepts: Sequence[Intercept]
) -> tuple[dict[tuple[int, int], Intercept], int]:
    """Each observation's intercept (by source stamp, in order), and the number of
    intercepts of the time rules (source stamp 0)."""
    by_source: dict[int, list[tuple[int, int]]] = defaultdict(list)
    for key in sorted(observations):
        by_source[observations[key].source_stamp_ns].append(key)
    taken: dict[int, int] = defaultdict(int)
    out, time_rules = {}, 0
    for intercept in intercepts:
        source = intercept.source_stamp_ns
        if source <= 0:
            time_rules += 1
            continue
        keys = by_source.get(source, [])
        if taken[source] < len(keys):
            out[keys[taken[source]]] = intercept
            taken[source] += 1
    return out, time_rules


class _Explainer:
    """The cause that precedes a stamp: of ``causes`` (name → (stamps, within the serve
    only)), the first whose stamps hold one at or before it."""

    def __init__(
        self, causes: dict[str, tuple[Iterable[int], bool]], serve_stamps: Sequence[int]
    ) -> None:
        self.causes = {name: (sorted(s), serve) for name, (s, serve) in causes.items()}
        self.serves = sorted(serve_stamps)

    def __call__(self, stamp_ns: int) -> str | None:
        i = bisect.bisect_right(self.serves, stamp_ns)
        serve_start = self.serves[i - 1] if i else -(2**62)
        for name, (stamps, within_serve) in self.causes.items():
            j = bisect.bisect_right(stamps, stamp_ns)
            if j > 0 and (not within_serve or stamps[j - 1] >= serve_start):
                return name
        return None


def compare(
    recorded: tuple[Sequence[BallObservation], Sequence[Intercept]],
    hil: tuple[Sequence[BallObservation], Sequence[Intercept]],
    *,
    offset_ns: int,
    dropped_stamps_ns: Iterable[int] = (),
    serve_stamps_ns: Sequence[int] = (),
) -> Regression:
    """Compare the recorded run's (observations, intercepts) with the HIL run's, whose
    stamps are the recorded ones plus ``offset_ns``. dropped_stamps_ns: stamps (recorded
    clock) of frames the HIL tracker did not process; serve_stamps_ns: serve starts."""
    explained = _Explainer(
        {
            "dropped_frame": (dropped_stamps_ns, False),
            "late_frame": (late_stamps(hil[0], offset_ns), True),
        },
        serve_stamps_ns,
    )
    result = Regression()
    rec_obs, hil_obs = _ranked(recorded[0], 0), _ranked(hil[0], offset_ns)
    rec_int, rec_rules = _caused(rec_obs, recorded[1])
    hil_int, hil_rules = _caused(hil_obs, hil[1])
    result.time_rule_intercepts = {"recorded": rec_rules, "hil": hil_rules}
    for stream, rec, new in (
        ("observation", rec_obs, hil_obs),
        ("intercept", rec_int, hil_int),
    ):
        for key in sorted(rec.keys() | new.keys()):
            a, b = rec.get(key), new.get(key)
            if a is not None and b is not None:
                if stream == "observation":
                    result.observations_compared += 1
                else:
                    result.intercepts_compared += 1
                if normalised(a, 0) == normalised(b, offset_ns):
                    continue
            result.differences.append(
                {
                    "stream": stream,
                    "stamp_ns": key[0],
                    "rank": key[1],
                    "kind": "changed"
                    if a is not None and b is not None
                    else ("missing" if b is None else "extra"),
                    "explained_by": explained(key[0]),
                    "recorded": MessageToDict(a) if a is not None else None,
                    "hil": MessageToDict(b) if b is not None else None,
                }
            )
    return result
