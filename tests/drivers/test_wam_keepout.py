"""Keep-out zones: known poses inside and outside each zone, the lever-arm (Lipschitz) bound
the certificates rest on, and the plan guard's sampled check."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ruckig import InputParameter, Ruckig, Trajectory

from birdie.drivers.wam import kinematics as kin
from birdie.drivers.wam.errors import KeepOutError
from birdie.drivers.wam.keepout import PARTS, KeepOut, KeepOutConfig
from birdie.drivers.wam.limits import JointLimits
from birdie.drivers.wam.plan_guard import PlanGuard

READY = np.array([0.0, 0.6, 0.0, 1.6, 0.0, 0.4, 0.0])


def _clear(keepout: KeepOut, q: np.ndarray) -> float:
    c = keepout.clearance(np.atleast_2d(q))
    return float(min(c.world[0], c.self[0]))


def test_upright_and_ready_poses_are_clear() -> None:
    """The straight-up arm and a ready pose in front of the robot are outside every zone."""
    keepout = KeepOut()
    assert keepout.first_violation(np.zeros((1, 7))) is None
    assert keepout.first_violation(READY[None]) is None
    assert _clear(keepout, READY) > 0.1


def test_racket_into_the_floor_is_found() -> None:
    """Shoulder down 110° with the elbow bent down puts the racket below the floor margin:
    the violation names the floor and a racket part."""
    q = np.array([0.0, 1.9, 0.0, 1.2, 0.0, 0.0, 0.0])
    violation = KeepOut().first_violation(q[None])
    assert violation is not None
    assert violation.zone == "floor"
    assert violation.link.startswith("racket")
    tip_z = kin.link_points(q)[kin.POINT_INDEX["racket_tip"], 2]
    assert tip_z < 0.10 + 0.02


def test_net_zone_when_the_net_is_within_reach() -> None:
    """With the net moved to x = 1.2 m, reaching forward and down into it is a net violation;
    the default net at 3 m is out of reach."""
    q = np.array([0.0, 1.4, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert KeepOut().first_violation(q[None]) is None
    near = KeepOut(KeepOutConfig(net_x=1.2))
    violation = near.first_violation(q[None])
    assert violation is not None and violation.zone == "net"


def test_folding_the_racket_onto_the_upper_arm_is_self_collision() -> None:
    """Elbow fully bent with the wrist folded brings the racket head onto the upper arm or
    the shoulder: a self-collision zone is reported for a racket point."""
    q = np.array([0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0])
    violation = KeepOut().first_violation(q[None])
    assert violation is not None
    assert violation.zone in ("self_upper_arm", "self_shoulder", "base_column")
    assert violation.link.startswith("racket")


def _points_with(**placed: tuple[float, float, float]) -> np.ndarray:
    """Link points (1, 11, 3) far above everything except the ones given by name."""
    points = np.zeros((1, 11, 3))
    points[0, :, 0] = 0.5
    points[0, :, 2] = 5.0
    for name, xyz in placed.items():
        points[0, kin.POINT_INDEX[name]] = xyz
    return points


def test_column_zone_catches_a_segment_through_it() -> None:
    """A forearm whose ends are both outside the base column but which passes through it is
    inside the column zone; raised above the column's top it is clear by its height above
    the top less its radius and margin."""
    cfg = KeepOutConfig(column_margin=0.0)
    keepout = KeepOut(cfg)
    forearm = keepout.zone_clearances(
        _points_with(elbow=(-0.4, 0.0, 0.5), wrist=(0.4, 0.0, 0.5), upper_arm_end=(-0.4, 0.0, 0.5))
    )[2, 0, PARTS.index("forearm")]
    assert forearm == pytest.approx(-cfg.column_radius - cfg.segment_radii[3])
    above = keepout.zone_clearances(
        _points_with(
            elbow=(-0.4, 0.0, cfg.column_top + 0.3), wrist=(0.4, 0.0, cfg.column_top + 0.3)
        )
    )[2, 0, PARTS.index("forearm")]
    assert above == pytest.approx(0.3 - cfg.segment_radii[3])


def test_net_zone_catches_a_segment_across_it() -> None:
    """A racket shaft straddling the net plane below the net's top is inside the net zone
    although both its ends are outside the net's slab."""
    cfg = KeepOutConfig(net_margin=0.0)
    shaft = KeepOut(cfg).zone_clearances(
        _points_with(
            tool_plate=(cfg.net_x - 0.3, 0.0, 1.0), racket_throat=(cfg.net_x + 0.3, 0.0, 1.0)
        )
    )[1, 0, PARTS.index("racket_shaft")]
    assert shaft == pytest.approx(-cfg.net_half_thickness - cfg.segment_radii[5])


def test_lever_arms_bound_point_motion() -> None:
    """For random pairs of configurations, no link point moves further than Σ L_j |Δq_j|,
    the bound every certificate relies on."""
    rng = np.random.default_rng(11)
    lever = KeepOut.lever_arms(kin.RacketGeometry())
    q = rng.uniform(-math.pi, math.pi, size=(2000, 7))
    dq = rng.normal(scale=rng.choice([0.01, 0.1, 1.0], size=(2000, 1)), size=(2000, 7))
    moved = np.linalg.norm(kin.link_points(q + dq) - kin.link_points(q), axis=-1).max(axis=-1)
    assert np.all(moved <= np.abs(dq) @ lever + 1e-12)


def test_certified_radius_is_safe() -> None:
    """Configurations within the certified weighted-L1 radius of a clear pose are all clear."""
    keepout = KeepOut()
    rng = np.random.default_rng(12)
    radius = keepout.certified_radius(READY)
    assert radius > 0.0
    directions = rng.normal(size=(3000, 7))
    directions /= (np.abs(directions) @ keepout.lever)[:, None]
    q = READY + radius * rng.uniform(0.0, 1.0, size=(3000, 1)) * directions
    clearance = keepout.clearance(q)
    assert np.all(clearance.world >= -1e-12)
    assert np.all(clearance.self >= -1e-12)


def _approach(start: np.ndarray, target: np.ndarray) -> Trajectory:
    limits = JointLimits()
    inp = InputParameter(7)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = (
        limits.velocity,
        limits.acceleration,
        limits.jerk,
    )
    inp.current_position, inp.target_position = start.tolist(), target.tolist()
    trajectory = Trajectory(7)
    Ruckig(7, 0.002).calculate(inp, trajectory)
    return trajectory


def _box(trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    bounds = trajectory.position_extrema
    return np.array([b.min for b in bounds]), np.array([b.max for b in bounds])


def _guard() -> PlanGuard:
    return PlanGuard(
        KeepOut(), acceleration_bound=np.array(JointLimits().acceleration), check_interval=0.01
    )


def test_guard_passes_a_clear_move_and_then_uses_its_certificate() -> None:
    """A small clear move passes with one full check; a second nearby move passes through the
    certificate without forward kinematics."""
    guard = _guard()
    first = _approach(READY, READY + 0.01)
    assert guard.check(first, *_box(first)) is None
    assert (guard.full_checks, guard.certificate_hits) == (1, 0)
    second = _approach(READY + 0.01, READY + 0.02)
    assert guard.check(second, *_box(second)) is None
    assert (guard.full_checks, guard.certificate_hits) == (1, 1)


def test_guard_samples_cover_the_whole_trajectory() -> None:
    """A wrist swing whose ends are clear but whose middle dips the racket into the floor
    margin is refused: the sampled check leaves no gap."""
    start = np.array([0.0, 1.4, 0.0, 1.2, 0.0, -1.2, 0.0])
    target = np.array([0.0, 1.4, 0.0, 1.2, 0.0, 1.2, 0.0])
    keepout = KeepOut()
    assert keepout.first_violation(np.stack([start, target])) is None
    trajectory = _approach(start, target)
    path = np.array([trajectory.at_time(t)[0] for t in np.linspace(0.0, trajectory.duration, 400)])
    assert keepout.clearance(path).world.min() < 0.0
    violation = _guard().check(trajectory, *_box(trajectory))
    assert violation is not None and violation.zone == "floor"


def test_guard_ball_search_answers_the_same_from_every_start() -> None:
    """Whether some certificate ball covers a joint box does not depend on the ball the
    search starts from (it goes outwards from the last hit): for boxes around and between
    the balls, from every start, the answer is that of testing every ball."""
    limits = JointLimits()
    inp = InputParameter(7)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = (
        limits.velocity,
        limits.acceleration,
        limits.jerk,
    )
    inp.current_position, inp.target_position = READY.tolist(), (READY + 0.05).tolist()
    inp.target_velocity = [0.4, -0.4, 0.4, 0.4, -0.4, 0.4, 0.4]  # balls along a 0.4 s path
    moving = Trajectory(7)
    Ruckig(7, 0.002).calculate(inp, moving)
    guard = _guard()
    assert guard.check(moving, *_box(moving)) is None
    centres, radii = np.array(guard._centre_lists), np.array(guard._radii_list)
    lever = guard.keepout.lever
    rng = np.random.default_rng(3)
    answers = []
    for _ in range(400):
        middle = centres[rng.integers(len(centres))] + rng.normal(0.0, 0.03, 7)
        half = np.abs(rng.normal(0.0, 0.01, 7))
        low, high = middle - half, middle + half
        reach = np.maximum(np.abs(low - centres), np.abs(high - centres)) @ lever
        if (np.abs(reach - radii) <= 1e-9).any():
            continue  # too close to a ball's edge for a rounding-free reference
        covered = bool(((radii > 0.0) & (reach <= radii)).any())
        answers.append(covered)
        for start in range(len(centres)):
            guard._last_hit = start
            assert guard._ball_covers(low.tolist(), high.tolist()) is covered
    assert 50 < sum(answers) < len(answers) - 50  # both answers are exercised


def test_config_is_validated() -> None:
    """Negative margins, wrong-size radii and a non-positive check interval are refused."""
    with pytest.raises(KeepOutError, match="floor_margin"):
        KeepOutConfig(floor_margin=-0.1)
    with pytest.raises(KeepOutError, match="segment_radii"):
        KeepOutConfig(segment_radii=(0.1,) * 3)
    with pytest.raises(KeepOutError, match="check_interval"):
        PlanGuard(KeepOut(), acceleration_bound=np.ones(7), check_interval=0.0)
