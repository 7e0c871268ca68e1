"""Track manager life cycle and end-to-end intercept accuracy on independently simulated serves."""

from __future__ import annotations

import numpy as np
import pytest
from shuttle_truth import DRAG_LENGTH, free_flight, random_serve

from birdie.bus.schemas import birdie_pb2
from birdie.estimation.ekf import EkfConfig
from birdie.estimation.errors import ConfigError
from birdie.estimation.flight import FlightModel
from birdie.estimation.intercept import InterceptConfig, InterceptPredictor
from birdie.estimation.observation import Observation
from birdie.estimation.track import Association, TrackConfig, TrackManager, TrackState

NOISE_M = 0.002
PERIOD_S = 0.005


def _tracker(drag_length: float = DRAG_LENGTH) -> TrackManager:
    return TrackManager(
        model=FlightModel(drag_length=drag_length), ekf=EkfConfig(), config=TrackConfig()
    )


def _observation(t: float, position: np.ndarray) -> Observation:
    return Observation(
        stamp_ns=round(t * 1e9), position=position, covariance=np.eye(3) * NOISE_M**2
    )


def _noisy(serve, t: float, rng: np.random.Generator) -> Observation:
    return _observation(t, serve.position(t) + rng.normal(0.0, NOISE_M, 3))


def _intercept_errors(
    drag_factor: float, n_serves: int, seed: int, kind: str
) -> dict[int, np.ndarray]:
    """Position [mm] and time [ms] errors of the prediction made at the last observation
    before 400/300/200/100 ms before arrival; a serve without a confirmed track counts as inf."""
    rng = np.random.default_rng(seed)
    model = FlightModel(drag_length=DRAG_LENGTH * drag_factor)
    predictor = InterceptPredictor(model, InterceptConfig())
    befores = (400, 300, 200, 100)
    errors = {b: [] for b in befores}
    for _ in range(n_serves):
        serve = random_serve(rng, kind)
        tracker = TrackManager(model=model, ekf=EkfConfig(), config=TrackConfig())
        arrival = serve.crossing_time_s
        pending = list(befores)
        for t in np.arange(0.0, arrival, PERIOD_S):
            tracker.observe(_noisy(serve, t, rng))
            while pending and t + PERIOD_S > arrival - pending[0] * 1e-3:
                estimate = tracker.current()
                before = pending.pop(0)
                if estimate is None or estimate.state is not TrackState.CONFIRMED:
                    errors[before].append((np.inf, np.inf))
                    continue
                prediction = predictor.predict(
                    estimate.mean, estimate.covariance, stamp_ns=estimate.stamp_ns
                )
                position_error = np.linalg.norm(prediction.position - serve.crossing_state[0:3])
                time_error = abs(prediction.hit_stamp_ns * 1e-9 - arrival)
                errors[before].append((position_error * 1e3, time_error * 1e3))
    return {b: np.array(e) for b, e in errors.items()}


def _p95(drag_factor: float, n_serves: int, seed: int, kind: str) -> dict[int, np.ndarray]:
    """p95 of [position error mm, time error ms] by time before arrival [ms]."""
    errors = _intercept_errors(drag_factor, n_serves=n_serves, seed=seed, kind=kind)
    return {before: np.percentile(e, 95, axis=0) for before, e in errors.items()}


@pytest.mark.parametrize(("kind", "n_serves", "limit_mm"), [("flat", 40, 6.0), ("lob", 20, 8.0)])
def test_intercept_accuracy_300_ms_before_arrival(kind, n_serves, limit_mm):
    """2 mm noise at 200 Hz, exact drag prior: at 300 ms before arrival the plane position
    error p95 is below 6 mm for drives and 8 mm for lobs (goal 10 mm), the time error p95
    below 1.5 ms; the errors shrink from 400 to 100 ms before arrival."""
    p95 = _p95(1.0, n_serves, seed=21, kind=kind)
    assert p95[300][0] < limit_mm, p95
    assert p95[300][1] < 1.5, p95
    assert np.all(p95[100] < p95[400]), p95


@pytest.mark.parametrize(("drag_factor", "kind"), [(0.9, "lob"), (1.1, "lob"), (1.1, "flat")])
def test_intercept_accuracy_with_drag_length_off_by_ten_percent(drag_factor, kind):
    """With the model's L off by ±10 %, the online drag estimate keeps the 300 ms position
    error p95 within 10 mm (goal 30 mm) and the time error p95 within 2 ms."""
    p95 = _p95(drag_factor, 15, seed=22, kind=kind)[300]
    assert p95[0] < 10.0, p95
    assert p95[1] < 2.0, p95


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["flat", "lob"])
@pytest.mark.parametrize("drag_factor", [0.9, 1.0, 1.1])
def test_intercept_accuracy_over_many_serves(drag_factor, kind):
    """The same claims over 150 serves per case: p95 at 300 ms within 8 mm and 1.5 ms with
    the exact prior, within 10 mm and 2 ms with L off by ±10 %."""
    p95 = _p95(drag_factor, 150, seed=24, kind=kind)[300]
    exact = drag_factor == 1.0
    assert p95[0] < (8.0 if exact else 10.0), p95
    assert p95[1] < (1.5 if exact else 2.0), p95


def test_drag_estimation_is_what_absorbs_the_drag_error():
    """Control: with k fixed at a 10 % wrong L, the same serves miss by far more than 10 mm."""
    rng = np.random.default_rng(23)
    model = FlightModel(drag_length=DRAG_LENGTH * 1.1)
    fixed = EkfConfig(drag_prior_relative_std=0.0)
    predictor = InterceptPredictor(model, InterceptConfig())
    misses = []
    for _ in range(8):
        serve = random_serve(rng)
        tracker = TrackManager(model=model, ekf=fixed, config=TrackConfig())
        for t in np.arange(0.0, serve.crossing_time_s - 0.3, PERIOD_S):
            tracker.observe(_noisy(serve, t, rng))
        estimate = tracker.current()
        prediction = predictor.predict(estimate.mean, estimate.covariance)
        misses.append(np.linalg.norm(prediction.position - serve.crossing_state[0:3]))
    assert np.median(misses) > 0.015


def test_a_serve_becomes_one_confirmed_track():
    """A pair, then tentative from the third observation, confirmed at the
    (2 + confirm_updates)-th, id 1,
    no rejections on clean data, and the BallEstimate message carries it."""
    rng = np.random.default_rng(1)
    serve = random_serve(rng)
    tracker = _tracker()
    states = []
    for t in np.arange(0.0, 0.2, PERIOD_S):
        tracker.observe(_noisy(serve, t, rng))
        estimate = tracker.current()
        states.append(TrackState.NONE if estimate is None else estimate.state)
    assert states[0] is TrackState.NONE and states[1] is TrackState.NONE
    assert states[2] is TrackState.TENTATIVE
    first_confirmed = states.index(TrackState.CONFIRMED)
    assert first_confirmed == 1 + TrackConfig().confirm_updates
    estimate = tracker.current()
    assert estimate.track_id == 1 and estimate.n_rejected == 0
    assert tracker.counters.tracks_confirmed == 1
    msg = birdie_pb2.BallEstimate.FromString(estimate.to_msg().SerializeToString())
    assert (
        msg.state == birdie_pb2.TRACK_CONFIRMED and len(msg.mean) == 6 and len(msg.covariance) == 36
    )
    assert estimate.drag_length == pytest.approx(DRAG_LENGTH, rel=0.2)


def _confirmed_tracker(rng, serve, until_s: float) -> TrackManager:
    tracker = _tracker()
    for t in np.arange(0.0, until_s, PERIOD_S):
        tracker.observe(_noisy(serve, t, rng))
    assert tracker.current().state is TrackState.CONFIRMED
    return tracker


def test_a_single_outlier_does_not_move_the_estimate():
    """An observation 5 cm off is rejected and leaves the estimate as if it never came
    (up to splitting the next predict in two RK4 steps: < 1 µm, < 1 µm/s)."""
    rng = np.random.default_rng(2)
    serve = random_serve(rng)
    tracker = _confirmed_tracker(rng, serve, 0.3)
    twin_rng = np.random.default_rng(2)
    twin = _confirmed_tracker(twin_rng, random_serve(twin_rng), 0.3)
    t = 0.3
    outlier = _observation(t - 0.0025, serve.position(t - 0.0025) + np.array([0.0, 0.05, 0.0]))
    assert tracker.observe(outlier) is Association.TRACK_REJECTED
    clean = _noisy(serve, t, rng)
    assert tracker.observe(clean) is Association.TRACK_UPDATED
    twin.observe(clean)
    np.testing.assert_allclose(tracker.current().mean, twin.current().mean, rtol=0, atol=1e-6)
    assert tracker.current().n_rejected == 1 and twin.current().n_rejected == 0


def test_a_burst_of_distractors_creates_no_track():
    """300 ms of 15 random blobs per frame in the court volume, plus a static lamp, and no
    shuttle: no track is confirmed and the tracker reports none."""
    rng = np.random.default_rng(3)
    tracker = _tracker()
    lamp = np.array([4.0, 1.0, 2.5])
    for t in np.arange(0.0, 0.3, PERIOD_S):
        for _ in range(15):
            blob = rng.uniform((0.5, -3.0, 0.0), (9.0, 3.0, 3.0))
            tracker.observe(_observation(t, blob))
        tracker.observe(_observation(t, lamp + rng.normal(0.0, NOISE_M, 3)))
    assert tracker.counters.tracks_confirmed == 0
    assert tracker.counters.pairs_started > 100, "the burst must exercise the confirmation"
    estimate = tracker.current()
    assert estimate is None or estimate.state is TrackState.TENTATIVE


def test_a_serve_is_tracked_through_a_distractor_burst():
    """Blobs around a confirmed track do not disturb it: its intercept stays within 10 mm."""
    rng = np.random.default_rng(4)
    serve = random_serve(rng)
    tracker = _tracker()
    stop = serve.crossing_time_s - 0.3
    for t in np.arange(0.0, stop, PERIOD_S):
        if 0.1 < t < 0.2:
            for _ in range(10):
                tracker.observe(_observation(t, serve.position(t) + rng.normal(0.0, 0.3, 3)))
        tracker.observe(_noisy(serve, t, rng))
    estimate = tracker.current()
    assert estimate.state is TrackState.CONFIRMED and estimate.track_id == 1
    assert estimate.n_rejected > 50
    prediction = InterceptPredictor(FlightModel(), InterceptConfig()).predict(
        estimate.mean, estimate.covariance
    )
    assert np.linalg.norm(prediction.position - serve.crossing_state[0:3]) < 0.01


def test_a_hit_drops_the_track_and_the_return_creates_none():
    """After the shuttle is hit back (vx > 0), the track is dropped within 4 frames as a hit
    and the returning shuttle starts no new track."""
    rng = np.random.default_rng(5)
    serve = random_serve(rng)
    t_hit = serve.crossing_time_s
    tracker = _tracker()
    for t in np.arange(0.0, t_hit, PERIOD_S):
        tracker.observe(_noisy(serve, t, rng))
    assert tracker.current().state is TrackState.CONFIRMED
    hit_state = serve.crossing_state.copy()
    hit_state[3:6] = np.array([25.0, 0.0, 8.0])
    t_back = np.arange(PERIOD_S, 0.4, PERIOD_S)
    back = [free_flight(hit_state, dt)[0:3] for dt in t_back]
    dropped_after = None
    for i, (dt, position) in enumerate(zip(t_back, back, strict=True)):
        tracker.observe(_observation(t_hit + dt, position + rng.normal(0.0, NOISE_M, 3)))
        if dropped_after is None and tracker.counters.dropped_hit:
            dropped_after = i + 1
    assert dropped_after is not None and dropped_after <= 4
    assert "hit" in tracker.last_drop_reason
    assert tracker.counters.tracks_confirmed == 1
    estimate = tracker.current()
    assert estimate is None or estimate.state is TrackState.TENTATIVE


def test_lost_track_is_dropped_and_a_new_serve_gets_a_new_id():
    """Without observations a track turns LOST after lost_after_s and is dropped after
    drop_after_s; the next serve becomes track 2."""
    rng = np.random.default_rng(6)
    config = TrackConfig()
    tracker = _tracker()
    serve = random_serve(rng)
    for t in np.arange(0.0, 0.3, PERIOD_S):
        tracker.observe(_noisy(serve, t, rng))
    last = round(0.3 * 1e9) - round(PERIOD_S * 1e9)
    tracker.advance(last + round((config.lost_after_s + 0.01) * 1e9))
    assert tracker.current().state is TrackState.LOST
    tracker.advance(last + round((config.drop_after_s + 0.01) * 1e9))
    assert tracker.current() is None and "lost" in tracker.last_drop_reason
    second = random_serve(rng)
    start = 1.0
    for t in np.arange(0.0, 0.1, PERIOD_S):
        tracker.observe(_noisy_at(second, t, start, rng))
    assert tracker.current().track_id == 2 and tracker.current().state is TrackState.CONFIRMED


def _noisy_at(serve, t: float, offset: float, rng) -> Observation:
    return _observation(offset + t, serve.position(t) + rng.normal(0.0, NOISE_M, 3))


def test_a_new_serve_replaces_a_lost_track():
    """A new serve confirming while the previous track is LOST replaces it (new id)."""
    rng = np.random.default_rng(7)
    tracker = _tracker()
    first = random_serve(rng)
    for t in np.arange(0.0, 0.2, PERIOD_S):
        tracker.observe(_noisy(first, t, rng))
    second = random_serve(rng)
    for t in np.arange(0.0, 0.1, PERIOD_S):
        tracker.observe(_noisy_at(second, t, 0.26, rng))
    assert tracker.current().track_id == 2
    assert tracker.counters.dropped_replaced == 1


def test_out_of_order_observation_is_ignored():
    """An observation older than the track's estimate is counted and ignored."""
    rng = np.random.default_rng(8)
    serve = random_serve(rng)
    tracker = _confirmed_tracker(rng, serve, 0.2)
    before = tracker.current()
    assert tracker.observe(_noisy(serve, 0.1, rng)) is Association.OUT_OF_ORDER
    np.testing.assert_array_equal(tracker.current().mean, before.mean)
    assert tracker.counters.out_of_order == 1


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"gate_probability": 1.0}, "gate_probability"),
        ({"confirm_updates": 0}, "confirm_updates"),
        ({"min_speed": 10.0, "max_speed": 5.0}, "max_speed"),
        ({"lost_after_s": 0.5, "drop_after_s": 0.1}, "drop_after_s"),
        ({"pair_window_s": 0.0}, "pair_window_s"),
    ],
)
def test_invalid_track_config_names_the_field(kwargs, field):
    """Out-of-range TrackConfig values raise ConfigError naming the field."""
    with pytest.raises(ConfigError, match=field):
        TrackConfig(**kwargs)
