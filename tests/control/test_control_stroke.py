"""The stroke planner: commit rules, timing of the hit, setpoints within limits, retract."""

from __future__ import annotations

import numpy as np
import pytest

from birdie.control.demos import load_strokes
from birdie.control.demos.make_demos import stroke
from birdie.control.prediction import InterceptView, hit_target
from birdie.control.promp import learn_promp
from birdie.control.smoothing import MotionState
from birdie.control.stroke import (
    Decision,
    Phase,
    StrokeConfig,
    StrokeConfigError,
    StrokePlanner,
)
from birdie.harness.nominal_stroke import STROKE_BASIS
from birdie.simrig.shuttle import flight_step

NS = 1_000_000_000


@pytest.fixture(scope="module")
def promp():
    """A ProMP of slow strokes (half the demonstrations' hit velocities) with the planner's
    default timing, smooth enough for the smoother's jerk limits."""
    config = StrokeConfig()
    demos = load_strokes()
    t_hit = config.hit_phase * config.duration_s
    times = np.linspace(0.0, config.duration_s, 141)
    strokes = []
    for q_hit, qd_hit in zip(demos.q_hit, 0.5 * demos.qd_hit, strict=True):
        q, *_ = stroke(
            q_hit,
            qd_hit,
            ramp_s=t_hit,
            hit_phase=config.hit_phase,
            duration=config.duration_s,
            times=times,
        )
        strokes.append(q)
    return learn_promp([times] * len(strokes), strokes, basis=STROKE_BASIS)


def _planner(promp, **config) -> StrokePlanner:
    probe = StrokePlanner(promp, MotionState(np.zeros(7), np.zeros(7), np.zeros(7)))
    rest = probe.rest_position
    return StrokePlanner(
        promp, MotionState(rest, np.zeros(7), np.zeros(7)), config=StrokeConfig(**config)
    )


def _view(hit_s: float, *, track: int = 1, std: float = 0.01, valid: bool = True, y: float = 0.0):
    return InterceptView(
        track_id=track,
        valid=valid,
        stamp_ns=0,
        hit_stamp_ns=round(hit_s * NS),
        position=np.array([0.7, y, 1.1]),
        velocity=np.array([-1.3, 0.0, -6.0]),
        covariance=np.eye(6) * std**2,
    )


def _mean_theta(planner: StrokePlanner):
    """θ = the unconditioned mean state at the hit phase: conditioning on it keeps the mean."""
    config = planner.config
    mean = planner.promp.trajectory(np.array([config.hit_phase * config.duration_s]))
    theta = np.concatenate([mean.q[0], mean.qd[0]])
    return lambda context: theta


def test_commit_rules_follow_the_config(promp) -> None:
    """Invalid, too early, too late and too uncertain predictions are refused with their
    reason; a good one commits; the same one again changes nothing; a moved one re-plans;
    inside the lock time nothing is re-planned; another track is ignored during the stroke."""
    planner = _planner(promp, t_min_s=0.2, t_max_s=1.0, max_position_std_m=0.05, lock_s=0.1)
    theta = _mean_theta(planner)
    assert planner.offer(_view(1.0, valid=False), theta, 0) is Decision.INVALID
    assert planner.offer(_view(1.5), theta, 0) is Decision.TOO_EARLY
    assert planner.offer(_view(0.1), theta, 0) is Decision.TOO_LATE
    assert planner.offer(_view(0.9, std=0.2), theta, 0) is Decision.UNCERTAIN
    assert planner.phase is Phase.IDLE
    assert planner.offer(_view(0.9), theta, 0) is Decision.COMMITTED
    assert planner.offer(_view(0.9), theta, 10_000_000) is Decision.UNCHANGED
    assert planner.offer(_view(0.9, y=0.05), theta, 20_000_000) is Decision.REPLANNED
    assert planner.record.replans == 1
    assert planner.offer(_view(0.9, y=0.1), theta, round(0.85 * NS)) is Decision.IGNORED
    assert planner.offer(_view(0.9, track=2), theta, 30_000_000) is Decision.IGNORED


def test_hit_phase_lands_on_the_predicted_hit_stamp(promp) -> None:
    """The stroke starts hit_phase·T before the predicted hit, and a re-plan moves it along."""
    planner = _planner(promp, t_max_s=1.5)
    theta = _mean_theta(planner)
    planner.offer(_view(1.2), theta, 0)
    offset = round(planner.config.hit_phase * planner.config.duration_s * NS)
    assert planner.record.start_ns == round(1.2 * NS) - offset
    planner.offer(_view(1.25), theta, 0)
    assert planner.record.start_ns == round(1.25 * NS) - offset


def test_streamed_stroke_hits_the_via_point_within_limits_then_rests(promp) -> None:
    """Streaming a committed stroke from rest: every setpoint is inside the smoother's
    position, velocity and acceleration limits; at the hit stamp the setpoint is θ's
    position and velocity (within 2 mrad, 20 mrad/s: the mean stroke is reachable); after the
    follow-through the planner retracts and comes to rest at the rest posture."""
    planner = _planner(promp, t_max_s=1.5)
    theta = _mean_theta(planner)
    hit_ns = round(1.3 * NS)
    assert planner.offer(_view(1.3), theta, 0) is Decision.COMMITTED
    limits = planner.smoother.limits.arrays()
    dt_ns = 2_000_000
    at_hit = None
    now = 0
    for _ in range(2000):
        setpoint = planner.step(now)
        assert np.all(setpoint.position >= limits.position_min - 1e-9)
        assert np.all(setpoint.position <= limits.position_max + 1e-9)
        assert np.all(np.abs(setpoint.velocity) <= limits.velocity + 1e-6)
        assert np.all(np.abs(setpoint.acceleration) <= limits.acceleration + 1e-6)
        now += dt_ns
        if now == hit_ns:
            at_hit = setpoint
        if planner.phase is Phase.IDLE and now > hit_ns:
            break
    expected = theta(None)
    assert at_hit is not None
    assert np.max(np.abs(at_hit.position - expected[:7])) < 2e-3
    assert np.max(np.abs(at_hit.velocity - expected[7:])) < 2e-2
    assert planner.phase is Phase.IDLE
    assert np.allclose(planner.smoother.state.position, planner.rest_position, atol=1e-6)
    assert planner.finish_serve() is not None and planner.finish_serve() is None
    assert planner.offer(_view(3.0), theta, now) is Decision.IGNORED


def test_an_arm_that_stops_following_aborts_the_stroke_and_retracts_from_it(promp) -> None:
    """Mid-stroke the arm stays put (its driver restarted and homed, or holds): once it has
    lain more than abort_rad from the last setpoint for abort_cycles cycles the planner
    abandons the stroke — that serve's track is done — and the next setpoint starts at the
    measured arm, not on the old plan; an arm that follows (measured = last setpoint), even
    with single cycles beyond abort_rad, never aborts."""
    planner = _planner(promp, t_max_s=1.5, abort_rad=0.2, abort_cycles=5)
    theta = _mean_theta(planner)
    assert planner.offer(_view(1.3), theta, 0) is Decision.COMMITTED
    dt_ns, now, zero = 2_000_000, 0, np.zeros(7)
    setpoint = planner.step(now)
    while now < round(0.8 * NS):
        now += dt_ns
        following = MotionState(setpoint.position, setpoint.velocity, zero)
        if now % (50 * dt_ns) == 0:  # one cycle far behind, now and then
            following = MotionState(setpoint.position - 0.25, setpoint.velocity, zero)
        setpoint = planner.step(now, following)
    assert planner.phase is Phase.STROKE and planner.aborted_strokes == 0
    stuck = setpoint.position.copy()
    gaps = []
    for _ in range(500):
        now += dt_ns
        gaps.append(float(np.max(np.abs(stuck - setpoint.position))))
        last = setpoint
        setpoint = planner.step(now, MotionState(stuck, zero, zero))
        if planner.phase is not Phase.STROKE:
            break
    assert planner.phase is Phase.RETRACT and planner.aborted_strokes == 1
    assert np.max(np.abs(stuck - last.position)) > 0.2
    assert sum(g > 0.2 for g in gaps) == 5
    # The setpoint after the abort is one smoother step from the measured arm at rest.
    limits = planner.smoother.limits.arrays()
    step_bound = 0.5 * limits.acceleration * (planner.dt**2) + 1e-9
    assert np.all(np.abs(setpoint.position - stuck) <= step_bound)
    assert planner.offer(_view(1.3), theta, now) is Decision.IGNORED
    for _ in range(5000):
        now += dt_ns
        setpoint = planner.step(now, MotionState(setpoint.position, setpoint.velocity, zero))
        if planner.phase is Phase.IDLE:
            break
    assert planner.phase is Phase.IDLE
    assert np.allclose(setpoint.position, planner.rest_position, atol=1e-6)


def test_stroke_config_names_the_bad_field() -> None:
    """Bad windows, phases and rest postures are refused with the field in the message."""
    with pytest.raises(StrokeConfigError, match="t_min_s"):
        StrokeConfig(t_min_s=1.0, t_max_s=0.5)
    with pytest.raises(StrokeConfigError, match="hit_phase"):
        StrokeConfig(hit_phase=1.0)
    with pytest.raises(StrokeConfigError, match="rest_position"):
        StrokeConfig(rest_position=(0.0,) * 6)


def test_high_crossings_are_hit_where_the_path_comes_down_to_the_ceiling() -> None:
    """A crossing above max_hit_height_m is hit where the drag flight from it reaches that
    height: within 1 mm and 1 ms of the rig's own RK4 flight at 0.1 ms steps; a low
    crossing is hit at the plane with no delay."""
    config = StrokeConfig(max_hit_height_m=1.15)
    context = np.array([0.7, 0.1, 1.8, -1.3, 0.05, -5.9])
    target = hit_target(context, config)
    state, t = tuple(context), 0.0
    while state[2] > 1.15:
        state = flight_step(state, 1e-4, 9.81, 1.0 / 4.96)
        t += 1e-4
    assert np.linalg.norm(target.position - np.array(state[:3])) < 1e-3
    assert abs(target.delay_s - t) < 1e-3
    low = hit_target(np.array([0.7, 0.0, 1.0, -1.3, 0.0, -6.0]), config)
    assert low.delay_s == 0.0 and low.position[2] == 1.0
