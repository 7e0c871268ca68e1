"""Estimator on protobuf messages: configuration from parameters, outputs, malformed input."""

from __future__ import annotations

import numpy as np
import pytest
from shuttle_truth import random_serve

from birdie.bus.schemas import birdie_pb2
from birdie.estimation.errors import ConfigError
from birdie.estimation.estimator import Estimator, EstimatorConfig
from birdie.estimation.track import Association


def _msg(t: float, position: np.ndarray, std: float = 0.002) -> birdie_pb2.BallObservation:
    msg = birdie_pb2.BallObservation(
        stamp_ns=round(t * 1e9),
        covariance=(np.eye(3) * std**2).ravel().tolist(),
        source_stamp_ns=round(t * 1e9) + 1000,
    )
    msg.position.x, msg.position.y, msg.position.z = position.tolist()
    return msg


def test_params_build_every_section_and_share_the_noise():
    """Nested parameters reach their sections; the noise section feeds EKF and predictor."""
    config = EstimatorConfig.from_params(
        {
            "flight": {"drag_length": 4.5},
            "noise": {"acceleration_density": 0.01},
            "track": {"confirm_updates": 4},
            "intercept": {"x_hit": 0.9},
            "observation_std_m": 0.003,
        }
    )
    assert config.flight.drag_length == 4.5 and config.track.confirm_updates == 4
    assert config.intercept.x_hit == 0.9 and config.observation_std_m == 0.003
    assert config.ekf.process_noise.acceleration_density == 0.01
    assert config.intercept.process_noise.acceleration_density == 0.01


@pytest.mark.parametrize(
    ("params", "needle"),
    [
        ({"flihgt": {}}, r"unknown estimator parameter\(s\) \['flihgt'\]; allowed: \['ekf'"),
        ({"track": {"gate": 3}}, r"unknown `track` setting\(s\) \['gate'\]; allowed: \["),
        ({"ekf": {"process_noise": {}}}, r"unknown `ekf` setting\(s\) \['process_noise'\]"),
        ({"intercept": {"step_fraction": 2.0}}, "step_fraction"),
        ({"flight": 3}, "must be a table"),
    ],
)
def test_bad_params_are_rejected_with_the_name(params, needle):
    """Misspelt sections or settings and out-of-range values raise ConfigError saying which."""
    with pytest.raises(ConfigError, match=needle):
        EstimatorConfig.from_params(params)


def test_a_serve_yields_estimates_and_valid_intercepts():
    """Messages of a simulated serve give TRACK_NONE, then tentative (no intercept), then
    confirmed estimates whose Intercept is valid, within 10 mm of the truth 300 ms out and
    carries the observation's source stamp."""
    rng = np.random.default_rng(0)
    serve = random_serve(rng)
    estimator = Estimator(EstimatorConfig())
    outputs = []
    for t in np.arange(0.0, serve.crossing_time_s - 0.3, 0.005):
        msg = _msg(t, serve.position(t) + rng.normal(0.0, 0.002, 3))
        outputs.append((msg, estimator.observe(msg)))
    first = outputs[0][1]
    assert first.estimate.state == birdie_pb2.TRACK_NONE and not first.intercept.valid
    assert first.intercept.reason == "no track"
    tentative = outputs[2][1]
    assert tentative.estimate.state == birdie_pb2.TRACK_TENTATIVE
    assert not tentative.intercept.valid and "tentative" in tentative.intercept.reason
    last_msg, last = outputs[-1]
    assert last.association is Association.TRACK_UPDATED
    assert last.estimate.state == birdie_pb2.TRACK_CONFIRMED and last.estimate.track_id == 1
    assert last.intercept.valid and last.intercept.source_stamp_ns == last_msg.source_stamp_ns
    predicted = np.array(
        [last.intercept.position.x, last.intercept.position.y, last.intercept.position.z]
    )
    assert np.linalg.norm(predicted - serve.crossing_state[0:3]) < 0.01
    assert abs(last.intercept.hit_stamp_ns * 1e-9 - serve.crossing_time_s) < 2e-3


def test_time_rules_report_a_change_once():
    """advance() reports the LOST and the dropped state once each, and None otherwise."""
    rng = np.random.default_rng(1)
    serve = random_serve(rng)
    estimator = Estimator(EstimatorConfig())
    for t in np.arange(0.0, 0.2, 0.005):
        estimator.observe(_msg(t, serve.position(t)))
    last_ns = round(0.195 * 1e9)
    assert estimator.advance(last_ns + 10_000_000) is None
    lost = estimator.advance(last_ns + 60_000_000)
    assert lost is not None and lost.estimate.state == birdie_pb2.TRACK_LOST
    assert lost.intercept.valid, "a briefly lost track still predicts from its last estimate"
    assert estimator.advance(last_ns + 70_000_000) is None
    dropped = estimator.advance(last_ns + 400_000_000)
    assert dropped is not None and dropped.estimate.state == birdie_pb2.TRACK_NONE


def test_a_time_step_output_carries_no_frame():
    """An intercept published by a time rule (the track turned LOST) was caused by no frame:
    its source stamp (for latency) is 0, not the last observation's arrival."""
    rng = np.random.default_rng(2)
    serve = random_serve(rng)
    estimator = Estimator(EstimatorConfig())
    for t in np.arange(0.0, 0.2, 0.005):
        fused = estimator.observe(_msg(t, serve.position(t)))
    assert fused.intercept.source_stamp_ns == round(0.195 * 1e9) + 1000
    lost = estimator.advance(round(0.195 * 1e9) + 60_000_000)
    assert lost is not None and lost.intercept.valid and lost.intercept.source_stamp_ns == 0
    assert lost.intercept.position == fused.intercept.position


def test_malformed_observations_are_counted_and_dropped():
    """A wrong-size covariance, a NaN position and a missing covariance (without a default)
    are counted as malformed and leave the tracker untouched; with observation_std_m the
    missing covariance is filled in."""
    estimator = Estimator(EstimatorConfig())
    bad = _msg(0.0, np.array([5.0, 0.0, 1.0]))
    del bad.covariance[3:]
    nan = _msg(0.005, np.array([np.nan, 0.0, 1.0]))
    bare = birdie_pb2.BallObservation(stamp_ns=10_000_000)
    for msg in (bad, nan, bare):
        assert estimator.observe(msg) is None
    assert estimator.counters()["malformed_observations"] == 3
    assert "covariance" in estimator.last_error
    assert estimator.tracker.counters.observations == 0
    filled = Estimator(EstimatorConfig(observation_std_m=0.003))
    assert filled.observe(bare) is not None


def test_rejected_observations_reuse_the_last_prediction():
    """A distractor rejected by the track's gate returns the last fused observation's
    Intercept (no new prediction) stamped with the distractor's frame arrival, the frame
    that caused it, while the estimate counts the rejection."""
    rng = np.random.default_rng(2)
    serve = random_serve(rng)
    estimator = Estimator(EstimatorConfig())
    for t in np.arange(0.0, 0.2, 0.005):
        last = estimator.observe(_msg(t, serve.position(t)))
    outlier = _msg(0.2, serve.position(0.2) + np.array([0.0, 0.3, 0.0]))
    distractor = estimator.observe(outlier)
    assert distractor.association is Association.TRACK_REJECTED
    assert distractor.intercept.source_stamp_ns == outlier.source_stamp_ns
    reused = type(last.intercept)()
    reused.CopyFrom(distractor.intercept)
    reused.source_stamp_ns = last.intercept.source_stamp_ns
    assert reused == last.intercept
    assert distractor.estimate.n_rejected == last.estimate.n_rejected + 1
