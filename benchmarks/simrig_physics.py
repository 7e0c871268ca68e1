"""Sim-rig physics in-process, no rendering: steps/s and real-time factor at 1 ms, episodes/s.

Peer, measured in the same run: a bare 7-DOF MuJoCo arm (capsule links, no actuators) with
a free ball on a floor, MuJoCo's default Euler integrator at 1 ms — the issue's ≈ 170× real
time figure. The rig is measured three ways: MuJoCo alone on the rig's model (2 steps per
control tick), the full ``Rig.step`` with a shuttle in flight (command check, servo,
shuttle RK4 and contacts, readings), and whole serves with a scripted controller in the
loop (episodes/s). Measurements alternate between peer and rig and report medians, by the
wall clock and by this process's CPU time (a shared machine's load inflates the first).
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

import mujoco
import numpy as np

from birdie.simrig.config import RigConfig
from birdie.simrig.rig import Rig, ServoCommand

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


def _timed(work: Callable[[], float]) -> tuple[float, float]:
    """(wall, cpu) real-time factors of ``work``, which returns the simulated time [s]."""
    wall, cpu = time.perf_counter(), time.process_time()
    simulated = work()
    return simulated / (time.perf_counter() - wall), simulated / (time.process_time() - cpu)


def _peer(model: mujoco.MjModel, data: mujoco.MjData, steps: int) -> Callable[[], float]:
    def work() -> float:
        mujoco.mj_step(model, data, steps)
        return steps * model.opt.timestep

    return work


def _rig_mujoco(rig: Rig, ticks: int) -> Callable[[], float]:
    model, data, substeps = rig.scene.model, rig.scene.data, rig.config.substeps

    def work() -> float:
        for _ in range(ticks):
            mujoco.mj_step(model, data, substeps)
        return ticks * rig.config.control_period

    return work


def _rig_steps(rig: Rig, ticks: int) -> Callable[[], float]:
    """Ticks of Rig.step holding home; serves relaunched (without resetting) as they land."""
    hold = ServoCommand.hold(rig.config.arm.home_position)

    def work() -> float:
        for _ in range(ticks):
            if rig.done:
                rig.launch()
            rig.step(hold)
        return ticks * rig.config.control_period

    return work


class _ScriptedSwing:
    """A controller in the loop: a sinusoidal shoulder–elbow–wrist swing about home (7,)."""

    def __init__(self, home: tuple[float, ...]) -> None:
        self.home = np.array(home)
        self.shape = np.array([0.0, 0.25, 0.0, -0.35, 0.0, 0.5, 0.0])
        self.omega = 2 * math.pi * 1.5

    def __call__(self, t: float) -> ServoCommand:
        phase = self.omega * t
        return ServoCommand(
            self.home + self.shape * math.sin(phase), self.shape * self.omega * math.cos(phase)
        )


def _episodes(rig: Rig, count: int) -> tuple[float, float, dict[str, int], float]:
    controller = _ScriptedSwing(rig.config.arm.home_position)
    outcomes: dict[str, int] = {}
    sim_time = 0.0
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(count):
        rig.reset()
        launch = rig.time
        period = rig.config.control_period
        while not rig.done:
            rig.step(controller(rig.time - launch + period))
        sim_time += rig.time - launch
        outcome = str(rig.serve_result().outcome)
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    return count / wall, count / cpu, outcomes, sim_time / count


def run(*, quick: bool) -> dict:
    """Measure and return the figures (see the module docstring)."""
    repeats = 3 if quick else 9
    peer_steps = 2000 if quick else 10000
    ticks = 1000 if quick else 5000
    peer_model = mujoco.MjModel.from_xml_string(PEER_MJCF)
    peer_data = mujoco.MjData(peer_model)
    rig = Rig(RigConfig(seed=1))
    rig.reset()
    figures: dict[str, list[tuple[float, float]]] = {"peer": [], "mujoco": [], "rig": []}
    for _ in range(repeats):
        figures["peer"].append(_timed(_peer(peer_model, peer_data, peer_steps)))
        figures["mujoco"].append(_timed(_rig_mujoco(rig, ticks // 2)))
        figures["rig"].append(_timed(_rig_steps(rig, ticks)))
    per_wall, per_cpu, outcomes, episode_sim = _episodes(Rig(RigConfig(seed=2)), 5 if quick else 40)
    median = {
        k: tuple(statistics.median(v[i] for v in values) for i in (0, 1))
        for k, values in figures.items()
    }
    period = rig.config.control_period
    return {
        "timestep_s": rig.config.timestep,
        "control_period_s": period,
        "peer_bare_arm_ball_rtf": round(median["peer"][0], 1),
        "peer_bare_arm_ball_rtf_cpu": round(median["peer"][1], 1),
        "rig_mujoco_only_rtf": round(median["mujoco"][0], 1),
        "rig_mujoco_only_rtf_cpu": round(median["mujoco"][1], 1),
        "rig_step_rtf": round(median["rig"][0], 1),
        "rig_step_rtf_cpu": round(median["rig"][1], 1),
        "rig_physics_steps_per_s": round(median["rig"][0] / rig.config.timestep),
        "rig_step_us": round(period / median["rig"][0] * 1e6, 2),
        "rig_step_us_cpu": round(period / median["rig"][1] * 1e6, 2),
        "rig_vs_peer": round(median["rig"][0] / median["peer"][0], 3),
        "rig_vs_peer_cpu": round(median["rig"][1] / median["peer"][1], 3),
        "rig_step_rtf_all": [round(w, 1) for w, _ in figures["rig"]],
        "peer_rtf_all": [round(w, 1) for w, _ in figures["peer"]],
        "episodes_per_s_scripted": round(per_wall, 2),
        "episodes_per_s_scripted_cpu": round(per_cpu, 2),
        "episode_sim_s_mean": round(episode_sim, 3),
        "episode_outcomes": outcomes,
    }
