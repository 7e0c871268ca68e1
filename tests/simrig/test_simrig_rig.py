"""The in-process Rig: a scripted stroke, determinism, bad commands and bad configuration."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from birdie.simrig.config import ArmConfig, RigConfig, ServeConfig, ShuttleConfig
from birdie.simrig.errors import RigCommandError, RigStateError, SimRigConfigError
from birdie.simrig.rig import Rig, ServoCommand
from birdie.simrig.scene import bed_inverse_kinematics
from birdie.simrig.serve import Serve
from birdie.simrig.shuttle import Outcome

PARKED = (0.0, -1.5, 0.0, 0.5, 0.0, 0.0, 0.0)
#: A serve flying away from the robot: lets the arm swing with no shuttle near it.
AWAY = Serve(position=(6.5, 0.0, 1.2), velocity=(5.0, 0.0, 5.0), aim=(0.0, 0.0))


def _swing_command(
    t: float, q_hit: np.ndarray, qd: np.ndarray, t_hit: float, half: float
) -> ServoCommand:
    """Setpoints of a straight joint-space swing through q_hit at t_hit, lasting 2·half [s]."""
    tau = min(max(t - t_hit, -half), half)
    velocity = qd if abs(t - t_hit) <= half else np.zeros_like(qd)
    return ServoCommand(q_hit + qd * tau, velocity)


def test_scripted_stroke_returns_the_shuttle_over_the_net():
    """A lift through the fixed serve's path (IK for the meeting point, a joint swing along the
    string-bed normal, timed by a dry run) hits once, sends the shuttle back over the net into
    the far court, faster than the racket (1.48× for a resting shuttle at e = 0.6; the falling
    shuttle's own speed adds to it) but below 2×."""
    rig = Rig(RigConfig(serve=ServeConfig(mode="fixed")))
    serve = rig.serve_machine.next()
    rig.reset(serve, arm_position=PARKED)
    while rig.truth().shuttle_position[2] > 1.1:
        rig.step(ServoCommand.hold(PARKED))
    t_meet, meet = rig.time - rig.serve_result().launch_time, rig.truth().shuttle_position
    face = np.array([math.cos(math.radians(40)), 0.0, math.sin(math.radians(40))])
    scene = rig.scene
    # The racket hangs head-down, so the site normal (tool plate x) points away from the face.
    q_hit = bed_inverse_kinematics(
        scene, meet, -face, np.array([0.0, -0.25, 0.0, 1.9, 0.0, 0.8, 0.0])
    )
    data = mujoco.MjData(scene.model)
    data.qpos[:] = q_hit
    mujoco.mj_kinematics(scene.model, data)
    mujoco.mj_comPos(scene.model, data)
    jacp = np.zeros((3, 7))
    mujoco.mj_jacSite(scene.model, data, jacp, None, scene.bed_site)
    direction = np.linalg.pinv(jacp) @ face
    speed = min(6.0, 0.95 / np.max(np.abs(direction) / np.array(rig.config.arm.velocity_limit)))
    qd, half = direction * speed, 0.08

    def run(launch: Serve, t_hit: float, duration: float) -> tuple[float, float]:
        rig.reset(launch, arm_position=q_hit - qd * half)
        start, closest = rig.time, (math.inf, 0.0)
        while rig.time - start < duration and not (rig.done and launch is serve):
            rig.step(
                _swing_command(rig.time - start + rig.config.control_period, q_hit, qd, t_hit, half)
            )
            distance = float(np.linalg.norm(rig.racket_state().position - meet))
            closest = min(closest, (distance, rig.time - start))
        return closest

    distance, t_pass = run(AWAY, t_meet, t_meet + 0.3)
    assert distance < 0.05  # the swing passes through the meeting point
    run(serve, 2 * t_meet - t_pass, 8.0)  # shifted by the servo's lag
    result = rig.serve_result()
    assert len(result.hits) == 1
    hit = result.hits[0]
    ratio = np.linalg.norm(hit.velocity_out) / np.linalg.norm(hit.racket_velocity)
    assert 1.3 < ratio < 2.0
    assert result.outcome in (Outcome.RETURNED, Outcome.TARGET)
    assert any(c.over and c.velocity[0] > 0 for c in result.net_crossings)
    assert result.landing.in_court


def _record(seed: int) -> list[tuple]:
    rig = Rig(RigConfig(seed=seed))
    home = np.array(rig.config.arm.home_position)
    records = []
    for _ in range(2):
        rig.reset()
        for k in range(900):
            wave = 0.3 * math.sin(k * 0.01)
            rig.step(ServoCommand(home + np.array([0, wave, 0, -wave, 0, wave, 0]), np.zeros(7)))
            truth = rig.truth()
            records.append(
                (
                    truth.time,
                    *truth.shuttle_position,
                    *truth.racket.position,
                    *rig.observation().torque,
                )
            )
        result = rig.serve_result()
        records.append(
            (
                result.outcome,
                len(result.hits),
                result.serve,
                repr(result.landing),
                repr(result.crossing),
            )
        )
    return records


def test_same_seed_and_commands_give_identical_truth():
    """Two rigs with the same seed and commands produce bit-identical truth; another seed differs."""
    first = _record(11)
    assert first == _record(11)
    assert first != _record(12)


def test_bad_commands_are_rejected_and_never_integrated():
    """Non-finite, out-of-range, mis-shaped commands raise RigCommandError naming the joint,
    and leave time, arm and shuttle exactly as they were."""
    rig = Rig()
    rig.reset()
    home = np.array(rig.config.arm.home_position)
    rig.step(ServoCommand.hold(home))
    before = (rig.time, rig.observation().position.copy(), rig.truth().shuttle_position.copy())
    nan = home.copy()
    nan[2] = np.nan
    far = home.copy()
    far[3] = 3.5
    fast = np.zeros(7)
    fast[6] = 50.0
    cases = [
        (ServoCommand(nan, np.zeros(7)), r"position\[2\] = nan is not finite"),
        (ServoCommand(home, np.full(7, np.inf)), r"velocity\[0\] = inf is not finite"),
        (ServoCommand(far, np.zeros(7)), r"position\[3\] = 3\.5000 rad is outside"),
        (ServoCommand(home, fast), r"velocity\[6\] = 50\.0000 rad/s exceeds"),
        (ServoCommand(home[:6], np.zeros(6)), r"shape \(7,\)"),
        ((home, np.zeros(7), np.zeros(7)), "command must be"),
        (ServoCommand(["a"] * 7, np.zeros(7)), "command must be"),
    ]
    for command, message in cases:
        with pytest.raises(RigCommandError, match=message):
            rig.step(command)
    after = (rig.time, rig.observation().position, rig.truth().shuttle_position)
    assert before[0] == after[0]
    np.testing.assert_array_equal(before[1], after[1])
    np.testing.assert_array_equal(before[2], after[2])


def test_misuse_and_invalid_configuration_fail_with_the_field_named():
    """Stepping before a reset is a RigStateError; bad configuration names its field."""
    with pytest.raises(RigStateError):
        Rig().step(ServoCommand.hold(PARKED))
    bad = [
        (lambda: RigConfig(control_period=-0.002), "control_period"),
        (lambda: RigConfig(control_period=0.0015), "whole multiple"),
        (lambda: ServeConfig(mode="lob"), "mode"),
        (lambda: ShuttleConfig(restitution=1.5), "restitution"),
        (lambda: ShuttleConfig(aero_length=float("nan")), "aero_length"),
        (lambda: ArmConfig(kp=(1.0,) * 6), "kp"),
        (lambda: ArmConfig(home_position=(0, 0, 0, 3.5, 0, 0, 0)), r"home_position\[3\]"),
        (lambda: RigConfig(x_hit=3.5), "x_hit"),
        (lambda: Rig().reset(arm_position=(0.0,) * 6), "arm_position"),
    ]
    for build, message in bad:
        with pytest.raises(SimRigConfigError, match=message):
            build()
