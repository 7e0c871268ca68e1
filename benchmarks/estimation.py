"""Estimator cost: tracker update and hitting-plane prediction, vs a naive 1 ms Euler predictor.

Serves are simulated with the flight model itself (fine RK4), observed with 2 mm noise at
200 Hz. Timed per observation: `TrackManager.observe` on a confirmed track (EKF predict +
gate + update); per prediction: `InterceptPredictor.predict` from the track's estimate
(coarse RK4 with the STM, mean and covariance), next to a naive peer that integrates mean
and covariance with explicit Euler at 1 ms steps (F = I + A dt) to the plane. Both
predictions' errors against a 0.1 ms RK4 reference of the same estimate are reported too.
"""

from __future__ import annotations

import math
import time

import numpy as np

from birdie.bus.stats import percentile_summary
from birdie.estimation.ekf import EkfConfig
from birdie.estimation.flight import STATE_DIM, FlightModel
from birdie.estimation.intercept import InterceptConfig, InterceptPredictor
from birdie.estimation.observation import Observation
from birdie.estimation.track import TrackManager, TrackState
from birdie.estimation.track_config import TrackConfig

NAME = "estimation"

_PERIOD_S = 0.005
_NOISE_M = 0.002


def _truth(model: FlightModel, rng: np.random.Generator, kind: str) -> list[np.ndarray]:
    """States every 5 ms of one serve until it crosses the default plane: a "drive"
    (12–25 m/s, 0–20° up, ~0.5 s) or a "lob" as the rig serves (18 m/s, 50–70° up, ~1.7 s)."""
    if kind == "drive":
        speed, elevation = rng.uniform(12.0, 25.0), math.radians(rng.uniform(0.0, 20.0))
        start = np.array([rng.uniform(6.0, 8.0), rng.uniform(-0.5, 0.5), rng.uniform(1.0, 2.0)])
    else:
        speed, elevation = 18.0, math.radians(rng.uniform(50.0, 70.0))
        start = np.array([6.5, 0.0, 1.2])
    state = model.state(start, speed * np.array([-math.cos(elevation), 0.0, math.sin(elevation)]))
    states = []
    while state[0] > InterceptConfig().x_hit and state[2] > 0.0 and len(states) < 600:
        states.append(state)
        state = model.propagate(state, _PERIOD_S, max_step=0.001).state
    return states


def _naive_euler(model: FlightModel, mean: np.ndarray, cov: np.ndarray, x_hit: float) -> tuple:
    """Explicit Euler at 1 ms on mean and covariance (F = I + A dt) until x <= x_hit."""
    dt = 1e-3
    x = mean.copy()
    p = cov.copy()
    eye = np.eye(STATE_DIM)
    t = 0.0
    while x[0] > x_hit and t < 3.0:
        v = x[3:6]
        speed = math.sqrt(v @ v)
        a = np.zeros((STATE_DIM, STATE_DIM))
        a[0:3, 3:6] = np.eye(3)
        a[3:6, 3:6] = -x[6] * (speed * np.eye(3) + np.outer(v, v) / max(speed, 1e-12))
        a[3:6, 6] = -speed * v
        f = eye + a * dt
        p = f @ p @ f.T
        x = x + model.derivative(x) * dt
        t += dt
    return t, x


def _percentiles(samples_ns: list[int]) -> dict[str, float]:
    return percentile_summary(np.array(samples_ns) * 1e-3, unit="us", digits=1)


def _measure(kind: str, n_serves: int, naive_every: int, rng: np.random.Generator) -> dict:
    model = FlightModel()
    predictor = InterceptPredictor(model, InterceptConfig())
    reference = InterceptPredictor(
        model, InterceptConfig(step_fraction=0.01, max_step_s=1e-4, max_horizon_s=3.0)
    )
    update_ns: list[int] = []
    predict_ns: list[int] = []
    predict_300_ns: list[int] = []
    naive_ns: list[int] = []
    errors: dict[str, list[float]] = {"mm": [], "ms": [], "naive_mm": [], "naive_ms": []}
    for _ in range(n_serves):
        states = _truth(model, rng, kind)
        tracker = TrackManager(model=model, ekf=EkfConfig(), config=TrackConfig())
        arrival = len(states) * _PERIOD_S
        for i, state in enumerate(states):
            obs = Observation(
                stamp_ns=round(i * _PERIOD_S * 1e9),
                position=state[0:3] + rng.normal(0.0, _NOISE_M, 3),
                covariance=np.eye(3) * _NOISE_M**2,
            )
            confirmed = (est := tracker.current()) is not None and est.state is TrackState.CONFIRMED
            start = time.perf_counter_ns()
            tracker.observe(obs)
            elapsed = time.perf_counter_ns() - start
            if not confirmed:
                continue
            update_ns.append(elapsed)
            est = tracker.current()
            start = time.perf_counter_ns()
            prediction = predictor.predict(est.mean, est.covariance, stamp_ns=est.stamp_ns)
            predict_ns.append(time.perf_counter_ns() - start)
            if abs(arrival - i * _PERIOD_S - 0.3) < 0.05:
                predict_300_ns.append(predict_ns[-1])
            if i % naive_every == 0 and prediction.valid:
                start = time.perf_counter_ns()
                t_naive, x_naive = _naive_euler(
                    model, est.mean, est.covariance, predictor.config.x_hit
                )
                naive_ns.append(time.perf_counter_ns() - start)
                truth = reference.predict(est.mean, est.covariance)
                errors["mm"].append(
                    1e3 * float(np.linalg.norm(prediction.position - truth.position))
                )
                errors["naive_mm"].append(
                    1e3 * float(np.linalg.norm(x_naive[0:3] - truth.position))
                )
                errors["ms"].append(1e3 * abs(prediction.time_to_plane_s - truth.time_to_plane_s))
                errors["naive_ms"].append(1e3 * abs(t_naive - truth.time_to_plane_s))
    predict = _percentiles(predict_ns)
    naive = _percentiles(naive_ns)
    return {
        "tracker_update_confirmed": _percentiles(update_ns),
        "intercept_predict": predict,
        "intercept_predict_300ms_before_arrival": _percentiles(predict_300_ns),
        "naive_euler_1ms_predict": naive,
        "speedup_p50": round(naive["p50_us"] / predict["p50_us"], 1),
        "predict_error_vs_fine_rk4_max": {
            "position_mm": round(max(errors["mm"]), 4),
            "time_ms": round(max(errors["ms"]), 5),
        },
        "naive_error_vs_fine_rk4_max": {
            "position_mm": round(max(errors["naive_mm"]), 3),
            "time_ms": round(max(errors["naive_ms"]), 3),
        },
        "serves": n_serves,
    }


def run(*, quick: bool) -> dict:
    """Time tracker updates and predictions over simulated drives and lobs (module doc)."""
    rng = np.random.default_rng(0)
    n_serves = 2 if quick else 12
    naive_every = 10 if quick else 5
    return {kind: _measure(kind, n_serves, naive_every, rng) for kind in ("drive", "lob")}
