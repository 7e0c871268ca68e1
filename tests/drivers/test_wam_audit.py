"""``birdie audit``: clean logs pass, and logs built to break one rule fail on that rule's row.

The logs are written with the recorder's own MCAP sink (:class:`birdie.bus.record.McapSink`)
from trajectories integrated here with piecewise-constant jerk (so every bound they are
meant to keep, they keep exactly). The audit's forward kinematics and zone distances are
checked against the DH model and against dense sampling of each segment.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from birdie.bus import codec, keys
from birdie.bus.joint_states import to_joint_states
from birdie.bus.record import McapSink, RecordConfig
from birdie.bus.schemas.birdie_pb2 import JointCommand, WamLimits
from birdie.drivers.wam import kinematics as kin
from birdie.drivers.wam.audit import report
from birdie.drivers.wam.audit.fk import UrdfArm
from birdie.drivers.wam.audit.zones import ZONES, Zones
from birdie.drivers.wam.keepout import KeepOut
from birdie.drivers.wam.limits_message import keepout_json, limits_message
from birdie.drivers.wam.node_config import WamNodeConfig
from birdie.drivers.wam.states import DEFAULT_HOME

DT = 0.002
PERIOD_NS = 2_000_000
CONFIG = WamNodeConfig(backend="kinematic")


@dataclass
class Stream:
    """A sent trajectory (n, 7) with the stamps, cycle numbers and publisher sequence."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    stamps: np.ndarray
    seq: np.ndarray
    sequence: np.ndarray
    command_stamps: np.ndarray
    drop: set[int] = field(default_factory=set)


def stream(jerk1: np.ndarray, v0: float = 0.0, commands_until: int | None = None) -> Stream:
    """Joint 1 integrated exactly from v0 under the per-cycle jerk ``jerk1`` (n,) [rad/s³];
    the other joints held at home. Commands every cycle up to ``commands_until``."""
    n = len(jerk1)
    q = np.tile(np.array(DEFAULT_HOME), (n, 1))
    qd, qdd = np.zeros((n, 7)), np.zeros((n, 7))
    p, v, a = DEFAULT_HOME[0], v0, 0.0
    for k in range(n):
        q[k, 0], qd[k, 0], qdd[k, 0] = p, v, a
        j = jerk1[k]
        p += v * DT + a * DT**2 / 2 + j * DT**3 / 6
        v += a * DT + j * DT**2 / 2
        a += j * DT
    stamps = np.arange(n, dtype=np.int64) * PERIOD_NS
    until = n if commands_until is None else commands_until
    return Stream(q, qd, qdd, stamps, np.arange(n), np.arange(n), stamps[:until].copy())


def brake(n: int, start: int, v0: float, a_max: float = 5.0, j_max: float = 100.0) -> np.ndarray:
    """Per-cycle jerk that stops joint 1 from v0 > 0 beginning at cycle ``start``."""
    jerk = np.zeros(n)
    ramp = round(a_max / j_max / DT)
    hold = round((v0 - a_max**2 / j_max) / a_max / DT)
    jerk[start : start + ramp] = -j_max
    jerk[start + ramp + hold : start + 2 * ramp + hold] = j_max
    return jerk


def write_log(path: Path, s: Stream, *, limits: WamLimits | None = None) -> Path:
    sink = McapSink(RecordConfig(output=path))
    enc = codec.encoding_for(JointCommand)
    if limits is not None:
        sink.write(keys.WAM_LIMITS, codec.encoding_for(WamLimits), limits.SerializeToString(),
                   0, codec.Stamp(0, 0))  # fmt: skip
    for k in range(len(s.stamps)):
        t = int(s.stamps[k])
        if k < len(s.command_stamps):
            cmd = JointCommand(stamp_ns=int(s.command_stamps[k]), seq=k,
                               position=s.q[k].tolist(), velocity=s.qd[k].tolist())  # fmt: skip
            sink.write(keys.WAM_COMMAND, enc, cmd.SerializeToString(), t, codec.Stamp(t, k))
        state = to_joint_states(t, s.q[k], s.qd[k], np.zeros(7))
        sink.write(keys.WAM_STATE, codec.encoding_for(type(state)), state.SerializeToString(),
                   t, codec.Stamp(t, k))  # fmt: skip
        if k in s.drop:
            continue
        sent = JointCommand(stamp_ns=t, seq=int(s.seq[k]), position=s.q[k].tolist(),
                            velocity=s.qd[k].tolist(), acceleration=s.qdd[k].tolist())  # fmt: skip
        seq = int(s.sequence[k])
        sink.write(keys.WAM_SENT, enc, sent.SerializeToString(), t, codec.Stamp(t, seq))
    sink.close()
    return path


def recorded_limits() -> WamLimits:
    return limits_message(CONFIG, "wam", 0)


def failed(path: Path) -> set[str]:
    return {c.name for c in report.audit(path).checks if c.passed is False}


def row(path: Path, name: str) -> report.Check:
    return next(c for c in report.audit(path).checks if c.name == name)


def moving_clean(n: int = 1000) -> Stream:
    """0.5 rad/s on joint 1, braked well inside the limits; commands throughout."""
    return stream(brake(n, 300, 0.5), v0=0.5)


def test_a_clean_log_passes(tmp_path: Path) -> None:
    """A jerk-limited motion inside every limit, zone and pacing rule passes every check
    (and the watchdog's is judged on a prompt stop after the commands end)."""
    s = stream(brake(1000, 520, 0.5), v0=0.5, commands_until=500)
    audited = report.audit(write_log(tmp_path / "clean.mcap", s, limits=recorded_limits()))
    assert audited.verdict == "pass", audited.table()
    assert all(c.passed for c in audited.checks), audited.table()
    watchdog = next(c for c in audited.checks if c.name == "watchdog reaction")
    assert watchdog.detail.startswith("1 command gaps judged") and 0 < watchdog.worst < 1


def test_a_velocity_breach_fails_on_the_velocity_row(tmp_path: Path) -> None:
    """One setpoint 12 mrad on (6 rad/s over a cycle) with an honest-looking velocity field
    fails the velocity row through its position difference."""
    s = moving_clean()
    s.q[400:, 2] += 0.012
    path = write_log(tmp_path / "velocity.mcap", s, limits=recorded_limits())
    check = row(path, "velocity (sent and Δq/Δt)")
    assert check.passed is False and check.detail == "joint 3" and check.violations == 1
    assert check.worst == pytest.approx(0.012 / DT / CONFIG.safety().limits.velocity[2])
    assert check.at_ns == 400 * PERIOD_NS


def test_a_jerk_breach_fails_on_the_jerk_row_only(tmp_path: Path) -> None:
    """A step of 1 rad/s² in the acceleration (500 rad/s³ over a cycle, far inside the
    acceleration bound) fails the jerk row and no other."""
    s = moving_clean()
    s.qdd[600, 4] = 1.0
    path = write_log(tmp_path / "jerk.mcap", s, limits=recorded_limits())
    assert failed(path) == {"jerk (Δa/Δt)"}
    assert row(path, "jerk (Δa/Δt)").detail == "joint 5"


def test_a_setpoint_inside_a_keep_out_zone_fails_that_zone(tmp_path: Path) -> None:
    """An arm held where the filter's own keep-out model says the floor zone is entered
    fails the floor row (and passes every joint-limit row)."""
    rng = np.random.default_rng(3)
    model = KeepOut()
    limits = CONFIG.safety().limits.arrays()
    for _ in range(2000):
        q = rng.uniform(limits.position_min, limits.position_max)
        violation = model.first_violation(q[None, :])
        if violation is not None and violation.zone == "floor":
            break
    else:
        pytest.fail("no floor-violating pose found")
    s = stream(np.zeros(200))
    s.q[:] = q
    s.qd[:] = 0.0
    path = write_log(tmp_path / "zone.mcap", s, limits=recorded_limits())
    names = failed(path)
    assert "keep-out floor" in names
    assert not names & {"position", "velocity (sent and Δq/Δt)", "jerk (Δa/Δt)"}
    assert row(path, "keep-out floor").violations == 200


def test_a_sequence_gap_fails_the_sequence_row_only(tmp_path: Path) -> None:
    """Five sent messages the recorder never got fail the sequence row and not pacing."""
    s = moving_clean()
    s.drop = set(range(500, 505))
    path = write_log(tmp_path / "gap.mcap", s, limits=recorded_limits())
    assert failed(path) == {"sequence birdie/wam/sent"}
    assert row(path, "sequence birdie/wam/sent").violations == 5


def test_a_pacing_gap_fails_the_pacing_row_only(tmp_path: Path) -> None:
    """A driver that stalled 20 ms between two cycles fails the pacing row only."""
    s = moving_clean()
    s.stamps[450:] += 9 * PERIOD_NS
    s.command_stamps = s.stamps.copy()
    path = write_log(tmp_path / "pacing.mcap", s, limits=recorded_limits())
    assert failed(path) == {"pacing at 500 Hz"}
    check = row(path, "pacing at 500 Hz")
    assert check.worst == pytest.approx(10.0) and check.at_ns == int(s.stamps[450])


def test_a_late_watchdog_stop_fails_the_watchdog_row(tmp_path: Path) -> None:
    """Commands end at 1 s but the arm runs on at 0.5 rad/s for 0.5 s before braking
    (the bound is ≈ 0.25 s): the watchdog row fails, the limit rows pass."""
    s = stream(brake(1200, 750, 0.5), v0=0.5, commands_until=500)
    path = write_log(tmp_path / "late.mcap", s, limits=recorded_limits())
    assert failed(path) == {"watchdog reaction"}
    check = row(path, "watchdog reaction")
    assert check.violations == 1 and check.worst > 1.5


def test_a_log_without_limits_is_a_one_line_error(tmp_path: Path, capsys) -> None:
    """No recorded limits: exit 2 with one line naming the flag; --default-limits audits it
    against the WAM defaults and says the zones were not checked."""
    path = write_log(tmp_path / "bare.mcap", moving_clean())
    args = argparse.Namespace(log=str(path), json=None, default_limits=False, pacing_tolerance=2.5)
    assert report.run(args) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "no birdie/wam/limits" in err and "--default-limits" in err
    args.default_limits, args.json = True, str(tmp_path / "audit.json")
    assert report.run(args) == 0
    out = json.loads((tmp_path / "audit.json").read_text())
    assert out["verdict"] == "pass" and out["limits_source"] == "defaults"
    assert {c["name"] for c in out["checks"] if c["passed"] is None} == {
        f"keep-out {z}" for z in ZONES
    }


def test_a_violation_exits_1_with_the_table(tmp_path: Path, capsys) -> None:
    """The CLI prints the table with a FAIL row and exits 1."""
    s = moving_clean()
    s.qdd[600, 4] = 1.0
    path = write_log(tmp_path / "jerk.mcap", s, limits=recorded_limits())
    args = argparse.Namespace(log=str(path), json=None, default_limits=False, pacing_tolerance=2.5)
    assert report.run(args) == 1
    out = capsys.readouterr().out
    assert any(line.startswith("jerk") and "FAIL" in line for line in out.splitlines())
    assert "audit fail: 1 failed checks" in out


def test_urdf_kinematics_match_the_dh_model() -> None:
    """The audit's URDF reader puts every link point where the DH model does (1e-9 m)."""
    rng = np.random.default_rng(0)
    q = rng.uniform(-2.5, 2.5, (200, 7))
    racket = kin.RacketGeometry()
    geometry = {"bed_offset": racket.bed_offset, "head_semi_z": racket.head_semi_z,
                "head_semi_y": racket.head_semi_y}  # fmt: skip
    points = UrdfArm().points(q, np.array(kin.DEFAULT_BASE), geometry)
    np.testing.assert_allclose(points, kin.link_points(q), atol=1e-9)


def test_zone_distances_match_dense_sampling_of_each_segment() -> None:
    """The net and column clearances (golden-section over each segment) equal the minimum
    over 2001 points along every segment to 1e-6 m, and never lie below the filter's lower
    bound (which may be smaller, never larger)."""
    geometry = json.loads(keepout_json(CONFIG))
    zones = Zones(geometry)
    rng = np.random.default_rng(1)
    q = rng.uniform(-2.0, 2.0, (40, 7))
    got = zones.clearances(q).clearance
    pts = zones.arm.points(q, zones.base, zones.racket)
    t = np.linspace(0.0, 1.0, 2001)[None, None, :, None]
    start = np.stack([pts[:, a] for _, a, _ in zones.segments], 1)[:, :, None, :]
    end = np.stack([pts[:, b] for _, _, b in zones.segments], 1)[:, :, None, :]
    along = start + t * (end - start)  # (n, s, 2001, 3)
    g = geometry
    dx = np.maximum(np.abs(along[..., 0] - g["net_x"]) - g["net_half_thickness"], 0)
    dz = np.maximum(along[..., 2] - g["net_height"], 0)
    radii = np.array(g["segment_radii"])[None, :]
    net = (np.hypot(dx, dz).min(-1) - radii - g["net_margin"]).min(-1)
    radial = np.hypot(along[..., 0] - g["base_position"][0], along[..., 1] - g["base_position"][1])
    dr = np.maximum(radial - g["column_radius"], 0)
    column = np.hypot(dr, np.maximum(along[..., 2] - g["column_top"], 0)).min(-1)
    column = (column - radii - g["column_margin"])[:, 1:].min(-1)
    np.testing.assert_allclose(got["net"], net, atol=1e-6)
    np.testing.assert_allclose(got["base_column"], column, atol=1e-6)
    filter_bound = KeepOut().zone_clearances(KeepOut().points(q)).min(axis=2)
    for i, zone in enumerate(ZONES):
        assert (got[zone] >= filter_bound[i] - 1e-9).all(), zone


def test_the_audit_imports_nothing_of_the_filter() -> None:
    """No module of the audit imports the safety filter, its plan guard, its command check
    or its keep-out checks."""
    forbidden = ("safety", "plan_guard", "command_check", "keepout", "node_config",
                 "limits_message")  # fmt: skip
    for path in Path(report.__file__).parent.glob("*.py"):
        text = path.read_text()
        for name in forbidden:
            assert f"wam.{name} import" not in text and f"wam import {name}" not in text, path
