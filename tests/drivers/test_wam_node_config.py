"""The WAM driver node's settings: parameters and flags, each invalid one named."""

from __future__ import annotations

import argparse

import pytest

from birdie.bus.schemas.birdie_pb2 import JointCommand
from birdie.drivers.wam.command_intake import command_target
from birdie.drivers.wam.node import add_arguments
from birdie.drivers.wam.node_config import WamConfigError, WamNodeConfig, config_from_args
from birdie.drivers.wam.states import StateMachineError


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(list(argv))


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"backend": "ur5"}, "backend"),
        ({"backend": "barrett", "lockstep": True}, "lockstep"),
        ({"participant": "bad name"}, "participant"),
        ({"rate_hz": 0}, "rate_hz"),
        ({"watchdog_timeout_s": 0.001}, "watchdog_timeout_s"),
        ({"limits_scale": 1.5}, "limits_scale"),
        ({"realtime_priority": 120}, "realtime_priority"),
        ({"tracking_error_cycles": 0}, "tracking_error_cycles"),
        ({"queue_size": 0}, "queue_size"),
        ({"max_command_age_s": float("nan")}, "max_command_age_s"),
        ({"rate": 500}, "unknown wam parameter"),
        ({"clock": "gps"}, "clock"),
        ({"lockstep_state_timeout_s": 0}, "lockstep_state_timeout_s"),
        ({"backend": "barrett", "clock": "sim"}, "clock"),
    ],
)
def test_invalid_parameters_name_the_field(params: dict, field: str) -> None:
    """Each invalid parameter is refused with a message naming it."""
    with pytest.raises(WamConfigError, match=field):
        WamNodeConfig.from_params(params)


def test_invalid_home_pose_is_refused_at_construction() -> None:
    """A home pose of the wrong size or outside the limits fails when the settings are made."""
    with pytest.raises(StateMachineError, match="home_position"):
        WamNodeConfig(home_position=(0.0,) * 6)
    with pytest.raises(StateMachineError, match="outside the joint limits"):
        WamNodeConfig(home_position=(3.0,) * 7)


def test_auto_clock_is_the_rigs_for_the_rig_and_wall_for_the_barrett_arm() -> None:
    """clock "auto" resolves to "sim" with the rig backend and "wall" with the Barrett one."""
    assert WamNodeConfig().clock == "sim"
    assert WamNodeConfig(backend="barrett").clock == "wall"


def test_flags_override_parameters_and_build_the_filter() -> None:
    """Flags win over parameters; the filter's config carries the rate, ages and scaled limits."""
    args = parse("--lockstep", "--home", "0,0,0,1.5,0,0,0", "--limits-scale", "0.5")
    config = config_from_args(args, {"lockstep": False, "rate_hz": 250.0, "limits_scale": 1.0})
    assert config.lockstep and config.home_position == (0, 0, 0, 1.5, 0, 0, 0)
    safety = config.safety()
    assert safety.dt == pytest.approx(0.004)
    assert safety.limits.velocity[0] == pytest.approx(1.0)
    assert safety.watchdog_timeout == config.watchdog_timeout_s
    with pytest.raises(WamConfigError, match="--home"):
        config_from_args(parse("--home", "0,a"), {})


def test_command_target_keeps_an_absent_acceleration_absent() -> None:
    """A JointCommand becomes a JointTarget with its stamp and seq; no acceleration → None."""
    message = JointCommand(stamp_ns=5, seq=7, position=[0.1] * 7, velocity=[0.2] * 7)
    target = command_target(message)
    assert target.stamp_ns == 5 and target.seq == 7 and target.acceleration is None
    assert target.position.tolist() == [0.1] * 7
    message.acceleration.extend([0.3] * 7)
    assert command_target(message).acceleration.tolist() == [0.3] * 7
