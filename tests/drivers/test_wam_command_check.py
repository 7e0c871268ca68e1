"""The command checks' fast range test gives the per-joint rule's answers: a target near its
limits is accepted exactly when every joint's position is in range and its velocity, with the
speed its acceleration adds before it can brake, and its acceleration are within the limits."""

from __future__ import annotations

import numpy as np

from birdie.drivers.wam.command_check import CommandCheck
from birdie.drivers.wam.errors import CommandRejected
from birdie.drivers.wam.limits import JointLimits
from birdie.drivers.wam.safety import JointTarget

LIMITS = JointLimits()
LIM = LIMITS.arrays()


def _first_bad_joint(p: np.ndarray, v: np.ndarray, a: np.ndarray) -> int | None:
    """The rule, joint by joint: the first joint that breaks it, or None."""
    for j in range(7):
        if not LIM.position_min[j] <= p[j] <= LIM.position_max[j]:
            return j
        lift = a[j] * a[j] * (0.5 / LIM.jerk[j]) if v[j] * a[j] >= 0.0 else 0.0
        if abs(v[j]) + lift > LIM.velocity[j] or abs(a[j]) > LIM.acceleration[j]:
            return j
    return None


def test_targets_near_the_limits_get_the_per_joint_rules_answer() -> None:
    """Random targets with positions at the range ends, speeds of 70–105 % of the limit and
    accelerations up to 110 % of the limit: accepted or refused ("out_of_range", naming the
    first joint that breaks the rule) as the rule says, and accepted ones come back as the
    command's own numbers."""
    check = CommandCheck(
        LIMITS, max_age=0.05, future_tolerance=0.005, guard=None, check_brake=False
    )
    rng = np.random.default_rng(5)
    accepted = refused = 0
    for seq in range(6000):
        edge = np.where(rng.random(7) < 0.5, LIM.position_min, LIM.position_max)
        p = np.where(rng.random(7) < 0.1, edge + rng.normal(0.0, 1e-3, 7), rng.uniform(-1, 1, 7))
        p = np.clip(p, LIM.position_min - 0.01, LIM.position_max + 0.01)
        v = rng.choice([-1.0, 1.0], 7) * rng.uniform(0.0, 1.05, 7) ** 0.3 * LIM.velocity
        a = rng.uniform(-1.1, 1.1, 7) ** 3 * LIM.acceleration
        if rng.random() < 0.2:  # a joint exactly at the limit of the rule
            j = rng.integers(7)
            a[j] = np.sign(v[j]) * rng.uniform(0.0, 1.0) * LIM.acceleration[j]
            v[j] = np.sign(v[j]) * (LIM.velocity[j] - a[j] * a[j] * (0.5 / LIM.jerk[j]))
        bad = _first_bad_joint(p, v, a)
        command = JointTarget(p, v, 1_000_000, seq, a if seq % 7 else None)
        if seq % 7 == 0:
            a = np.zeros(7)
            bad = _first_bad_joint(p, v, a)
        try:
            got = check.validated(command, 1_000_000, False)
        except CommandRejected as rejected:
            assert rejected.reason == "out_of_range"
            assert str(rejected).startswith(f"out_of_range: joint {bad} ")
            refused += 1
        else:
            assert bad is None
            assert got == (p.tolist(), v.tolist(), a.tolist())
            accepted += 1
    assert accepted > 500 and refused > 500


def test_other_number_types_get_the_same_answer_as_float_arrays() -> None:
    """Lists, tuples and float32 or integer arrays are read as the same 7 floats as a float64
    array; a (1, 7) array, 8 numbers or text are refused as "wrong_size"."""
    check = CommandCheck(
        LIMITS, max_age=0.05, future_tolerance=0.005, guard=None, check_brake=False
    )
    p = np.array([0.0, 0.5, 0.0, 1.0, 0.0, 0.5, 0.0])
    v = np.full(7, 0.25)
    for seq, (position, velocity) in enumerate(
        [(p.tolist(), tuple(v)), (p.astype(np.float32), v), (p.astype(int), v.astype(np.float32))]
    ):
        got = check.validated(JointTarget(position, velocity, 0, seq), 0, False)
        assert got == (
            np.asarray(position, dtype=float).tolist(),
            np.asarray(velocity, dtype=float).tolist(),
            [0.0] * 7,
        )
    for seq, (position, velocity, acceleration) in enumerate(
        [(p[None], v, None), (p, np.zeros(8), None), (p, v, ["a"] * 7)], start=10
    ):
        try:
            check.validated(JointTarget(position, velocity, 0, seq, acceleration), 0, False)
        except CommandRejected as rejected:
            assert rejected.reason == "wrong_size"
        else:
            raise AssertionError(f"{position!r}, {velocity!r}, {acceleration!r} accepted")
