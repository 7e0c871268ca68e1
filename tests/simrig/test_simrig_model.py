"""The MJCF model: DH kinematics, shipped asset, servo with gravity compensation, geometry."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from birdie.bus import frames
from birdie.drivers.wam.kinematics import joint_frames
from birdie.simrig.assets.wam_court import (
    DEFAULT_MJCF_PATH,
    LINK_INERTIALS,
    build_mjcf,
    racket_inertial,
)
from birdie.simrig.config import RigConfig
from birdie.simrig.rig import Rig, ServoCommand
from birdie.simrig.scene import Scene


def _dh(a: float, alpha: float, d: float, theta: float) -> np.ndarray:
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0, sa, ca, d],
            [0, 0, 0, 1],
        ]
    )


def test_tool_plate_matches_standard_dh_table():
    """Frame 7 of the model equals the product of standard DH transforms of PHYSICS.md's table
    (written out here) and the drivers' independent forward kinematics, for random joints."""
    table = [(0, -math.pi / 2, 0), (0, math.pi / 2, 0), (0.045, -math.pi / 2, 0.55), (-0.045, math.pi / 2, 0),
             (0, -math.pi / 2, 0.3), (0, math.pi / 2, 0), (0, 0, 0.06)]  # fmt: skip
    scene = Scene(RigConfig())
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(scene.model.jnt_range[:, 0], scene.model.jnt_range[:, 1])
        scene.data.qpos[:] = q
        scene.refresh_positions()
        position, rotation = scene.tool_plate_pose()
        expected = np.eye(4)
        expected[2, 3] = frames.WAM_BASE_HEIGHT
        for (a, alpha, d), theta in zip(table, q, strict=True):
            expected = expected @ _dh(a, alpha, d, theta)
        np.testing.assert_allclose(position, expected[:3, 3], atol=1e-12)
        np.testing.assert_allclose(rotation, expected[:3, :3], atol=1e-12)
        drivers = joint_frames(q, (0.0, 0.0, frames.WAM_BASE_HEIGHT))[7]
        np.testing.assert_allclose(drivers, expected, atol=1e-12)
        scene.refresh()
        racket = scene.racket_state()
        np.testing.assert_allclose(
            racket.position, position + frames.RACKET_BED_OFFSET * rotation[:, 2], atol=1e-12
        )
        np.testing.assert_allclose(racket.normal, rotation[:, 0], atol=1e-12)


def test_shipped_mjcf_is_current_and_masses_are_barretts():
    """wam_court.xml is the generator's output for the default config; link masses are
    Barrett's, the racket ≈ 85 g, and the joint ranges are PHYSICS.md's."""
    assert DEFAULT_MJCF_PATH.read_text(encoding="utf-8") == build_mjcf(RigConfig())
    model = mujoco.MjModel.from_xml_path(str(DEFAULT_MJCF_PATH))
    scene = Scene(RigConfig())
    for i, (mass, _, _) in enumerate(LINK_INERTIALS):
        assert (
            scene.model.body_mass[
                mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"link{i + 1}")
            ]
            == mass
        )
    assert racket_inertial()[0] == pytest.approx(0.085)
    np.testing.assert_allclose(np.degrees(scene.model.jnt_range[3]), (-50.0, 180.0))
    np.testing.assert_allclose(np.degrees(scene.model.jnt_range[4]), (-273.0, 71.0))


def test_servo_holds_against_gravity_and_tracks_with_libbarrett_gains():
    """Holding a pose keeps it (gravity compensation is exact) and the torque reading is the
    gravity torque g(q) of MuJoCo's inverse dynamics; a small step in one joint settles."""
    rig = Rig()
    pose = np.array([0.3, 0.8, -0.4, 1.2, 0.5, -0.6, 0.2])
    rig.reset(arm_position=pose)
    hold = ServoCommand.hold(pose)
    for _ in range(250):
        observation = rig.step(hold)
    np.testing.assert_allclose(observation.position, pose, atol=1e-9)
    model, data = rig.scene.model, mujoco.MjData(rig.scene.model)
    data.qpos[:] = pose
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(observation.torque, data.qfrc_bias, atol=1e-6)  # = g(q) at rest
    assert abs(observation.torque[1]) > 1.0
    target = pose.copy()
    target[3] += 0.02
    for _ in range(500):
        observation = rig.step(ServoCommand.hold(target))
    assert observation.position[3] == pytest.approx(target[3], abs=1e-4)


def test_occluders_follow_the_links():
    """The racket-head capsule is centred on the string bed along the shaft; every capsule
    has a positive radius and finite ends."""
    rig = Rig()
    rig.reset()
    capsules = rig.occluders()
    racket = rig.racket_state()
    head = capsules[-1]
    np.testing.assert_allclose((head.p0 + head.p1) / 2, racket.position, atol=1e-12)
    axis = (head.p1 - head.p0) / np.linalg.norm(head.p1 - head.p0)
    np.testing.assert_allclose(axis, racket.rotation[:, 2], atol=1e-12)
    assert head.radius == frames.RACKET_HEAD_SEMI_Y
    assert all(
        c.radius > 0 and np.isfinite(c.p0).all() and np.isfinite(c.p1).all() for c in capsules
    )


def test_racket_impulse_response_matches_finite_momentum_change():
    """An impulse J at a racket point changes that point's velocity by K·J, with K = J_c M⁻¹ J_cᵀ
    from contact_response, and the joint velocities by M⁻¹ J_cᵀ J (checked with M from mj_fullM)."""
    rig = Rig()
    rig.reset()
    scene = rig.scene
    scene.data.qvel[:] = np.linspace(-0.5, 0.5, 7)
    scene.refresh()
    point = rig.racket_state().position + np.array([0.0, 0.03, 0.05])
    velocity, compliance = scene.contact_response(point)
    qvel = scene.data.qvel.copy()
    impulse = np.array([0.02, -0.01, 0.05])
    scene.apply_impulse(point, impulse)
    mass = np.zeros((7, 7))
    mujoco.mj_fullM(scene.model, scene.data, mass)
    jacp = np.zeros((3, 7))
    mujoco.mj_jac(scene.model, scene.data, jacp, None, point, scene.racket_body)
    np.testing.assert_allclose(
        scene.data.qvel - qvel, np.linalg.solve(mass, jacp.T @ impulse), rtol=1e-9, atol=1e-12
    )
    np.testing.assert_allclose(
        jacp @ scene.data.qvel - velocity, compliance @ impulse, rtol=1e-9, atol=1e-12
    )
    np.testing.assert_allclose(velocity, jacp @ qvel, atol=1e-12)


def test_euler_arm_matches_rk4_during_a_fast_swing():
    """A 0.6 s shoulder–elbow–wrist swing (bed speeds near 3 m/s) under the default
    semi-implicit Euler stays within 4 mm of the same swing integrated by MuJoCo's RK4 at the
    string bed (measured 2.5 mm), implicitfast within 2 mm (measured 1.3 mm)."""
    home = np.array(RigConfig().arm.home_position)
    shape = np.array([0.0, 0.25, 0.0, -0.35, 0.0, 0.5, 0.0])
    omega = 2 * math.pi * 1.5

    def bed_path(integrator: str) -> np.ndarray:
        rig = Rig(RigConfig(integrator=integrator))
        rig.reset(arm_position=home)
        path = []
        for k in range(300):
            t = (k + 1) * rig.config.control_period
            rig.step(
                ServoCommand(
                    home + shape * math.sin(omega * t), shape * omega * math.cos(omega * t)
                )
            )
            path.append(rig.racket_state().position)
        return np.array(path)

    reference = bed_path("RK4")
    assert np.abs(np.diff(reference, axis=0)).max() / 0.002 > 2.0  # a real swing: > 2 m/s
    for integrator, bound in (("Euler", 4e-3), ("implicitfast", 2e-3)):
        assert np.linalg.norm(bed_path(integrator) - reference, axis=1).max() < bound


def test_servo_torque_is_clamped_before_gravity_compensation():
    """A large position error saturates each joint's PD torque at its limit; the reading is
    that limit plus the gravity torque, as libbarrett clamps its PD output before adding g(q)."""
    rig = Rig()
    pose = np.array(rig.config.arm.home_position)
    rig.reset(arm_position=pose)
    target = pose + np.array([0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 1.0])
    observation = rig.step(ServoCommand.hold(target))
    model, data = rig.scene.model, mujoco.MjData(rig.scene.model)
    data.qpos[:] = observation.position
    mujoco.mj_forward(model, data)
    pd = observation.torque - data.qfrc_gravcomp  # g(q) at the tick's end, 1 ms after the reading
    np.testing.assert_allclose(pd, rig.config.arm.torque_limit, atol=2e-3)
