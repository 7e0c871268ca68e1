"""The estimator against the sim rig's own ground truth (in-process Rig, default serves).

The rig's shuttle physics is written independently of birdie.estimation; here its truth is
observed with 2 mm Gaussian noise every 4 ms (two control ticks) and the intercept
predicted 300 ms before the rig's recorded plane crossing is compared with that crossing.
"""

from __future__ import annotations

import numpy as np
import pytest

from birdie.estimation.ekf import EkfConfig
from birdie.estimation.flight import FlightModel
from birdie.estimation.intercept import InterceptConfig, InterceptPredictor
from birdie.estimation.observation import Observation
from birdie.estimation.track import TrackManager, TrackState
from birdie.estimation.track_config import TrackConfig

simrig = pytest.importorskip("birdie.simrig.rig")


def _rig_errors(n_serves: int, drag_factor: float, seed: int) -> np.ndarray:
    """[position error mm, time error ms] per serve, predicted ~300 ms before the crossing."""
    rig = simrig.Rig()
    cfg = rig.config
    model = FlightModel(gravity=cfg.gravity, drag_length=cfg.shuttle.aero_length * drag_factor)
    predictor = InterceptPredictor(model, InterceptConfig(x_hit=cfg.x_hit))
    rng = np.random.default_rng(seed)
    hold = simrig.ServoCommand.hold(cfg.arm.home_position)
    errors = []
    for _ in range(n_serves):
        rig.reset()
        tracker = TrackManager(model=model, ekf=EkfConfig(), config=TrackConfig())
        history = []
        tick = 0
        while rig.serve_result().crossing is None and not rig.done:
            rig.step(hold)
            tick += 1
            if tick % 2 == 0:
                truth = rig.truth()
                history.append((truth.time, truth.shuttle_position.copy()))
        crossing = rig.serve_result().crossing
        if crossing is None:
            continue
        estimate = None
        for t, position in history:
            if t > crossing.time - 0.3:
                break
            noisy = position + rng.normal(0.0, 0.002, 3)
            tracker.observe(
                Observation(
                    stamp_ns=round(t * 1e9), position=noisy, covariance=np.eye(3) * 0.002**2
                )
            )
            estimate = tracker.current()
        assert estimate is not None and estimate.state is TrackState.CONFIRMED
        prediction = predictor.predict(
            estimate.mean, estimate.covariance, stamp_ns=estimate.stamp_ns
        )
        assert prediction.valid, prediction.reason
        position_error = np.linalg.norm(prediction.position - np.asarray(crossing.position))
        time_error = abs(prediction.hit_stamp_ns * 1e-9 - crossing.time)
        errors.append((position_error * 1e3, time_error * 1e3))
    assert len(errors) >= n_serves // 2, "most serves must reach the plane untouched"
    return np.array(errors)


def test_intercept_against_rig_truth():
    """On the rig's default serves, 300 ms before the crossing: position error p95 < 10 mm
    and time error p95 < 1.5 ms (the issue's goals, at 2 mm observation noise)."""
    p95 = np.percentile(_rig_errors(12, 1.0, seed=1), 95, axis=0)
    assert p95[0] < 10.0, p95
    assert p95[1] < 1.5, p95


@pytest.mark.parametrize("drag_factor", [0.9, 1.1])
def test_intercept_against_rig_truth_with_drag_off(drag_factor):
    """With the estimator's L off from the rig's by ±10 %: position error p95 < 30 mm."""
    p95 = np.percentile(_rig_errors(8, drag_factor, seed=2), 95, axis=0)
    assert p95[0] < 30.0, p95
