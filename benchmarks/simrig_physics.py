"""Sim-rig physics in-process, no rendering: steps/s and real-time factor at 1 ms, episodes/s.

Peer, measured in the same run: a bare 7-DOF MuJoCo arm (capsule links, no actuators) with
a free ball on a floor, MuJoCo's default Euler integrator at 1 ms — the issue's ≈ 170× real
time figure. The rig is measured three ways: MuJoCo alone on the rig's model (2 steps per
control tick), the full ``Rig.step`` with a shuttle in flight (command check, servo,
shuttle RK4 and contacts, readings), and whole serves with a scripted controller in the
loop (episodes/s). Measurements alternate between peer and rig and report medians, so a
loaded machine slows both alike.
"""

from __future__ import annotations

import math
import statistics
import time

import mujoco
import numpy as np

from birdie.simrig.config import RigConfig
from birdie.simrig.rig import JointCommand, Rig

NAME = "simrig_physics"

PEER_MJCF = """
<mujoco model="bare_arm_and_ball">
  <option timestep="0.001"/>
  <worldbody>
    <geom type="plane" size="5 5 0.1"/>
    <body pos="0 0 1"><joint axis="0 0 1"/><geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.06"/>
    <body pos="0 0 0.3"><joint axis="0 1 0"/><geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.06"/>
    <body pos="0 0 0.3"><joint axis="0 0 1"/><geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.05"/>
    <body pos="0 0 0.3"><joint axis="0 1 0"/><geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.05"/>
    <body pos="0 0 0.3"><joint axis="0 0 1"/><geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.04"/>
    <body pos="0 0 0.2"><joint axis="0 1 0"/><geom type="capsule" fromto="0 0 0 0 0 0.1" size="0.04"/>
    <body pos="0 0 0.1"><joint axis="0 0 1"/><geom type="capsule" fromto="0 0 0 0 0 0.1" size="0.03"/>
    </body></body></body></body></body></body></body>
    <body pos="1 0 1.5"><freejoint/><geom type="sphere" size="0.03" mass="0.005"/></body>
  </worldbody>
</mujoco>
"""


def _peer_rtf(model: mujoco.MjModel, data: mujoco.MjData, steps: int) -> float:
    start = time.perf_counter()
    mujoco.mj_step(model, data, steps)
    return steps * model.opt.timestep / (time.perf_counter() - start)


def _rig_mujoco_rtf(rig: Rig, ticks: int) -> float:
    model, data, substeps = rig.scene.model, rig.scene.data, rig.config.substeps
    start = time.perf_counter()
    for _ in range(ticks):
        mujoco.mj_step(model, data, substeps)
    return ticks * rig.config.control_period / (time.perf_counter() - start)


def _rig_step_rtf(rig: Rig, ticks: int) -> float:
    hold = JointCommand.hold(rig.config.arm.home_position)
    elapsed = 0.0
    done = 0
    while done < ticks:
        rig.reset()
        start = time.perf_counter()
        n = 0
        while not rig.done and done + n < ticks:
            rig.step(hold)
            n += 1
        elapsed += time.perf_counter() - start
        done += n
    return ticks * rig.config.control_period / elapsed


class _ScriptedSwing:
    """A controller in the loop: a sinusoidal shoulder–elbow–wrist swing about home (7,)."""

    def __init__(self, home: tuple[float, ...]) -> None:
        self.home = np.array(home)
        self.shape = np.array([0.0, 0.25, 0.0, -0.35, 0.0, 0.5, 0.0])
        self.omega = 2 * math.pi * 1.5

    def __call__(self, t: float) -> JointCommand:
        phase = self.omega * t
        return JointCommand(
            self.home + self.shape * math.sin(phase), self.shape * self.omega * math.cos(phase)
        )


def _episodes(rig: Rig, count: int) -> tuple[float, dict[str, int], float]:
    controller = _ScriptedSwing(rig.config.arm.home_position)
    outcomes: dict[str, int] = {}
    sim_time = 0.0
    start = time.perf_counter()
    for _ in range(count):
        rig.reset()
        launch = rig.time
        period = rig.config.control_period
        while not rig.done:
            rig.step(controller(rig.time - launch + period))
        sim_time += rig.time - launch
        outcome = str(rig.serve_result().outcome)
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    wall = time.perf_counter() - start
    return count / wall, outcomes, sim_time / count


def run(*, quick: bool) -> dict:
    """Measure and return the figures (see the module docstring)."""
    repeats = 3 if quick else 7
    peer_steps = 2000 if quick else 20000
    ticks = 1000 if quick else 10000
    peer_model = mujoco.MjModel.from_xml_string(PEER_MJCF)
    peer_data = mujoco.MjData(peer_model)
    rig = Rig(RigConfig(seed=1))
    rig.reset()
    peer, mujoco_only, full = [], [], []
    for _ in range(repeats):
        peer.append(_peer_rtf(peer_model, peer_data, peer_steps))
        mujoco_only.append(_rig_mujoco_rtf(rig, ticks // 2))
        full.append(_rig_step_rtf(rig, ticks))
    episodes_per_s, outcomes, episode_sim = _episodes(Rig(RigConfig(seed=2)), 5 if quick else 40)
    peer_rtf = statistics.median(peer)
    full_rtf = statistics.median(full)
    physics_steps_per_tick = rig.config.substeps
    return {
        "timestep_s": rig.config.timestep,
        "control_period_s": rig.config.control_period,
        "peer_bare_arm_ball_rtf": round(peer_rtf, 1),
        "peer_steps_per_s": round(peer_rtf / peer_model.opt.timestep),
        "rig_mujoco_only_rtf": round(statistics.median(mujoco_only), 1),
        "rig_step_rtf": round(full_rtf, 1),
        "rig_physics_steps_per_s": round(
            full_rtf / rig.config.control_period * physics_steps_per_tick
        ),
        "rig_step_us": round(rig.config.control_period / full_rtf * 1e6, 2),
        "rig_vs_peer": round(full_rtf / peer_rtf, 3),
        "rig_step_rtf_all": [round(v, 1) for v in full],
        "peer_rtf_all": [round(v, 1) for v in peer],
        "episodes_per_s_scripted": round(episodes_per_s, 2),
        "episode_sim_s_mean": round(episode_sim, 3),
        "episode_outcomes": outcomes,
    }
