"""The serve machine: crossings inside the configured area, steep descent, seeding, fixed mode."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from birdie.simrig.config import RigConfig, ServeConfig, SystemNoise
from birdie.simrig.errors import SimRigConfigError
from birdie.simrig.rig import Rig, ServoCommand
from birdie.simrig.serve import ServeMachine

PARKED = (0.0, -1.5, 0.0, 0.5, 0.0, 0.0, 0.0)


def _crossing(rig: Rig, serve=None):
    rig.reset(serve, arm_position=PARKED)
    hold = ServoCommand.hold(PARKED)
    while rig.serve_result().crossing is None and not rig.done:
        rig.step(hold)
    return rig.serve_result()


def test_random_serves_cross_inside_the_area_and_descend_steeply():
    """Random serves cross x = x_hit inside the 1 m × 1 m area around (0, 1.5), spread over
    most of it, within 5 mm of their aim, descending at more than 60° near terminal speed."""
    rig = Rig(RigConfig(seed=3))
    points, angles, speeds, errors = [], [], [], []
    for _ in range(12):
        result = _crossing(rig)
        crossing = result.crossing
        assert crossing is not None and crossing.position[0] == pytest.approx(rig.config.x_hit)
        points.append(crossing.position[1:])
        errors.append(float(np.linalg.norm(crossing.position[1:] - np.array(result.serve.aim))))
        v = crossing.velocity
        angles.append(math.degrees(math.atan2(-v[2], math.hypot(v[0], v[1]))))
        speeds.append(float(np.linalg.norm(v)))
    points = np.array(points)
    assert np.all(np.abs(points[:, 0]) <= 0.5 + 0.005) and np.all(
        np.abs(points[:, 1] - 1.5) <= 0.5 + 0.005
    )
    assert np.ptp(points[:, 0]) > 0.5 and np.ptp(points[:, 1]) > 0.5
    assert max(errors) < 0.005
    assert min(angles) > 60.0
    terminal = math.sqrt(rig.config.gravity * rig.config.shuttle.aero_length)
    assert all(0.8 * terminal < s < 1.05 * terminal for s in speeds)


def test_serves_are_seeded_and_fixed_mode_repeats():
    """The same seed gives the same serves, another seed others; fixed mode serves one trajectory."""

    def machine(seed: int, mode: str = "random") -> ServeMachine:
        return ServeMachine(
            ServeConfig(mode=mode),
            x_hit=0.7,
            gravity=9.81,
            aero_length=4.96,
            step=0.002,
            rng=np.random.default_rng(seed),
        )

    a, b, c = machine(5), machine(5), machine(6)
    first = [a.next() for _ in range(4)]
    assert first == [b.next() for _ in range(4)]
    assert first != [c.next() for _ in range(4)]
    fixed = machine(5, "fixed")
    serves = {fixed.next() for _ in range(3)}
    assert len(serves) == 1 and next(iter(serves)).aim == (0.0, 1.5)


def test_unreachable_area_fails_at_start():
    """A launch speed too low to reach the crossing area is rejected naming the field."""
    with pytest.raises(SimRigConfigError, match="launch_speed"):
        Rig(RigConfig(serve=ServeConfig(launch_speed=6.0)))


def test_system_noise_varies_each_shuttle_within_its_ranges_and_keeps_the_aims():
    """With the unobservable noise on, every serve keeps the aim the noiseless machine gives
    (the noise has its own generator), its launch speed lies within ±2 % and its angles
    within ±0.5° of the aimed launch, and each shuttle gets L within ±3 % and e within ±0.05."""
    plain = Rig(RigConfig(seed=11))
    noisy = Rig(RigConfig(seed=11, noise=SystemNoise.unobservable()))
    lengths, restitutions = [], []
    for _ in range(40):
        a, b = plain.serve_machine.next(), noisy.serve_machine.next()
        assert a.aim == b.aim and a.aero_length is None and a.restitution is None
        va, vb = np.array(a.velocity), np.array(b.velocity)
        assert abs(np.linalg.norm(vb) / np.linalg.norm(va) - 1.0) <= 0.02 + 1e-12
        angle = math.degrees(math.acos(va @ vb / np.linalg.norm(va) / np.linalg.norm(vb)))
        assert angle <= 0.5 * math.sqrt(2.0) + 1e-9
        lengths.append(b.aero_length / plain.config.shuttle.aero_length)
        restitutions.append(b.restitution - plain.config.shuttle.restitution)
    assert 0.97 <= min(lengths) < 0.99 and 1.01 < max(lengths) <= 1.03
    assert -0.05 <= min(restitutions) < -0.02 and 0.02 < max(restitutions) <= 0.05


def test_a_shuttle_flies_with_its_own_drag_length():
    """A serve that carries a shorter drag length crosses the plane lower and later than the
    same launch with the rig's L (the flight uses the serve's value, not the config's)."""
    rig = Rig(RigConfig(seed=0))
    serve = rig.serve_machine.aim(0.0, 1.5)
    nominal = _crossing(rig, serve).crossing
    short = dataclasses.replace(serve, aero_length=0.97 * rig.config.shuttle.aero_length)
    draggy = _crossing(rig, short).crossing
    assert draggy is not None and nominal is not None
    assert draggy.position[2] < nominal.position[2] - 0.02


@pytest.mark.parametrize("field", ["launch_speed_rel", "aero_length_rel", "restitution_abs"])
def test_system_noise_out_of_range_is_refused_naming_the_field(field):
    """A noise amplitude outside its range is a configuration error naming the field."""
    with pytest.raises(SimRigConfigError, match=field):
        SystemNoise(**{field: 0.9})
