"""Scoring helpers of the tracking evaluation, on hand-made message streams."""

from __future__ import annotations

import json

import numpy as np
import pytest

from birdie.bus.schemas import birdie_pb2
from birdie.estimation.scoring import (
    InterceptAccuracy,
    TrueCrossing,
    detection_rate,
    false_tracks,
    intercept_errors,
    intercept_report,
    observation_errors_mm,
    summary,
)

MS = 1_000_000


def _intercept(stamp_ms: int, hit_ms: float, position, valid: bool = True) -> birdie_pb2.Intercept:
    msg = birdie_pb2.Intercept(stamp_ns=stamp_ms * MS, valid=valid, hit_stamp_ns=round(hit_ms * MS))
    msg.position.x, msg.position.y, msg.position.z = position
    return msg


def test_intercept_errors_use_the_latest_valid_prediction_before_each_lead_time():
    """At lead 300 ms the prediction stamped exactly 300 ms before counts, a later one does
    not, invalid ones are skipped; with none early enough the lead time has None."""
    crossing = TrueCrossing(stamp_ns=1000 * MS, position=np.array([0.7, 0.0, 1.5]))
    stream = [
        _intercept(650, 1002.0, (0.7, 0.010, 1.5)),
        _intercept(700, 1001.0, (0.7, 0.0, 1.503)),
        _intercept(705, 999.0, (0.7, 0.5, 1.0)),
        _intercept(800, 0.0, (0.0, 0.0, 0.0), valid=False),
        _intercept(900, 1000.5, (0.7, 0.0, 1.5005)),
    ]
    errors = intercept_errors(reversed(stream), crossing)
    assert errors[400] is None
    assert errors[300] == InterceptAccuracy(
        position_mm=pytest.approx(3.0), time_ms=pytest.approx(1.0)
    )
    assert errors[200].position_mm == pytest.approx(np.hypot(500, 500), rel=1e-6)
    assert errors[100].time_ms == pytest.approx(0.5)


def test_observation_errors_interpolate_the_in_flight_truth():
    """Truth at 0 and 10 ms along x: an observation at 5 ms is scored against the midpoint;
    ones outside the truth span or beyond a gap, and truth not in flight, are not scored."""
    truth = []
    for stamp_ms, x, flying in ((0, 1.0, True), (10, 2.0, True), (40, 5.0, True), (50, 9.0, False)):
        msg = birdie_pb2.ShuttleTruth(stamp_ns=stamp_ms * MS, in_flight=flying)
        msg.position.x = x
        truth.append(msg)
    observations = []
    for stamp_ms, x in ((5, 1.503), (10, 2.0), (25, 3.5), (45, 7.0), (-1, 1.0)):
        msg = birdie_pb2.BallObservation(stamp_ns=stamp_ms * MS)
        msg.position.x = x
        observations.append(msg)
    errors = observation_errors_mm(observations, truth)
    np.testing.assert_allclose(errors, [3.0, 0.0])


def test_detection_rate_counts_observed_in_flight_samples():
    """Two of three in-flight samples have an observation close in time and space."""
    truth, observations = [], []
    for stamp_ms, x in ((0, 1.0), (5, 2.0), (10, 3.0)):
        msg = birdie_pb2.ShuttleTruth(stamp_ns=stamp_ms * MS, in_flight=True)
        msg.position.x = x
        truth.append(msg)
    for stamp_ms, x in ((1, 1.01), (5, 2.5), (9, 3.0)):
        msg = birdie_pb2.BallObservation(stamp_ns=stamp_ms * MS)
        msg.position.x = x
        observations.append(msg)
    assert detection_rate(observations, truth, tolerance_ns=2 * MS) == pytest.approx(2 / 3)
    assert np.isnan(detection_rate(observations, [], tolerance_ns=MS))


def test_false_tracks_are_confirmed_outside_every_flight():
    """A track first confirmed between serves is false; one confirmed during a flight is not."""
    estimates = [
        birdie_pb2.BallEstimate(stamp_ns=100, track_id=1, state=birdie_pb2.TRACK_CONFIRMED),
        birdie_pb2.BallEstimate(stamp_ns=5000, track_id=1, state=birdie_pb2.TRACK_CONFIRMED),
        birdie_pb2.BallEstimate(stamp_ns=3000, track_id=2, state=birdie_pb2.TRACK_TENTATIVE),
        birdie_pb2.BallEstimate(stamp_ns=3500, track_id=2, state=birdie_pb2.TRACK_CONFIRMED),
    ]
    assert false_tracks(estimates, [(0, 1000), (4000, 6000)]) == 1
    assert false_tracks(estimates, [(0, 1000), (3000, 6000)]) == 0


def test_report_is_json_numbers_with_missing_counts():
    """The report maps "400".."100" to p50/p95/n/missing numbers and serialises as JSON."""
    per_serve = [
        {400: None, 300: InterceptAccuracy(position_mm=2.0, time_ms=0.5), 200: None, 100: None},
        {400: None, 300: InterceptAccuracy(position_mm=4.0, time_ms=1.5), 200: None, 100: None},
    ]
    report = intercept_report(per_serve)
    assert report["intercept_position_error_mm"]["300"] == {
        "p50": 3.0,
        "p95": 3.9,
        "n": 2,
        "missing": 0,
    }
    assert report["intercept_time_error_ms"]["400"] == {
        "p50": None,
        "p95": None,
        "n": 0,
        "missing": 2,
    }
    json.loads(json.dumps(report, allow_nan=False))
    assert summary([1.0, float("inf"), 3.0])["n"] == 2
