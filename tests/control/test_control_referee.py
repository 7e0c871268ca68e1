"""The referee seam: closest approach, reward, the lab judge and the rig side over the bus."""

from __future__ import annotations

import time

import numpy as np
import pytest

from birdie.bus import keys
from birdie.bus.pubsub import Publisher
from birdie.bus.schemas.birdie_pb2 import (
    Outcome,
    RacketTruth,
    ServeOutcome,
    ServeStart,
    ShuttleTruth,
    Vec3,
)
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.control.approach import Approach, ApproachTracker
from birdie.control.lab_referee import LabJudge
from birdie.control.reward import RefereeConfig, RefereeConfigError, reward, reward_hash
from birdie.control.rig_referee import RigReferee
from birdie.drivers.wam.kinematics import joint_frames, racket_pose
from birdie.simrig.config import HOME_POSITION
from birdie.simrig.shuttle import flight_step
from tests.conftest import free_tcp_port


def test_paper_reward_is_minus_l1_at_the_approach_plus_the_return_and_target_bonuses() -> None:
    """R = −(|dx| + |dy| + |dz|) at the closest approach, + b_r for a return, + b_t in the
    target; a serve with no stroke scores the floor, and a far approach is charged no more."""
    config = RefereeConfig(return_bonus=1.5, target_bonus=2.5, floor_m=2.0)
    approach = Approach(0, np.array([1.0, 2.0, 3.0]), np.array([1.1, 1.8, 3.05]))
    landing = np.array([5.0, 0.0, 0.0])
    assert reward(approach, Outcome.OUTCOME_MISSED, None, config) == pytest.approx(-0.35)
    assert reward(approach, Outcome.OUTCOME_HIT_NOT_RETURNED, landing, config) == pytest.approx(
        -0.35
    )
    assert reward(approach, Outcome.OUTCOME_RETURNED, landing, config) == pytest.approx(1.15)
    assert reward(approach, Outcome.OUTCOME_IN_TARGET, landing, config) == pytest.approx(3.65)
    assert reward(None, Outcome.OUTCOME_MISSED, None, config) == -2.0
    far = Approach(0, np.zeros(3), np.array([3.0, 3.0, 3.0]))
    assert reward(far, Outcome.OUTCOME_MISSED, None, config) == -2.0


def test_tradeoff_reward_grows_with_depth_and_charges_the_net_and_a_long_return() -> None:
    """Trade-off R: b_r + k·depth for a return up to the long line, −out_loss beyond it,
    −net_loss for a hit that is not returned; it depends only on landing and approach."""
    config = RefereeConfig(
        kind="tradeoff", return_bonus=1.0, depth_gain=0.5, long_line_m=2.0, out_loss=1.0,
        net_loss=0.25, target_bonus=0.0,
    )  # fmt: skip
    approach = Approach(0, np.zeros(3), np.array([0.05, 0.0, 0.05]))
    net = config.net_x
    returned = Outcome.OUTCOME_RETURNED
    at = [reward(approach, returned, np.array([net + d, 0.0, 0.0]), config) for d in (0.5, 1.5)]
    assert at == pytest.approx([-0.1 + 1.0 + 0.25, -0.1 + 1.0 + 0.75])
    long = reward(approach, returned, np.array([net + 2.5, 0.0, 0.0]), config)
    assert long == pytest.approx(-0.1 - 1.0)
    into_net = reward(approach, Outcome.OUTCOME_HIT_NOT_RETURNED, np.array([2.9, 0, 0]), config)
    assert into_net == pytest.approx(-0.1 - 0.25)


def test_reward_hash_changes_with_every_setting_and_not_otherwise() -> None:
    """The reward's fingerprint is stable for equal settings and differs when one changes."""
    assert reward_hash(RefereeConfig()) == reward_hash(RefereeConfig())
    assert reward_hash(RefereeConfig()) != reward_hash(RefereeConfig(return_bonus=2.0))
    assert reward_hash(RefereeConfig()) != reward_hash(RefereeConfig(kind="tradeoff"))


def test_tracker_matches_a_brute_force_closest_approach_with_interpolated_racket() -> None:
    """The tracker's closest approach equals a brute-force search over shuttle samples with
    the racket linearly interpolated (numpy.interp per axis) to each sample's time."""
    rng = np.random.default_rng(3)
    racket_t = np.arange(0, 1_000_000_000, 2_000_000)
    racket_p = np.cumsum(rng.normal(0, 0.01, (len(racket_t), 3)), axis=0)
    shuttle_t = np.sort(rng.integers(100_000_000, 900_000_000, 300))
    shuttle_p = rng.normal(0, 0.2, (300, 3))
    tracker = ApproachTracker()
    tracker.window(200_000_000, 800_000_000)
    for t, p in zip(racket_t, racket_p, strict=True):
        tracker.add_racket(int(t), p)
    for t, p in zip(shuttle_t, shuttle_p, strict=True):
        tracker.add_shuttle(int(t), p)
    inside = (shuttle_t >= 200_000_000) & (shuttle_t <= 800_000_000)
    interp = np.stack([np.interp(shuttle_t, racket_t, racket_p[:, k]) for k in range(3)], axis=1)
    distances = np.linalg.norm(shuttle_p - interp, axis=1)
    distances[~inside] = np.inf
    best = int(np.argmin(distances))
    assert tracker.closest is not None
    assert tracker.closest.stamp_ns == shuttle_t[best]
    assert tracker.closest.distance == pytest.approx(distances[best], abs=1e-12)


def test_referee_config_rejects_a_negative_bonus() -> None:
    """A negative target bonus is refused with the field named."""
    with pytest.raises(RefereeConfigError, match="target_bonus"):
        RefereeConfig(target_bonus=-1.0)


def _fly(state: tuple[float, ...], t: float, dt: float, until: float) -> list[tuple[float, tuple]]:
    out = []
    while t < until and state[2] > 0.0:
        out.append((t, state))
        state = flight_step(state, dt, 9.81, 1.0 / 4.96)
        t += dt
    return out


def test_lab_judge_finds_the_approach_and_extrapolates_a_return_to_the_target() -> None:
    """Observations of a shuttle falling past the FK string-bed centre, then flying back over
    the net: the approach is the sample nearest the FK centre, the landing point is within
    5 cm of the flight's own landing (flown at 1 ms with the rig's RK4), the outcome is
    in-target and the reward −L1 + b."""
    config = RefereeConfig(target_bonus=1.0, target_centre=(5.0, 0.0), target_size=(3.0, 3.0))
    judge = LabJudge(config)
    q = np.array(HOME_POSITION)
    centre = racket_pose(joint_frames(q)).centre
    for k in range(0, 1200):
        judge.observe_arm(k * 2_000_000, q)
    incoming = _fly(
        (centre[0] + 0.5, centre[1] + 0.02, centre[2] + 1.5, -1.2, 0.0, -5.5), 0.3, 0.005, 0.62
    )
    for t, s in incoming:
        assert judge.observe_shuttle(round(t * 1e9), np.array(s[:3])) is None
    t_hit = incoming[-1][0] + 0.005
    start = (*incoming[-1][1][:3], 6.0, 0.0, 6.0)
    outgoing = _fly(start, t_hit, 0.005, t_hit + 0.25)
    for t, s in outgoing:
        judge.observe_shuttle(round(t * 1e9), np.array(s[:3]))
    assert judge.decide(round((outgoing[-1][0] + 0.1) * 1e9)) is None
    verdict = judge.decide(round((outgoing[-1][0] + 0.5) * 1e9))
    assert verdict is not None
    full = _fly((*outgoing[-1][1],), outgoing[-1][0], 0.001, 10.0)
    last = full[-1][1]
    assert verdict.landing_point is not None
    assert np.linalg.norm(verdict.landing_point[:2] - np.array(last[:2])) < 0.05
    assert verdict.outcome == Outcome.OUTCOME_IN_TARGET
    observed = np.array([s[:3] for _, s in incoming + outgoing])
    nearest = observed[np.argmin(np.linalg.norm(observed - centre, axis=1))]
    assert verdict.approach is not None
    assert np.allclose(verdict.approach.shuttle, nearest)
    # in the target: the return bonus and the target bonus (1 each by default)
    assert verdict.reward == pytest.approx(-np.abs(nearest - centre).sum() + 2.0)


def test_lab_judge_calls_a_shuttle_that_never_comes_back_missed() -> None:
    """A shuttle that falls past the racket to the floor, never moving towards the net, is
    judged missed with no landing point."""
    judge = LabJudge()
    q = np.array(HOME_POSITION)
    for k in range(0, 1000):
        judge.observe_arm(k * 2_000_000, q)
    for t, s in _fly((1.0, 0.0, 2.5, -1.0, 0.0, -5.0), 0.2, 0.005, 1.9):
        judge.observe_shuttle(round(t * 1e9), np.array(s[:3]))
    verdict = judge.decide(round(3.0 * 1e9))
    assert verdict is not None and verdict.outcome == Outcome.OUTCOME_MISSED


def _vec(p) -> Vec3:
    return Vec3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


@pytest.mark.integration
def test_rig_referee_judges_a_serve_from_truth_on_the_bus() -> None:
    """From ServeStart, shuttle and racket truth and the ServeOutcome on the bus, the rig
    referee's verdict has the rig's outcome and R = −L1 at the closest approach in the window."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        referee = RigReferee(session, RefereeConfig(target_bonus=0.5))
        pubs = {
            "serve": Publisher(session, keys.SIMRIG_TRUTH_SERVE, ServeStart),
            "shuttle": Publisher(session, keys.SIMRIG_TRUTH_SHUTTLE, ShuttleTruth),
            "racket": Publisher(session, keys.SIMRIG_TRUTH_RACKET, RacketTruth),
            "outcome": Publisher(session, keys.SIMRIG_TRUTH_OUTCOME, ServeOutcome),
        }
        time.sleep(0.5)
        pubs["serve"].put(ServeStart(stamp_ns=0, serve_id=7))
        time.sleep(0.2)
        referee.stroke(100_000_000, 300_000_000)
        racket = np.array([0.7, 0.0, 1.5])
        best = None
        for k in range(0, 80):
            stamp = k * 5_000_000
            shuttle = np.array([0.7 + 0.01 * (k - 40), 0.02, 1.5 + 0.005 * abs(k - 41)])
            pubs["racket"].put(RacketTruth(stamp_ns=stamp, position=_vec(racket)))
            pubs["shuttle"].put(
                ShuttleTruth(stamp_ns=stamp, serve_id=7, position=_vec(shuttle), in_flight=True)
            )
            if 100_000_000 <= stamp <= 300_000_000:
                d = float(np.linalg.norm(shuttle - racket))
                if best is None or d < best[0]:
                    best = (d, shuttle)
            time.sleep(0.001)
        pubs["outcome"].put(
            ServeOutcome(stamp_ns=400_000_000, serve_id=7, outcome=Outcome.OUTCOME_IN_TARGET)
        )
        deadline = time.monotonic() + 5.0
        verdict = None
        while verdict is None and time.monotonic() < deadline:
            verdict = referee.poll()
            time.sleep(0.01)
        referee.close()
        for pub in pubs.values():
            pub.close()
    assert verdict is not None and verdict.serve_id == 7
    assert verdict.outcome == Outcome.OUTCOME_IN_TARGET
    assert verdict.reward == pytest.approx(-np.abs(best[1] - racket).sum() + 1.0 + 0.5)


def test_tracker_waits_for_the_racket_sample_of_a_shuttle_that_came_first() -> None:
    """A shuttle sample newer than every racket sample (truth on two keys arrives in any
    order) is matched once a later racket sample arrives, not dropped."""
    tracker = ApproachTracker()
    tracker.add_racket(0, np.zeros(3))
    tracker.add_shuttle(5, np.array([0.0, 0.0, 0.1]))
    assert tracker.closest is None
    tracker.add_racket(10, np.array([0.0, 0.0, 0.2]))
    assert tracker.closest is not None
    assert tracker.closest.distance == pytest.approx(0.0)
