"""Shuttle flight, string-bed sweep and impulse law, net and floor, against independent answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from birdie.simrig.config import RigConfig
from birdie.simrig.rig import Rig, ServoCommand
from birdie.simrig.serve import Serve
from birdie.simrig.shuttle import Outcome, ShuttleFlight
from birdie.simrig.string_bed import string_bed_impulse, sweep_string_bed

#: An arm pose that keeps the racket far from every test flight (folded back and down).
PARKED = (0.0, -1.5, 0.0, 0.5, 0.0, 0.0, 0.0)

G = 9.81
L = 4.96


def _fly(rig: Rig, serve: Serve, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, shuttle positions and velocities at every tick of a flight with the arm parked."""
    rig.reset(serve, arm_position=PARKED)
    hold = ServoCommand.hold(PARKED)
    times, positions, velocities = [], [], []
    start = rig.time
    while rig.time - start < duration - 1e-9:
        rig.step(hold)
        truth = rig.truth()
        times.append(truth.time - start)
        positions.append(truth.shuttle_position)
        velocities.append(truth.shuttle_velocity)
    return np.array(times), np.array(positions), np.array(velocities)


def test_terminal_velocity_matches_sqrt_gl():
    """A shuttle dropped from rest and one thrown sideways both settle at √(gL) within 3 %."""
    rig = Rig()
    terminal = math.sqrt(G * L)
    for velocity in ((0.0, 0.0, 0.0), (25.0, 5.0, 10.0)):
        serve = Serve(position=(5.0, 0.0, 80.0), velocity=velocity, aim=(0.0, 0.0))
        _, _, velocities = _fly(rig, serve, 4.5)
        speed = float(np.linalg.norm(velocities[-1]))
        assert abs(speed - terminal) / terminal < 0.03
        assert abs(speed - terminal) / terminal < 0.002  # and in fact much closer
        assert velocities[-1][2] < 0 and abs(velocities[-1][0]) < 0.05


def test_flight_matches_independent_integration():
    """A contact-free 1.5 s flight stays within 1 cm of scipy's DOP853 solution of the same ODE."""

    def ode(_t: float, y: np.ndarray) -> np.ndarray:
        v = y[3:]
        return np.concatenate([v, -np.linalg.norm(v) * v / L - np.array([0.0, 0.0, G])])

    rig = Rig()
    serve = Serve(position=(6.0, 0.5, 1.5), velocity=(-14.0, -2.0, 16.0), aim=(0.0, 0.0))
    times, positions, _ = _fly(rig, serve, 1.5)
    reference = solve_ivp(
        ode,
        (0.0, 1.5),
        [*serve.position, *serve.velocity],
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
        t_eval=times,
    )
    error = np.linalg.norm(positions - reference.y[:3].T, axis=1)
    assert positions[:, 2].min() > 0.5  # really contact-free
    assert error.max() < 0.01
    assert error.max() < 1e-5  # RK4 at 2 ms is far inside the bound


def _bed(centre: tuple[float, float, float], rotation: np.ndarray) -> tuple[float, ...]:
    return (*centre, *rotation.ravel().tolist())


def test_sweep_catches_fast_shuttle_and_rejects_misses():
    """At 80 m/s relative speed a shuttle crossing the head in one tick is caught on either face,
    at the right fraction; one passing outside the ellipse or moving away is not."""
    identity = np.eye(3)
    bed = _bed((0.0, 0.0, 0.0), identity)
    radius = 0.03
    # Moving along −x from +x at 80 m/s over 2 ms: from x = 0.1 to x = −0.06.
    hit = sweep_string_bed((0.1, 0.02, 0.05), (-0.06, 0.02, 0.05), bed, bed, radius, 0.10, 0.115)
    assert hit is not None and hit.side == 1.0
    assert hit.fraction == pytest.approx((0.1 - radius) / 0.16)
    back = sweep_string_bed((-0.1, 0.0, 0.0), (0.06, 0.0, 0.0), bed, bed, radius, 0.10, 0.115)
    assert back is not None and back.side == -1.0
    assert (
        sweep_string_bed((0.1, 0.09, 0.1), (-0.06, 0.09, 0.1), bed, bed, radius, 0.10, 0.115)
        is None
    )
    assert (
        sweep_string_bed((0.05, 0.0, 0.0), (0.2, 0.0, 0.0), bed, bed, radius, 0.10, 0.115) is None
    )
    # The racket sweeping onto a resting shuttle: bed moves +x by 0.1 m in the tick.
    moved = _bed((0.1, 0.0, 0.0), identity)
    caught = sweep_string_bed((0.08, 0.0, 0.0), (0.08, 0.0, 0.0), bed, moved, radius, 0.10, 0.115)
    assert caught is not None and caught.fraction == pytest.approx(0.5)


def test_impulse_law_closed_forms():
    """Head-on: v_out = V + (1+e)(V − v_in)/(1 + m k) for a racket of compliance k; a
    separating pair gets no impulse; friction never reverses the sliding velocity."""
    normal = np.array([1.0, 0.0, 0.0])
    k = 1.0 / 0.2  # a 0.2 kg effective racket mass
    compliance = k * np.eye(3)
    mass, e = 0.005, 0.35
    result = string_bed_impulse(
        np.array([-7.0, 0, 0]), np.array([8.0, 0, 0]), normal, compliance, mass, e, 0.3
    )
    assert result is not None
    expected = -7.0 + (1 + e) * 15.0 / (1 + mass * k)
    assert result.velocity[0] == pytest.approx(expected)
    resting = string_bed_impulse(
        np.zeros(3), np.array([8.0, 0, 0]), normal, compliance, mass, e, 0.3
    )
    assert resting.velocity[0] / 8.0 == pytest.approx((1 + e) / (1 + mass * k))
    assert 1.1 < resting.velocity[0] / 8.0 < 1.5  # the range of return speeds
    assert (
        string_bed_impulse(
            np.array([9.0, 0, 0]), np.array([8.0, 0, 0]), normal, compliance, mass, e, 0.3
        )
        is None
    )
    sliding = string_bed_impulse(
        np.array([-1.0, 0, -6.0]), np.zeros(3), normal, compliance, mass, e, 10.0
    )
    # Sticking: sliding stops relative to the racket, whose point recoils by k·j_t.
    assert sliding.velocity[2] == pytest.approx(-6.0 * mass * k / (1 + mass * k))
    assert sliding.velocity[2] < 0.0


class _FarRacket:
    """A string bed 10 m behind the robot: never in the way."""

    def bed_pose(self) -> tuple[float, ...]:
        return (-10.0, 0.0, 1.0, *np.eye(3).ravel().tolist())

    def contact_response(self, point):
        raise AssertionError("a far racket is never hit")

    def apply_impulse(self, point, impulse):
        raise AssertionError("a far racket is never hit")


def test_net_catches_low_shuttle_and_floor_ends_flight():
    """A shuttle sent into the net drops at its foot with a caught crossing; one sent over
    lands beyond it; both flights end at z = 0 with an outcome of missed (no hit)."""
    config = RigConfig()
    low = ShuttleFlight(
        config,
        time=0.0,
        position=(1.0, 0.0, 1.2),
        velocity=(12.0, 0.0, 0.5),
        shoulder=(0, 0, 1),
        reach=1.6,
    )
    high = ShuttleFlight(
        config,
        time=0.0,
        position=(1.0, 0.0, 1.2),
        velocity=(12.0, 0.0, 8.0),
        shoulder=(0, 0, 1),
        reach=1.6,
    )
    for flight in (low, high):
        for _ in range(3000):
            flight.advance(_FarRacket())
        assert not flight.active and flight.landing is not None
        assert flight.landing.position[2] == 0.0 and flight.outcome is Outcome.MISSED
    assert low.net_crossings[0].caught and not low.net_crossings[0].over
    assert low.landing.position[0] == pytest.approx(config.net_x - config.shuttle.radius)
    assert high.net_crossings[0].over and not high.net_crossings[0].caught
    assert high.landing.position[0] > config.net_x


@pytest.mark.parametrize("face", [1.0, -1.0])
def test_fast_shuttles_never_tunnel_through_the_strings(face: float):
    """Shuttles fired at the resting string bed at 10–60 m/s, on either face, are all hit once
    and leave on the side they came from, along the normal at the speed of a collision with
    restitution e against the racket's effective mass 1/(nᵀKn) at the contact point."""
    rig = Rig()
    rig.reset()
    bed = rig.racket_state()
    normal = face * bed.normal
    for speed in (10.0, 30.0, 60.0):
        start = bed.position + 0.5 * normal
        serve = Serve(position=tuple(start), velocity=tuple(-speed * normal), aim=(0.0, 0.0))
        rig.reset(serve)
        hold = ServoCommand.hold(rig.config.arm.home_position)
        for _ in range(100):
            rig.step(hold)
        result = rig.serve_result()
        final = rig.truth().shuttle_position
        assert float((final - bed.position) @ normal) > 0.0
        assert len(result.hits) == 1
        hit = result.hits[0]
        np.testing.assert_allclose(hit.normal, normal, atol=1e-9)
        away = float(hit.velocity_out @ normal)
        incoming = float(-hit.velocity_in @ normal)
        rig.reset(arm_position=rig.config.arm.home_position)
        _, compliance = rig.scene.contact_response(
            hit.position - rig.config.shuttle.radius * normal
        )
        mass_ratio = rig.config.shuttle.mass * float(normal @ compliance @ normal)
        expected = incoming * ((1 + rig.config.shuttle.restitution) / (1 + mass_ratio) - 1)
        assert away == pytest.approx(expected, rel=0.02)
        assert away < rig.config.shuttle.restitution * incoming


def test_shuttle_state_between_ticks_interpolates_the_flight():
    """The state extrapolated half a tick ahead lies within 1 µm of the midpoint of the true
    flight (the mean of the two ticks, corrected by their velocities as cubic Hermite)."""
    rig = Rig()
    serve = Serve(position=(5.0, 0.0, 2.0), velocity=(-12.0, 1.0, 9.0), aim=(0.0, 0.0))
    rig.reset(serve, arm_position=PARKED)
    hold = ServoCommand.hold(PARKED)
    rig.step(hold)
    before = rig.shuttle_state()
    middle = rig.shuttle_state(at=before.time + 0.001)
    rig.step(hold)
    after = rig.shuttle_state()
    h = after.time - before.time
    hermite = (before.position + after.position) / 2 + h / 8 * (before.velocity - after.velocity)
    np.testing.assert_allclose(middle.position, hermite, atol=1e-6)
    with pytest.raises(ValueError, match="`at`"):
        rig.shuttle_state(at=after.time + 0.01)
