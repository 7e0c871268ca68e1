"""Scoring the estimator against ground truth: the figures of ``birdie eval tracking``.

Pure functions over recorded message streams (no bus, no rig imports), so the evaluation
command, tests and offline analysis of an MCAP file score a run the same way:

- intercept errors at fixed lead times before the true plane crossing (the prediction used
  is the latest valid one made from an estimate stamped at least that long before it);
- observation errors against the truth interpolated to each observation's stamp, and the
  fraction of in-flight truth samples that were observed (detection rate);
- false tracks: tracks confirmed outside every serve's flight.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from birdie.bus.schemas import birdie_pb2
from birdie.bus.stats import percentile_summary

#: Lead times before the true crossing at which intercepts are scored [ms].
LEAD_TIMES_MS = (400, 300, 200, 100)


@dataclass(frozen=True, kw_only=True)
class TrueCrossing:
    """Where and when a served shuttle truly crossed the hitting plane.

    stamp_ns: crossing time [ns]; position: (3,) [m].
    """

    stamp_ns: int
    position: np.ndarray


@dataclass(frozen=True, kw_only=True)
class InterceptAccuracy:
    """Error of the prediction used at one lead time: position [mm] and time [ms]."""

    position_mm: float
    time_ms: float


def intercept_errors(
    intercepts: Iterable[birdie_pb2.Intercept],
    crossing: TrueCrossing,
    lead_times_ms: Sequence[int] = LEAD_TIMES_MS,
) -> dict[int, InterceptAccuracy | None]:
    """Per lead time [ms], the error of the latest valid intercept predicted from an
    estimate stamped at or before crossing − lead (None when there was none).

    intercepts: this serve's Intercept messages (any order).
    """
    valid = sorted((m for m in intercepts if m.valid), key=lambda m: m.stamp_ns)
    stamps = np.array([m.stamp_ns for m in valid], dtype=np.int64)
    out: dict[int, InterceptAccuracy | None] = {}
    for lead in lead_times_ms:
        cutoff = crossing.stamp_ns - lead * 1_000_000
        index = int(np.searchsorted(stamps, cutoff, side="right")) - 1
        if index < 0:
            out[lead] = None
            continue
        msg = valid[index]
        predicted = np.array((msg.position.x, msg.position.y, msg.position.z))
        out[lead] = InterceptAccuracy(
            position_mm=1e3 * float(np.linalg.norm(predicted - crossing.position)),
            time_ms=1e-6 * abs(msg.hit_stamp_ns - crossing.stamp_ns),
        )
    return out


def observation_errors_mm(
    observations: Iterable[birdie_pb2.BallObservation],
    truth: Sequence[birdie_pb2.ShuttleTruth],
    *,
    max_gap_ns: int = 10_000_000,
) -> np.ndarray:
    """Distances [mm] of observations from the in-flight truth linearly interpolated to their
    stamps; observations farther than max_gap_ns [ns] from a truth sample on either side,
    or outside the truth's span, are not scored."""
    flying = sorted((t for t in truth if t.in_flight), key=lambda t: t.stamp_ns)
    if not flying:
        return np.empty(0)
    stamps = np.array([t.stamp_ns for t in flying], dtype=np.int64)
    positions = np.array([(t.position.x, t.position.y, t.position.z) for t in flying])
    errors = []
    for obs in observations:
        left = int(np.searchsorted(stamps, obs.stamp_ns, side="right")) - 1
        if left < 0:
            continue
        if stamps[left] == obs.stamp_ns:
            errors.append(_distance_mm(obs, positions[left]))
            continue
        right = left + 1
        if right == len(stamps):
            continue
        if obs.stamp_ns - stamps[left] > max_gap_ns or stamps[right] - obs.stamp_ns > max_gap_ns:
            continue
        f = (obs.stamp_ns - stamps[left]) / (stamps[right] - stamps[left])
        errors.append(_distance_mm(obs, positions[left] + f * (positions[right] - positions[left])))
    return np.array(errors)


def detection_rate(
    observations: Iterable[birdie_pb2.BallObservation],
    truth: Sequence[birdie_pb2.ShuttleTruth],
    *,
    tolerance_ns: int,
    radius_m: float = 0.05,
) -> float:
    """Fraction of in-flight truth samples with an observation within tolerance_ns [ns] of
    their stamp and radius_m [m] of their position (nan without in-flight truth)."""
    flying = [t for t in truth if t.in_flight]
    if not flying:
        return math.nan
    by_stamp = sorted(observations, key=lambda o: o.stamp_ns)
    stamps = np.array([o.stamp_ns for o in by_stamp], dtype=np.int64)
    found = 0
    for sample in flying:
        lo = int(np.searchsorted(stamps, sample.stamp_ns - tolerance_ns, side="left"))
        hi = int(np.searchsorted(stamps, sample.stamp_ns + tolerance_ns, side="right"))
        position = np.array((sample.position.x, sample.position.y, sample.position.z))
        if any(_distance_mm(o, position) <= radius_m * 1e3 for o in by_stamp[lo:hi]):
            found += 1
    return found / len(flying)


def false_tracks(
    estimates: Iterable[birdie_pb2.BallEstimate], flights: Sequence[tuple[int, int]]
) -> int:
    """Tracks whose first confirmed estimate lies outside every (launch_ns, end_ns) flight."""
    first_confirmed: dict[int, int] = {}
    for msg in estimates:
        if msg.state == birdie_pb2.TRACK_CONFIRMED and msg.track_id not in first_confirmed:
            first_confirmed[msg.track_id] = msg.stamp_ns
    return sum(
        1
        for stamp in first_confirmed.values()
        if not any(start <= stamp <= end for start, end in flights)
    )


def summary(values: Iterable[float]) -> dict[str, float | int | None]:
    """{"p50", "p95", "n"} of finite values, to 3 decimals (p50/p95 None when there are none)."""
    return percentile_summary(values, (50, 95), digits=3)


def intercept_report(
    per_serve: Sequence[dict[int, InterceptAccuracy | None]],
    lead_times_ms: Sequence[int] = LEAD_TIMES_MS,
) -> dict[str, dict[str, dict[str, float | int | None]]]:
    """The JSON fields intercept_position_error_mm and intercept_time_error_ms: lead time
    ("400", ...) → {p50, p95, n, missing}, missing counting serves without a prediction."""
    position: dict[str, dict[str, float | int | None]] = {}
    timing: dict[str, dict[str, float | int | None]] = {}
    for lead in lead_times_ms:
        errors = [serve.get(lead) for serve in per_serve]
        found = [e for e in errors if e is not None]
        missing = len(errors) - len(found)
        position[str(lead)] = {**summary(e.position_mm for e in found), "missing": missing}
        timing[str(lead)] = {**summary(e.time_ms for e in found), "missing": missing}
    return {"intercept_position_error_mm": position, "intercept_time_error_ms": timing}


def _distance_mm(obs: birdie_pb2.BallObservation, truth: np.ndarray) -> float:
    observed = np.array((obs.position.x, obs.position.y, obs.position.z))
    return 1e3 * float(np.linalg.norm(observed - truth))
